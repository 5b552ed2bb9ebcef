"""bridgestat analyze: identify bridges in a packing (own runs or other codes) and write tables.

    bridgestat analyze dump.liggghts --contacts contacts.dump --out results/
    bridgestat analyze packing.xyz --format extxyz --contact-tol 1e-3 --out results/
    bridgestat analyze run.h5 --out results/

Reads a packing (LAMMPS/LIGGGHTS dump, extended XYZ, GSD, CSV; format from the
extension unless --format is given), or every configuration of a stored run (HDF5 run
file of `bridgestat simulate`, `sim.load_run`; or a single saved `sim.Packing`).
Packings from other codes have no deposition history: each sphere's supporting triplet
is inferred from its contacts (`sim.infer_supports`: contacts from --contacts, a LAMMPS
local dump or a two-column table of particle ids, or from distances within
--contact-tol; the stable candidate triplet chosen by --rule). Stored runs and files
written by bridgestat keep their recorded triplets unless --infer is given.

Writes DIR/bridges.csv (one row per bridge, `sim.BridgeCatalogue.table`; a `config`
column for runs) and DIR/summary.json (n_spheres, n_bridges, fraction_in_bridges,
linear_fraction, Z, spheres without a triplet, counts by size, ...; for runs an
aggregate over configurations plus one entry per configuration). Existing outputs are
never overwritten unless --force is given.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

HELP = "Identify bridges in a packing (own runs or other codes) and write tables"

_RUN_EXT = (".h5", ".hdf5", ".npz")


def _pair(text: str) -> list[str]:
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 2 or not all(parts):
        raise argparse.ArgumentTypeError(f"expected two columns I,J, got {text!r}")
    return parts


def _floats(text: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected numbers separated by commas: {text!r}"
        ) from None
    if len(vals) not in (2, 3):
        raise argparse.ArgumentTypeError(f"expected Lx,Ly[,Lz], got {text!r}")
    return vals


def _rise(text: str) -> float | None:
    if text.lower() == "none":
        return None
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or 'none', got {text!r}") from None


def _rule(text: str) -> str:
    """A triplet rule of `sim.infer_supports` (imported here, when analyze runs, so that
    building the command line does not import the simulator)."""
    from sim.bridges.triplets import TRIPLET_RULES

    if text not in TRIPLET_RULES:
        raise argparse.ArgumentTypeError(
            f"invalid choice {text!r} (choose from {', '.join(TRIPLET_RULES)})"
        )
    return text


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="packing file or run file (.h5)")
    parser.add_argument(
        "--format",
        choices=("lammps-dump", "extxyz", "gsd", "csv", "run"),
        default=None,
        help="input format (default: from the extension; .h5/.hdf5/.npz = stored run/packing)",
    )
    parser.add_argument(
        "--frame", type=int, default=-1, help="frame of a trajectory (default last)"
    )
    parser.add_argument(
        "--contacts", default=None, help="contact list (LAMMPS local dump or table)"
    )
    parser.add_argument(
        "--contact-columns",
        type=_pair,
        default=None,
        metavar="I,J",
        help="the two particle-id columns of the contact file (1-based or names)",
    )
    parser.add_argument(
        "--contact-tol",
        type=float,
        default=1e-6,
        help="contact tolerance on the gap, diameters (default 1e-6; float32 files such as "
        "foreign GSD need ~1e-5, soft-sphere DEM data a small positive value)",
    )
    parser.add_argument(
        "--base",
        choices=("auto", "floor", "none"),
        default="auto",
        help="base spheres: stored flag, else those at the floor (auto); floor; none",
    )
    parser.add_argument(
        "--base-tol", type=float, default=0.1, help="floor tolerance of --base floor"
    )
    parser.add_argument(
        "--base-types", default=None, help="particle types forming the base (T1,T2)"
    )
    parser.add_argument(
        "--force-column",
        default=None,
        metavar="NAME",
        help="normal-force column of the contact file (header name or 1-based position; "
        "default: detected by header name, sim.io.FORCE_NAMES: fn, force, ...)",
    )
    parser.add_argument(
        "--rule",
        type=_rule,
        default="lowest",
        help="choice among stable candidate triplets, one of sim.bridges.triplets.TRIPLET_RULES "
        "(default lowest)",
    )
    parser.add_argument(
        "--rule-seed",
        type=int,
        default=0,
        help="seed of the 'random' triplet rule (default 0)",
    )
    parser.add_argument(
        "--max-rise",
        type=_rise,
        default=None,
        help="highest support centre above a sphere's centre, diameters (default: none)",
    )
    parser.add_argument("--infer", action="store_true", help="re-infer stored triplets too")
    parser.add_argument("--overlap-tol", type=float, default=0.02, help="largest overlap / d")
    parser.add_argument("--no-rescale", action="store_true", help="keep lengths (no d_mean = 1)")
    parser.add_argument(
        "--box", type=_floats, default=None, help="periodic box of a CSV: Lx,Ly[,Lz]"
    )
    parser.add_argument("--axis-rule", choices=("delaunay", "all_triplets"), default="delaunay")
    parser.add_argument("--max-edge", type=float, default=3.0, help="longest base-triangle edge")
    parser.add_argument("--normal-weight", choices=("unit", "area"), default="unit")
    parser.add_argument("--end-to-end", choices=("graph", "max"), default="graph")
    parser.add_argument("--floor-rule", choices=("image", "ignore"), default="image")
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument("--force", action="store_true", help="overwrite existing outputs")


def _jsonable(obj: Any) -> Any:
    import numpy as np

    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _coordination(packing: Any, pairs: Any) -> tuple[float, str]:
    """Z over the bulk slab when there is one, else over all mobile spheres."""
    import numpy as np

    import sim

    cnt = np.bincount(pairs.ravel(), minlength=packing.n) if pairs.size else np.zeros(packing.n)
    try:
        mask = sim.bulk_mask(packing)
        where = "bulk slab (sim.bulk_slab)"
    except ValueError:
        mask = ~packing.is_base
        where = "all mobile spheres (no bulk slab)"
    if not mask.any():
        return float("nan"), where
    return float(cnt[mask].mean()), where


def _analyse(packing: Any, args: argparse.Namespace, pairs: Any, report: Any) -> tuple[Any, dict]:
    import sim

    cat = sim.find_bridges(
        packing,
        axis_rule=args.axis_rule,
        max_edge=args.max_edge,
        normal_weight=args.normal_weight,
        end_to_end_rule=args.end_to_end,
        floor_rule=args.floor_rule,
    )
    summ = cat.summary()
    if pairs is None:
        pairs = sim.contacts(packing, tol=args.contact_tol)
    z, where = _coordination(packing, pairs)
    summ["Z"] = z
    summ["Z_over"] = where
    summ["contact_tol"] = args.contact_tol
    summ["n_contacts"] = int(pairs.shape[0])
    if report is not None:
        summ["triplets"] = "inferred"
        summ["triplet_inference"] = report.to_dict()
        summ["n_without_triplet"] = report.n_no_triplet
    else:
        summ["triplets"] = "recorded"
        summ["n_without_triplet"] = packing.n_unstable
    return cat, summ


def _load_stored(path: Path, fmt: str | None) -> tuple[list[Any], Any]:
    """Configurations of a run file (with the Run) or a saved Packing."""
    import sim

    try:
        run = sim.load_run(path)
        return list(range(len(run))), run
    except Exception as exc_run:  # noqa: BLE001 - fall back to a saved Packing
        try:
            return [sim.Packing.load(path)], None
        except Exception as exc_pk:  # noqa: BLE001
            raise ValueError(
                f"{path}: neither a run file ({exc_run}) nor a saved packing ({exc_pk})"
            ) from None


def run(args: argparse.Namespace) -> int:
    import pandas as pd
    from tqdm import tqdm

    import sim

    src = Path(args.file)
    out = Path(args.out)
    targets = [out / "bridges.csv", out / "summary.json"]
    if not src.exists():
        print(f"bridgestat analyze: {src}: no such file", file=sys.stderr)
        return 2
    existing = [str(t) for t in targets if t.exists()]
    if existing and not args.force:
        print(
            f"bridgestat analyze: {', '.join(existing)} exist(s); pass --force to overwrite",
            file=sys.stderr,
        )
        return 2
    fmt = args.format
    stored = fmt == "run" or (fmt is None and src.suffix.lower() in _RUN_EXT)
    tri_kw: dict[str, Any] = dict(
        contact_tol=args.contact_tol, rule=args.rule, max_rise=args.max_rise
    )
    t0 = time.perf_counter()
    per_config: list[dict] = []
    tables = []
    try:
        if stored:
            items, runobj = _load_stored(src, fmt)
            it = tqdm(items, desc="analyze", unit="config", disable=len(items) < 2)
            for k, item in enumerate(it):
                pk = runobj[item] if runobj is not None else item
                report = None
                if args.infer:
                    seed_kw = {"seed": args.rule_seed} if args.rule == "random" else {}
                    pk, report = sim.infer_supports(pk, **tri_kw, **seed_kw)
                cat, summ = _analyse(pk, args, None, report)
                if runobj is not None:
                    summ["config"] = k
                    summ["phi_stored"] = float(runobj.phi[k])
                    summ["Z_stored"] = float(runobj.Z[k])
                t = cat.table.copy()
                t.insert(0, "config", k)
                tables.append(t)
                per_config.append(summ)
        else:
            if args.contact_columns is not None and args.contacts is None:
                raise ValueError("--contact-columns needs --contacts")
            if args.force_column is not None and args.contacts is None:
                raise ValueError("--force-column needs --contacts")
            frame = sim.read_frame(
                src, format=fmt, frame=args.frame, rescale=not args.no_rescale, box=args.box
            )
            pairs = forces = None
            if args.contacts is not None:
                pairs, forces = sim.io.read_contact_list(
                    args.contacts,
                    ids=frame.ids,
                    columns=args.contact_columns,
                    force_column=args.force_column,
                    forces=True if args.force_column is not None else None,
                )
            base_types = None
            if args.base_types is not None:
                raw = [v.strip() for v in args.base_types.split(",")]
                if frame.types is not None and frame.types.dtype.kind in "iu":
                    base_types = [int(v) for v in raw]
                else:
                    base_types = raw
            pk, report = sim.to_packing(
                frame,
                contact_pairs=pairs,
                contact_forces=forces,
                base=args.base,
                base_tol=args.base_tol,
                base_types=base_types,
                infer=True if args.infer else None,
                overlap_tol=args.overlap_tol,
                seed=args.rule_seed,
                **tri_kw,
            )
            cat, summ = _analyse(pk, args, pairs, report)
            summ["source"] = {
                "path": str(src),
                "format": frame.info.get("format"),
                "length_unit": frame.length_unit,
                "periodic_xy": list(frame.periodic),
                "contacts_file": args.contacts,
                "contact_forces": forces is not None,
            }
            tables.append(cat.table)
            per_config.append(summ)
    except (ValueError, FileNotFoundError, OSError) as exc:
        print(f"bridgestat analyze: {exc}", file=sys.stderr)
        return 2
    elapsed = time.perf_counter() - t0
    table = pd.concat(tables, ignore_index=True) if tables else pd.DataFrame()
    if len(per_config) == 1 and not (stored and per_config[0].get("config") is not None):
        summary = per_config[0]
    else:
        summary = _aggregate(per_config, table)
    summary["elapsed_s"] = elapsed
    out.mkdir(parents=True, exist_ok=True)
    csv_tmp = out / ".bridges.csv.tmp"
    js_tmp = out / ".summary.json.tmp"
    table.to_csv(csv_tmp, index=False)
    with open(js_tmp, "w", encoding="utf-8") as fh:
        json.dump(_jsonable(summary), fh, indent=2, sort_keys=False)
        fh.write("\n")
    os.replace(csv_tmp, targets[0])
    os.replace(js_tmp, targets[1])
    print(
        f"bridgestat analyze: {summary['n_spheres']} spheres, {summary['n_bridges']} bridges, "
        f"fraction in bridges {summary['fraction_in_bridges']:.3f}, linear fraction "
        f"{summary['linear_fraction']:.3f}, Z {summary['Z']:.3f} -> {targets[0]}, {targets[1]}"
    )
    return 0


def _aggregate(per: list[dict], table: Any) -> dict:
    """Pooled counts and per-configuration means (standard error over configurations)."""
    import numpy as np

    def arr(key: str) -> Any:
        return np.array([p[key] for p in per], dtype=float)

    def mean_se(key: str) -> tuple[float, float]:
        a = arr(key)
        a = a[np.isfinite(a)]
        if a.size == 0:
            return float("nan"), float("nan")
        se = float(a.std(ddof=1) / np.sqrt(a.size)) if a.size > 1 else float("nan")
        return float(a.mean()), se

    nb = len(table)
    lin = table["linear"].to_numpy(bool) if nb else np.zeros(0, bool)
    pth = table["path_like"].to_numpy(bool) if nb else np.zeros(0, bool)

    def counts(col: str, sel: Any = None) -> dict[str, int]:
        if not nb:
            return {}
        s = table[col] if sel is None else table.loc[sel, col]
        vc = s.value_counts().sort_index()
        return {str(int(k)): int(v) for k, v in vc.items()}

    f_mean, f_se = mean_se("fraction_in_bridges")
    z_mean, z_se = mean_se("Z")
    return {
        "n_configs": len(per),
        "n_spheres": int(arr("n_spheres").sum()),
        "n_spheres_per_config": float(arr("n_spheres").mean()),
        "n_bridges": nb,
        "fraction_in_bridges": f_mean,
        "fraction_in_bridges_se": f_se,
        "linear_fraction": float(lin.mean()) if nb else float("nan"),
        "n_linear_path_disagree": int((lin != pth).sum()),
        "Z": z_mean,
        "Z_se": z_se,
        "n_without_triplet": int(arr("n_without_triplet").sum()),
        "counts_by_n": counts("n"),
        "linear_counts_by_n": counts("n", table["linear"] if nb else None),
        "n_base_distribution": counts("n_base"),
        "per_config": per,
    }
