"""The bridge analysis of a file: a packing from another code, or every configuration of
a stored run, to bridge catalogues and a summary (what `bridgestat analyze` writes).

`analyze_file(path, options)` reads the file, builds each configuration's `Packing`
(`read_frame` + the contact list + `choose_base` + `to_packing` for other codes' files;
`sim.load_run` or `Packing.load` for our own), identifies its bridges
(`sim.find_bridges`), and summarises each configuration with
`BridgeCatalogue.summary` plus

- ``Z``, ``Z_over``: `sim.coordination` over the bulk slab, or over all mobile spheres
  when the packing is too thin for one; counted on the file's contact list when one is
  given, else on distances within ``contact_tol``;
- ``contacts_from``: the contact file's name, or ``"distances (tol=...)"``;
- ``triplets`` (``"inferred"`` / ``"recorded"``), ``triplet_inference``,
  ``n_without_triplet``;
- ``base_rule``, ``base_detail``, ``n_base``: which rule chose the base (`sim.io.base`);
- ``support_heights``: how high the triplets' supports sit (`sim.support_heights`).

A run gives one summary per configuration and a pooled one (`pool_summaries`). The
options travel as one frozen `AnalysisOptions`, validated at construction.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..bridges.catalogue import BridgeCatalogue, find_bridges
from ..bridges.triplets import TRIPLET_RULES, TripletReport, infer_supports
from ..observables import DEFAULT_CONTACT_TOL, bulk_mask, contacts, coordination, support_heights
from ..packing import Packing
from .base import choose_base
from .contacts import read_contact_list
from .dispatch import FORMATS, read_frame
from .frame import box_from_comments

__all__ = [
    "RUN_EXTENSIONS",
    "AnalysisOptions",
    "AnalysisResult",
    "ConfigAnalysis",
    "analyze_file",
    "pool_summaries",
]

RUN_EXTENSIONS = (".h5", ".hdf5", ".npz")
"""Extensions read as our own stored runs (HDF5 run file) or saved packings (.npz)."""


def _finite(name: str, value: float, *, low: float = 0.0) -> float:
    value = float(value)
    if not math.isfinite(value) or value < low:
        raise ValueError(f"{name} must be a finite number >= {low:g}, got {value}")
    return value


@dataclasses.dataclass(frozen=True)
class AnalysisOptions:
    """Every choice of the analysis (`bridgestat analyze` flags of the same names).

    Reading: `format` (one of `sim.io.FORMATS` or ``"run"``; None: from the extension),
    `frame`, `rescale`, `box` (``(Lx, Ly[, Lz])`` of a CSV). Contacts: `contacts` (a
    contact file), `contact_columns`, `force_column`, `contact_tol` (diameters). Base:
    `base`, `base_tol`, `base_types`, `base_column` (`choose_base`). Triplets: `infer`
    (re-infer recorded ones too), `rule`, `rule_seed` (the ``"random"`` rule only),
    `max_rise`, `overlap_tol`. Bridges: `axis_rule`, `max_edge`, `normal_weight`,
    `end_to_end`, `floor_rule` (`sim.find_bridges`).
    """

    format: str | None = None
    frame: int = -1
    rescale: bool = True
    box: tuple[float, ...] | None = None
    contacts: str | None = None
    contact_columns: tuple[str, str] | None = None
    force_column: str | None = None
    contact_tol: float = DEFAULT_CONTACT_TOL
    base: str = "auto"
    base_tol: float = 0.1
    base_types: tuple[str, ...] | None = None
    base_column: str | None = None
    infer: bool = False
    rule: str = "lowest"
    rule_seed: int = 0
    max_rise: float | None = None
    overlap_tol: float = 0.02
    axis_rule: str = "delaunay"
    max_edge: float = 3.0
    normal_weight: str = "unit"
    end_to_end: str = "graph"
    floor_rule: str = "image"

    def __post_init__(self) -> None:
        if self.format is not None and self.format not in (*FORMATS, "run"):
            raise ValueError(f"format must be one of {(*FORMATS, 'run')}, got {self.format!r}")
        _finite("contact_tol", self.contact_tol)
        _finite("base_tol", self.base_tol)
        _finite("overlap_tol", self.overlap_tol)
        if self.max_rise is not None and not math.isfinite(float(self.max_rise)):
            raise ValueError(f"max_rise must be finite or None, got {self.max_rise}")
        if self.rule not in TRIPLET_RULES:
            raise ValueError(f"rule must be one of {TRIPLET_RULES}, got {self.rule!r}")
        if self.base not in ("auto", "floor", "none"):
            raise ValueError(f"base must be 'auto', 'floor' or 'none', got {self.base!r}")
        if self.base_types is not None and not self.base_types:
            raise ValueError("base_types must name at least one type")
        if self.base_types is not None and self.base_column is not None:
            raise ValueError("base_types and base_column are exclusive: give one")
        if self.box is not None:
            b = tuple(float(v) for v in self.box)
            if len(b) not in (2, 3) or not all(math.isfinite(v) and v > 0 for v in b):
                raise ValueError(f"box must be (Lx, Ly[, Lz]), positive lengths, got {self.box}")
        if self.contacts is None:
            for name in ("contact_columns", "force_column"):
                if getattr(self, name) is not None:
                    raise ValueError(f"{name} needs a contact file (contacts)")

    def stored(self, path: str | os.PathLike[str]) -> bool:
        """Whether `path` is read as our own stored run or packing."""
        if self.format is not None:
            return self.format == "run"
        return Path(path).suffix.lower() in RUN_EXTENSIONS

    def triplet_keywords(self) -> dict[str, Any]:
        kw: dict[str, Any] = {
            "contact_tol": self.contact_tol,
            "rule": self.rule,
            "max_rise": self.max_rise,
        }
        if self.rule == "random":
            kw["seed"] = self.rule_seed
        return kw

    def bridge_keywords(self) -> dict[str, Any]:
        return {
            "axis_rule": self.axis_rule,
            "max_edge": self.max_edge,
            "normal_weight": self.normal_weight,
            "end_to_end_rule": self.end_to_end,
            "floor_rule": self.floor_rule,
        }


@dataclasses.dataclass(frozen=True)
class ConfigAnalysis:
    """One configuration: its packing, bridge catalogue and summary (module docstring)."""

    packing: Packing
    catalogue: BridgeCatalogue
    summary: dict[str, Any]


@dataclasses.dataclass(frozen=True)
class AnalysisResult:
    """`analyze_file`'s result: the configurations, the bridges table (``config`` column
    for runs) and the summary written as summary.json."""

    configs: tuple[ConfigAnalysis, ...]
    table: pd.DataFrame
    summary: dict[str, Any]
    stored: bool


def _coordination(packing: Packing, pairs: np.ndarray) -> tuple[float, str]:
    """Z over the bulk slab when there is one, else over all mobile spheres."""
    try:
        mask = bulk_mask(packing)
        where = "bulk slab (sim.bulk_slab)"
    except ValueError:
        mask = ~packing.is_base
        where = "all mobile spheres (no bulk slab)"
    if not mask.any():
        return float("nan"), where
    return coordination(packing, pairs=pairs, mask=mask), where


def _summarise(
    packing: Packing,
    options: AnalysisOptions,
    pairs: np.ndarray | None,
    contacts_from: str | None,
    report: TripletReport | None,
) -> ConfigAnalysis:
    cat = find_bridges(packing, **options.bridge_keywords())
    summ = cat.summary()
    if pairs is None:
        pairs = contacts(packing, tol=options.contact_tol)
        contacts_from = f"distances (tol={options.contact_tol:g})"
    z, where = _coordination(packing, pairs)
    summ["Z"] = z
    summ["Z_over"] = where
    summ["contact_tol"] = options.contact_tol
    summ["n_contacts"] = int(pairs.shape[0])
    if report is not None:
        summ["triplets"] = "inferred"
        summ["triplet_inference"] = report.to_dict()
        summ["n_without_triplet"] = report.n_no_triplet
    else:
        summ["triplets"] = "recorded"
        summ["n_without_triplet"] = packing.n_unstable
    summ["contacts_from"] = contacts_from
    summ["support_heights"] = support_heights(packing).to_dict()
    return ConfigAnalysis(packing, cat, summ)


def _load_stored(path: Path) -> tuple[Sequence[Packing], Any]:
    """Configurations of a run file (and the Run), or a saved Packing."""
    from ..chains.store import load_run

    try:
        run = load_run(path)
        return run, run
    except Exception as exc_run:  # noqa: BLE001 - fall back to a saved Packing
        try:
            return [Packing.load(path)], None
        except Exception as exc_pk:  # noqa: BLE001
            raise ValueError(
                f"{path}: neither a run file ({exc_run}) nor a saved packing ({exc_pk})"
            ) from None


def _analyze_stored(path: Path, options: AnalysisOptions, progress: bool) -> list[ConfigAnalysis]:
    items, run = _load_stored(path)
    out = []
    indices: Any = range(len(items))
    if progress and len(items) > 1:
        from tqdm import tqdm

        indices = tqdm(indices, desc="analyze", unit="config")
    for k in indices:
        pk = items[k]
        report = None
        if options.infer:
            pk, report = infer_supports(pk, **options.triplet_keywords())
        res = _summarise(pk, options, None, None, report)
        res.summary.update(base_rule="flag column", base_detail="stored", n_base=pk.n_base)
        if run is not None:
            res.summary["config"] = k
            res.summary["phi_stored"] = float(run.phi[k])
            res.summary["Z_stored"] = float(run.Z[k])
        out.append(res)
    return out


def _analyze_foreign(path: Path, options: AnalysisOptions) -> ConfigAnalysis:
    from .convert import to_packing

    box = options.box
    box_from = "option" if box is not None else None
    frame = read_frame(
        path,
        format=options.format,
        frame=options.frame,
        rescale=options.rescale,
        box=box,
        base_column=options.base_column,
    )
    if frame.info.get("box_from") is not None:
        box_from = frame.info["box_from"]
    if (
        options.contacts is not None
        and box is None
        and frame.info.get("format") == "csv"
        and not any(frame.periodic)
    ):
        found = box_from_comments(options.contacts)
        if found is not None:  # the box stated by the contact file
            box, line = found
            box_from = f"{options.contacts}:{line}"
            frame = read_frame(
                path,
                format=options.format,
                rescale=options.rescale,
                box=box,
                base_column=options.base_column,
            )
    pairs = forces = None
    if options.contacts is not None:
        pairs, forces = read_contact_list(
            options.contacts,
            ids=frame.ids,
            columns=options.contact_columns,
            force_column=options.force_column,
            forces=True if options.force_column is not None else None,
            frame=options.frame,
            timestep=frame.info.get("timestep"),
        )
    choice = choose_base(
        frame,
        base=options.base,
        base_tol=options.base_tol,
        base_types=options.base_types,
        base_column=options.base_column,
    )
    pk, report = to_packing(
        frame,
        contact_pairs=pairs,
        contact_forces=forces,
        base=choice.mask,
        infer=True if options.infer else None,
        overlap_tol=options.overlap_tol,
        seed=options.rule_seed,
        contact_tol=options.contact_tol,
        rule=options.rule,
        max_rise=options.max_rise,
    )
    contacts_from = None if options.contacts is None else os.fspath(options.contacts)
    res = _summarise(pk, options, pairs, contacts_from, report)
    res.summary["source"] = {
        "path": str(path),
        "format": frame.info.get("format"),
        "length_unit": frame.length_unit,
        "periodic_xy": list(frame.periodic),
        "box_from": box_from,
        "contacts_file": options.contacts,
        "contact_forces": forces is not None,
    }
    res.summary.update(choice.to_dict())
    return res


def analyze_file(
    path: str | os.PathLike[str],
    options: AnalysisOptions | None = None,
    *,
    progress: bool = False,
) -> AnalysisResult:
    """Bridge analysis of a packing file or a stored run (module docstring).

    Raises `FileNotFoundError` for a missing file, `sim.FormatError` for a file that
    cannot be read, `ValueError` for options that do not fit the file (e.g. base types
    it does not have).
    """
    options = AnalysisOptions() if options is None else options
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    t0 = time.perf_counter()
    stored = options.stored(path)
    if stored:
        configs = _analyze_stored(path, options, progress)
    else:
        configs = [_analyze_foreign(path, options)]
    tables = []
    for res in configs:
        t = res.catalogue.table
        if stored:
            t = t.copy()
            t.insert(0, "config", res.summary.get("config", 0))
        tables.append(t)
    table = pd.concat(tables, ignore_index=True) if tables else pd.DataFrame()
    per = [res.summary for res in configs]
    if len(per) == 1 and not (stored and per[0].get("config") is not None):
        summary = per[0]
    else:
        summary = pool_summaries(per, table)
    summary["elapsed_s"] = time.perf_counter() - t0
    return AnalysisResult(tuple(configs), table, summary, stored)


def _common(per: Sequence[dict[str, Any]], key: str) -> Any:
    """The value of `key` shared by every configuration, else ``"mixed"``."""
    values = {str(p.get(key)) for p in per}
    return per[0].get(key) if len(values) == 1 else "mixed"


def pool_summaries(per: Sequence[dict[str, Any]], table: pd.DataFrame) -> dict[str, Any]:
    """Pooled counts over configurations (from the joint bridges `table`) and the
    per-configuration means of the fraction in bridges and Z with their standard error
    over configurations (``std(ddof=1)/sqrt(n)``; NaN for one configuration)."""

    def arr(key: str) -> np.ndarray:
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
    n_tc = np.array([p["support_heights"]["n_triplet_contacts"] for p in per], dtype=np.int64)
    above = np.array([p["support_heights"]["fraction_above_centre"] for p in per], float)
    above_half = np.array([p["support_heights"]["fraction_above_half_d"] for p in per], float)
    tot = int(n_tc.sum())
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
        "base_rule": _common(per, "base_rule"),
        "n_base": int(sum(p.get("n_base", 0) for p in per)),
        "contacts_from": _common(per, "contacts_from"),
        "support_heights": {
            "n_triplet_contacts": tot,
            "fraction_above_centre": float(np.nansum(above * n_tc) / tot) if tot else math.nan,
            "fraction_above_half_d": float(np.nansum(above_half * n_tc) / tot) if tot else math.nan,
        },
        "per_config": list(per),
    }
