"""bridgestat analyze: identify bridges in a packing (own runs or other codes) and write tables.

    bridgestat analyze dump.liggghts --contacts contacts.dump --out results/
    bridgestat analyze packing.xyz --format extxyz --contact-tol 1e-3 --out results/
    bridgestat analyze run.h5 --out results/

Reads a packing (LAMMPS/LIGGGHTS dump, extended XYZ, GSD, CSV; format from the
extension unless --format is given), or every configuration of a stored run (HDF5 run
file of `bridgestat simulate`, `sim.load_run`; or a single saved `sim.Packing`).
Packings from other codes have no deposition history: each sphere's supporting triplet
is inferred from its contacts (`sim.infer_supports`: contacts from --contacts, a LAMMPS
local dump or a table of particle ids, with normal forces from --force-column or a
column named fn/force/...; or from distances within --contact-tol; the stable candidate
triplet chosen by --rule). The base is a flag column of the file (or --base-column),
else a particle type lying entirely at the bottom, else the spheres at the floor
(`sim.io.base`; --base, --base-types decide instead). Stored runs and files written by
bridgestat keep their recorded triplets unless --infer is given.

The work is `sim.io.analyze_file` with the `sim.io.AnalysisOptions` built from the
flags. Writes DIR/bridges.csv (one row per bridge, `sim.BridgeCatalogue.table`; a
`config` column for runs) and DIR/summary.json (n_spheres, n_bridges,
fraction_in_bridges, linear_fraction, Z, spheres without a triplet, counts by size,
base_rule, n_base, contacts_from, support_heights, ...; for runs an aggregate over
configurations plus one entry per configuration). The output folder is checked before
any work (`validation.outputs`; missing folders are created after the work); existing
outputs are never overwritten unless --force is given.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import Any

HELP = "Identify bridges in a packing (own runs or other codes) and write tables"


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
        "--base-column",
        default=None,
        metavar="NAME",
        help="per-particle 0/1 column marking the base (default: detected by name, "
        "is_base, fixed, base, frozen, is_fixed)",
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


def options_from_args(args: argparse.Namespace) -> Any:
    """The `sim.io.AnalysisOptions` of the command line (validated there)."""
    from sim.io import AnalysisOptions

    base_types = None
    if args.base_types is not None:
        base_types = tuple(v.strip() for v in args.base_types.split(","))
    return AnalysisOptions(
        format=args.format,
        frame=args.frame,
        rescale=not args.no_rescale,
        box=None if args.box is None else tuple(args.box),
        contacts=args.contacts,
        contact_columns=None if args.contact_columns is None else tuple(args.contact_columns),
        force_column=args.force_column,
        contact_tol=args.contact_tol,
        base=args.base,
        base_tol=args.base_tol,
        base_types=base_types,
        base_column=args.base_column,
        infer=args.infer,
        rule=args.rule,
        rule_seed=args.rule_seed,
        max_rise=args.max_rise,
        overlap_tol=args.overlap_tol,
        axis_rule=args.axis_rule,
        max_edge=args.max_edge,
        normal_weight=args.normal_weight,
        end_to_end=args.end_to_end,
        floor_rule=args.floor_rule,
    )


def _fail(message: object) -> int:
    print(f"bridgestat analyze: {message}", file=sys.stderr)
    return 2


def _check_outputs(out: Path, names: tuple[str, ...], force: bool) -> None:
    """The output folder and its files, before any work (`validation.outputs`)."""
    from validation.outputs import OutputPathError, check_output_dir

    check_output_dir(out)
    for name in names:
        if (out / name).is_dir():
            raise OutputPathError(f"--out {out}: {out / name} is a folder, not a file")
    existing = [str(out / n) for n in names if (out / n).exists()]
    if existing and not force:
        raise OutputPathError(f"{', '.join(existing)} exist(s); pass --force to overwrite")


def run(args: argparse.Namespace) -> int:
    import sim.io

    src = Path(args.file)
    out = Path(args.out)
    names = ("bridges.csv", "summary.json")
    try:
        options = options_from_args(args)
        if not src.exists():
            raise FileNotFoundError(f"{src}: no such file")
        _check_outputs(out, names, args.force)
        result = sim.io.analyze_file(src, options, progress=True)
    except (ValueError, FileNotFoundError, OSError) as exc:
        return _fail(exc)
    out.mkdir(parents=True, exist_ok=True)  # only now: a refused command leaves no folder
    targets = [out / n for n in names]
    summary = result.summary
    csv_tmp = out / ".bridges.csv.tmp"
    js_tmp = out / ".summary.json.tmp"
    result.table.to_csv(csv_tmp, index=False)
    with open(js_tmp, "w", encoding="utf-8") as fh:
        json.dump(_jsonable(summary), fh, indent=2, sort_keys=False)
        fh.write("\n")
    os.replace(csv_tmp, targets[0])
    os.replace(js_tmp, targets[1])
    base = f", base {summary['n_base']} ({summary['base_rule']})" if "base_rule" in summary else ""
    print(
        f"bridgestat analyze: {summary['n_spheres']} spheres{base}, {summary['n_bridges']} "
        f"bridges, fraction in bridges {summary['fraction_in_bridges']:.3f}, linear fraction "
        f"{summary['linear_fraction']:.3f}, Z {summary['Z']:.3f} -> {targets[0]}, {targets[1]}"
    )
    return 0
