"""Running a study: packings, then one analysis per cell, then one per reading.

Layout of the output folder ``DIR``:

- ``DIR/spec.toml``: a copy of the SPEC that was run;
- ``DIR/runs/{source}-phi{phi}-seed{seed}.h5``: one chain per simulator source, Phi and
  seed (`sim.run_chain`; an existing file is *resumed*, so a study killed with
  ``kill -9`` continues its chains where they stopped);
- ``DIR/pours/{source}-seed{seed}/``: one DEM pour per DEM source and seed
  (`sim.dem.pour`; a pour folder without ``pour.json`` is an interrupted pour: it is
  moved aside to ``.old-<UTC time>`` and poured again);
- ``DIR/cells/{source}__{convention}__{phi}.json`` (+ ``.bridges.csv.gz``,
  ``.configs.csv``): one cell's bridges, identified in every configuration under the
  convention (`sim.infer_supports` + `sim.find_bridges`, or the recorded history). The
  tables are written first, the JSON last, each to a temporary name and then renamed
  (atomic on POSIX): a cell whose JSON exists is complete and is never recomputed; its
  SPEC definition is stored in it and compared on resume (a changed definition is
  refused, not silently mixed);
- ``DIR/cells/{source}__{convention}__pooled.json``: the reading's numbers,
  `validation.analysis.analyse` on all its cells' tables together: the per-Phi
  estimates of each cell and the headline (pooled) ones. It is redone only when one of
  its cells was (re)computed after it;
- ``DIR/study.csv``, ``DIR/study.md``, ``DIR/study_*.png|pdf`` (`validation.study.table`,
  `validation.study.figures`), written last; ``study.csv`` marks a finished study.

Work runs in local processes (``workers``; forkserver, as `sim.run_ensemble`) or on a
Dask cluster (``scheduler``: its workers must see ``DIR``). A job that fails is
reported with its error (in study.md and the return value); the others go on.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import math
import os
import shutil
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .calibration import (
    calibration_path,
    needs_calibration,
    plan_amplitude,
    run_calibration,
    stored_table,
    unreached,
)
from .spec import (
    MEASURED,
    POOLED,
    Cell,
    DemSource,
    PackingsSource,
    RunsSource,
    SimulatorSource,
    StudySpec,
    phi_label,
)
from .table import PAPER_QUANTITIES

#: quantities written for every cell: the paper's table, then the diagnostics
QUANTITIES = PAPER_QUANTITIES + (
    "phi",
    "p_mle",
    "tau_mle",
    "sigma2_n4",
    "no_triplet_fraction",
    "n_configs",
    "n_bridges",
)

OUTPUT_FILES = ("study.csv", "study.md")


@dataclasses.dataclass
class StudyResult:
    """What `run_study` did: the table, the scores, the files, and the job counts."""

    out: Path
    table: Any
    scores: list[Any]
    computed: list[str]
    reused: list[str]
    failures: dict[str, str]
    files: list[Path]
    wall_s: float


def _log(progress: bool, msg: str) -> None:
    if progress:
        print(f"[study] {msg}", file=sys.stderr, flush=True)


def _utc() -> str:
    return datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%SZ")


# ----------------------------------------------------------------------------- paths


def run_path(out: Path, source: str, phi: float, seed: int) -> Path:
    return out / "runs" / f"{source}-phi{phi_label(phi)}-seed{seed}.h5"


def pour_dir(out: Path, source: str, seed: int) -> Path:
    return out / "pours" / f"{source}-seed{seed}"


def cell_path(out: Path, cell: Cell) -> Path:
    return out / "cells" / f"{cell.key}.json"


def reading_path(out: Path, source: str, convention: str) -> Path:
    return out / "cells" / f"{source}__{convention}__{POOLED}.json"


def _write_atomic(path: Path, write: Callable[[Path], None]) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    write(tmp)
    os.replace(tmp, path)


def _write_json(path: Path, obj: Any) -> None:
    def w(p: Path) -> None:
        with open(p, "w", encoding="utf-8") as fh:
            json.dump(obj, fh, indent=1, allow_nan=True)
            fh.write("\n")
            fh.flush()
            os.fsync(fh.fileno())

    _write_atomic(path, w)


# ----------------------------------------------------------------------------- packings


@dataclasses.dataclass(frozen=True)
class PackingJob:
    """One chain (``kind = "chain"``) or one pour (``"pour"``) of a source."""

    kind: str
    source: Any
    seed: int
    path: str
    phi: float | None = None
    calibration: str | None = None

    @property
    def label(self) -> str:
        return Path(self.path).name


def packing_jobs(spec: StudySpec, out: Path) -> list[PackingJob]:
    jobs = []
    for s in spec.sources:
        if isinstance(s, SimulatorSource):
            cal = str(calibration_path(out, s.name)) if needs_calibration(s) else None
            for phi in s.phis:
                for seed in s.seeds:
                    path = str(run_path(out, s.name, phi, seed))
                    jobs.append(PackingJob("chain", s, seed, path, phi, cal))
        elif isinstance(s, DemSource):
            for seed in s.seeds:
                jobs.append(PackingJob("pour", s, seed, str(pour_dir(out, s.name, seed))))
    return jobs


def chain_complete(path: Path, configs: int) -> bool:
    import sim

    try:
        return path.exists() and len(sim.load_run(path)) >= configs
    except (OSError, ValueError):
        return False


def _run_packing(job: PackingJob, progress: bool = False) -> dict[str, Any]:
    """Make (or resume) one chain or pour; never raises (the error is returned)."""
    t0 = time.perf_counter()
    try:
        if job.kind == "chain":
            _run_chain_job(job, progress)
        else:
            _run_pour_job(job)
        return {"job": job.label, "ok": True, "error": None, "wall_s": time.perf_counter() - t0}
    except Exception as exc:  # reported, never hidden
        return {
            "job": job.label,
            "ok": False,
            "error": f"{type(exc).__name__}: {exc}",
            "wall_s": time.perf_counter() - t0,
        }


def _run_chain_job(job: PackingJob, progress: bool) -> None:
    """Start the chain, or continue it when its file exists (`sim.run_chain` resume:
    the stored `ChainSpec` must equal this one, except the number of configurations)."""
    import sim

    s: SimulatorSource = job.source
    if job.calibration is None:
        spec = s.chain_spec(job.phi, job.seed)
    else:
        plan = plan_amplitude(job.phi, sim.CalibrationTable.load(job.calibration))
        if plan.amplitude is None:
            raise ValueError(f"Phi {phi_label(job.phi)} not reached: {plan.note}")
        if plan.how == "interpolated":  # the run records its target and table
            spec = s.chain_spec(job.phi, job.seed, calibration=job.calibration)
        else:
            spec = s.chain_spec(job.phi, job.seed, amplitude=plan.amplitude)
    sim.run_chain(spec, job.path, resume=True, progress=progress)


def _run_pour_job(job: PackingJob) -> None:
    import sim.dem as dem

    s: DemSource = job.source
    d = Path(job.path)
    if (d / "pour.json").exists():
        return
    if d.exists():  # interrupted pour: keep it aside, pour again
        d.rename(d.with_name(f"{d.name}.old-{_utc()}"))
    d.parent.mkdir(parents=True, exist_ok=True)
    kw: dict[str, Any] = {}
    if s.lx is not None:
        kw["lx"] = s.lx
    if s.ly is not None:
        kw["ly"] = s.ly
    if "lx" not in kw or "ly" not in kw:
        import sim

        lx, ly = sim.default_cell(s.n)
        kw.setdefault("lx", lx)
        kw.setdefault("ly", ly)
    cfg = dem.PourConfig(n=s.n, friction=s.friction, protocol=s.protocol, seed=job.seed, **kw)
    dem.pour(cfg, d)


# ----------------------------------------------------------------------------- cells


@dataclasses.dataclass
class _Config:
    """One configuration of a cell before identification."""

    packing: Any
    phi: float
    Z: float
    pairs: Any = None
    forces: Any = None
    frame: Any = None


def _bulk_phi(packing: Any) -> float:
    """Bulk Phi (`sim.volume_fraction`); NaN for a packing too thin for a bulk slab."""
    import sim

    try:
        return float(sim.volume_fraction(packing))
    except ValueError:
        return math.nan


def _bulk_z(packing: Any, pairs: np.ndarray) -> float:
    import sim

    cnt = np.bincount(pairs.ravel(), minlength=packing.n) if pairs.size else np.zeros(packing.n)
    try:
        mask = sim.bulk_mask(packing)
    except ValueError:
        mask = ~packing.is_base
    return float(cnt[mask].mean()) if mask.any() else math.nan


def _configurations(spec: StudySpec, cell: Cell, out: Path) -> Iterator[_Config]:
    import sim

    s = spec.source(cell.source)
    if isinstance(s, SimulatorSource | RunsSource):
        if isinstance(s, SimulatorSource):
            phi = next(p for p in s.phis if phi_label(p) == cell.phi)
            files = [run_path(out, s.name, phi, seed) for seed in s.seeds]
        else:
            files = [
                Path(f) for f, t in zip(s.files, s.targets, strict=True) if phi_label(t) == cell.phi
            ]
        for f in files:
            run = sim.load_run(f)
            for k in range(len(run)):
                yield _Config(run[k], float(run.phi[k]), float(run.Z[k]))
    elif isinstance(s, DemSource):
        import sim.dem as dem

        for seed in s.seeds:
            pk, pairs, forces = dem.read_pour(pour_dir(out, s.name, seed))
            yield _Config(pk, _bulk_phi(pk), _bulk_z(pk, pairs), pairs, forces)
    elif isinstance(s, PackingsSource):
        for files in s.packings:
            frame = sim.read_frame(files.particles)
            pairs, forces = sim.io.read_contact_list(
                files.contacts,
                ids=frame.ids,
                force_column=s.force_column,
                forces=True if s.force_column is not None else None,
            )
            yield _Config(None, math.nan, math.nan, pairs, forces, frame)
    else:  # pragma: no cover - parse_spec admits no other kind
        raise TypeError(f"unknown source {s!r}")


def _identify(spec: StudySpec, cell: Cell, cfg: _Config, k: int) -> tuple[Any, Any, int]:
    """(packing with triplets, BridgeCatalogue, spheres without a triplet) under the
    cell's convention."""
    import sim

    conv = spec.convention(cell.convention)
    src = spec.source(cell.source)
    if conv.triplets == "history":
        pk = cfg.packing
        n_no = int(pk.n_unstable)
    else:
        kw: dict[str, Any] = {
            "contact_tol": conv.contact_tol,
            "rule": conv.rule,
            "max_rise": conv.max_rise,
        }
        if conv.rule == "random":
            kw["seed"] = conv.rule_seed + k
        if conv.rule == "force":
            if cfg.forces is None:
                raise ValueError(
                    f"source {src.name!r}: rule 'force' needs contact forces; the contact "
                    "file has no force column (name it with force_column)"
                )
            kw["contact_forces"] = cfg.forces
        if cfg.frame is not None:  # packing files: the path of `bridgestat analyze`
            if isinstance(src, PackingsSource):
                kw["contact_tol"] = src.contact_tol
                if src.base_types is not None:
                    kw["base_types"] = list(src.base_types)
            kw.setdefault("seed", 0)
            pk, rep = sim.to_packing(cfg.frame, contact_pairs=cfg.pairs, infer=True, **kw)
            cfg.packing = pk
            cfg.phi = _bulk_phi(pk)
            cfg.Z = _bulk_z(pk, cfg.pairs)
        else:
            if cfg.pairs is not None:
                kw["contact_pairs"] = cfg.pairs
                base = cfg.packing.is_base
                if base.any():  # DEM: the flat floor under the rough base
                    bottom = cfg.packing.points[:, 2] - 0.5 * cfg.packing.diameters
                    kw["floor_z"] = float(bottom[base].min())
            pk, rep = sim.infer_supports(cfg.packing, **kw)
        n_no = int(rep.n_no_triplet)
    cat = sim.find_bridges(
        pk,
        axis_rule=conv.axis_rule,
        max_edge=conv.max_edge,
        normal_weight=conv.normal_weight,
        end_to_end_rule=conv.end_to_end,
    )
    return pk, cat, n_no


def _cell_tables(spec: StudySpec, cell: Cell, out: Path) -> tuple[Any, Any]:
    """Bridges and configurations of one cell (the `analyse` input tables)."""
    import pandas as pd

    tabs, rows = [], []
    for k, cfg in enumerate(_configurations(spec, cell, out)):
        pk, cat, n_no = _identify(spec, cell, cfg, k)
        s = cat.summary()
        rows.append(
            {
                "config": k,
                "phi": cfg.phi,
                "Z": cfg.Z,
                "fraction_in_bridges": s["fraction_in_bridges"],
                "n_mobile": s["n_mobile"],
                "n_no_triplet": n_no,
                "n_bridges": s["n_bridges"],
                "linear_fraction": s["linear_fraction"],
            }
        )
        t = cat.table.copy()
        t.insert(0, "config", k)
        tabs.append(t)
    if not rows:
        raise ValueError(f"cell {cell.key}: no configurations")
    configs = pd.DataFrame(rows)
    if cell.phi == MEASURED:  # no target: label by the measured mean Phi, to 0.01
        target = float(np.round(np.nanmean(configs["phi"]), 2))
    else:
        target = float(cell.phi)
    configs.insert(1, "phi_target", target)
    bridges = pd.concat(tabs, ignore_index=True)
    bridges.insert(1, "phi_target", target)
    return bridges, configs


def _estimate_rows(est: dict[str, Any], configs: Any, n_bridges: int) -> list[dict[str, Any]]:
    """The stored rows of one cell or reading. A bootstrap over configurations needs two
    or more of them: with one (a single DEM pour) every replicate is the same packing,
    so the analytic standard error is used where the estimator has one, else NaN. An
    error of zero or round-off size (a degenerate fit) is stored as NaN, not as 0."""
    rows = []
    single = len(configs) < 2
    for q in QUANTITIES:
        if q == "no_triplet_fraction":
            f = configs["n_no_triplet"].to_numpy(float) / configs["n_mobile"].to_numpy(float)
            se = float(f.std(ddof=1) / math.sqrt(f.size)) if f.size > 1 else math.nan
            rows.append({"quantity": q, "value": float(f.mean()), "stderr": se})
        elif q == "n_configs":
            rows.append({"quantity": q, "value": float(len(configs)), "stderr": math.nan})
        elif q == "n_bridges":
            rows.append({"quantity": q, "value": float(n_bridges), "stderr": math.nan})
        else:
            e = est.get(q)
            v = math.nan if e is None else float(e.value)
            se = math.nan if e is None else float(e.stderr)
            if single and e is not None:
                se = float(e.stderr_analytic)
            if not se > 1e-12 * abs(v):  # zero or round-off size: no error estimate
                se = math.nan
            rows.append(
                {"quantity": q, "value": v, "stderr": se, "poor_fit": bool(e and e.poor_fit)}
            )
    return rows


def run_cell(spec: StudySpec, cell: Cell, out: str | os.PathLike[str]) -> dict[str, Any]:
    """Identify the bridges of every configuration of one cell under its convention and
    store the bridge and configuration tables (module docstring), with a record of the
    identification (configurations, bridges, spheres without a triplet). Returns it."""
    out = Path(out)
    t0 = time.perf_counter()
    bridges, configs = _cell_tables(spec, cell, out)
    if len(bridges) == 0:
        raise ValueError(f"cell {cell.key}: no bridges in any configuration")
    base = cell_path(out, cell)
    _write_atomic(
        base.with_suffix(".bridges.csv.gz"),
        lambda p: bridges.to_csv(p, index=False, compression="gzip"),
    )
    _write_atomic(base.with_suffix(".configs.csv"), lambda p: configs.to_csv(p, index=False))
    no = configs["n_no_triplet"].to_numpy(float) / configs["n_mobile"].to_numpy(float)
    rec = {
        "cell": dataclasses.asdict(cell),
        "fingerprint": spec.fingerprint(cell),
        "definition": spec.definition(cell),
        "identification": {
            "n_configs": len(configs),
            "n_bridges": len(bridges),
            "phi_mean": float(np.nanmean(configs["phi"])),
            "fraction_in_bridges_mean": float(np.mean(configs["fraction_in_bridges"])),
            "no_triplet_fraction_mean": float(no.mean()),
        },
        "wall_s": time.perf_counter() - t0,
        "written": datetime.datetime.now(datetime.UTC).isoformat(timespec="microseconds"),
    }
    _write_json(base, rec)
    return rec


def reached_cells(spec: StudySpec, out: Path) -> list[Cell]:
    """The SPEC's cells less those at a target Phi that their calibrated reading does not
    reach (`validation.study.calibration.unreached`)."""
    gone = unreached(spec, Path(out))
    return [c for c in spec.cells() if (c.source, c.phi) not in gone]


def _reading_fingerprint(spec: StudySpec, source: str, convention: str, out: Path) -> str:
    """The definitions of the reading's cells and when each was written: a recomputed
    cell makes its reading stale."""
    cells = [
        c for c in reached_cells(spec, out) if c.source == source and c.convention == convention
    ]
    parts = []
    for c in cells:
        rec = _read_json(cell_path(out, c)) or {}
        parts.append(f"{spec.fingerprint(c)}@{rec.get('written', '?')}")
    return "+".join(parts)


def run_reading(
    spec: StudySpec, source: str, convention: str, out: str | os.PathLike[str]
) -> dict[str, Any]:
    """The numbers of one reading: `validation.analysis.analyse` on the tables of all its
    cells together (bootstrap over configurations, stratified by Phi). Each cell's rows
    are ``analyse``'s per-Phi estimates of that Phi; the ``pooled`` rows its headline
    numbers (p, nu, linear fraction at the Phi nearest the reference 0.58; tau pooled;
    sigma_eq2 and a from the common `Thvar` fit; Z pooled; the largest per-Phi bridge
    fraction). One analysis per reading, not one per cell plus one pooled: the
    per-Phi estimators see the same data either way, and the bootstrap of the Thvar
    fits dominates the cost."""
    import pandas as pd

    from validation.analysis import analyse

    out = Path(out)
    t0 = time.perf_counter()
    cells = [
        c for c in reached_cells(spec, out) if c.source == source and c.convention == convention
    ]
    bt, ct = [], []
    for i, c in enumerate(cells):
        base = cell_path(out, c)
        b = pd.read_csv(base.with_suffix(".bridges.csv.gz"))
        g = pd.read_csv(base.with_suffix(".configs.csv"))
        b["config"] += i * 1_000_000  # labels unique over cells
        g["config"] += i * 1_000_000
        g["cell"] = c.phi
        bt.append(b)
        ct.append(g)
    bridges = pd.concat(bt, ignore_index=True)
    configs = pd.concat(ct, ignore_index=True)
    an = analyse(bridges, configs.drop(columns="cell"), spec.analysis_options(convention))
    per_cell = {}
    for c in cells:
        g = configs[configs["cell"] == c.phi]
        phi_t = float(g["phi_target"].iloc[0])
        est = an.per_phi[min(an.per_phi, key=lambda x, t=phi_t: abs(x - t))]
        nb = int(np.isin(bridges["config"], g["config"]).sum())
        per_cell[c.phi] = _estimate_rows(est, g, nb)
    rec = {
        "reading": {"source": source, "convention": convention},
        "fingerprint": _reading_fingerprint(spec, source, convention, out),
        "cells": per_cell,
        "pooled": _estimate_rows(an.estimates, configs, len(bridges)),
        "failures": an.counts.get("failures", []),
        "reference_phi": an.reference_phi,
        "options": an.options.to_dict(),
        "wall_s": time.perf_counter() - t0,
        "written": _utc(),
    }
    _write_json(reading_path(out, source, convention), rec)
    return rec


def _guarded(fn: Callable[..., Any], *args: Any) -> dict[str, Any]:
    t0 = time.perf_counter()
    try:
        fn(*args)
        return {"ok": True, "error": None, "wall_s": time.perf_counter() - t0}
    except Exception as exc:  # reported, never hidden
        return {
            "ok": False,
            "error": f"{type(exc).__name__}: {exc}",
            "wall_s": time.perf_counter() - t0,
        }


def _cell_job(args: tuple[StudySpec, Cell, str]) -> dict[str, Any]:
    return _guarded(run_cell, *args)


def _reading_job(args: tuple[StudySpec, str, str, str]) -> dict[str, Any]:
    return _guarded(run_reading, *args)


def _calibration_job(args: tuple[SimulatorSource, str]) -> dict[str, Any]:
    return _guarded(run_calibration, *args)


def _pack_job(args: tuple[PackingJob, bool]) -> dict[str, Any]:
    return _run_packing(*args)


# ----------------------------------------------------------------------------- execution


def execute(
    fn: Callable[[Any], dict[str, Any]],
    jobs: Sequence[Any],
    *,
    workers: int = 1,
    scheduler: str | None = None,
    desc: str = "jobs",
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Run ``fn(job)`` for every job (in order of `jobs`): serially, in `workers` local
    processes (forkserver, as `sim.run_ensemble`), or on the Dask cluster at
    `scheduler`. `fn` must not raise (it returns its error)."""
    from tqdm.auto import tqdm

    if not jobs:
        return []
    if scheduler is not None:
        try:
            from dask.distributed import Client, as_completed
        except ImportError:  # pragma: no cover - depends on the environment
            raise ImportError(
                "--scheduler given but dask.distributed is not installed: "
                "pip install 'bridgestat[distributed]'"
            ) from None
        with Client(scheduler) as client:
            futs = client.map(fn, list(jobs), pure=False)
            index = {f.key: i for i, f in enumerate(futs)}
            res: list[Any] = [None] * len(futs)
            for fut in tqdm(as_completed(futs), total=len(futs), disable=not progress, desc=desc):
                res[index[fut.key]] = fut.result()
            return res
    if workers <= 1 or len(jobs) == 1:
        return [fn(j) for j in tqdm(jobs, disable=not progress, desc=desc)]
    from concurrent.futures import as_completed

    from sim.chains.pool import process_pool

    res = [None] * len(jobs)
    with process_pool(min(workers, len(jobs)), ("sim", "validation.study.run")) as ex:
        futs = {ex.submit(fn, j): i for i, j in enumerate(jobs)}
        for fut in tqdm(as_completed(futs), total=len(futs), disable=not progress, desc=desc):
            res[futs[fut]] = fut.result()
    return res


# ----------------------------------------------------------------------------- the study


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def existing_outputs(out: Path) -> list[Path]:
    from .figures import figure_files

    names = [out / n for n in OUTPUT_FILES] + figure_files(out)
    return [p for p in names if p.exists()]


def run_study(
    spec: StudySpec,
    out: str | os.PathLike[str],
    *,
    workers: int = 1,
    scheduler: str | None = None,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    make_figures: bool = True,
) -> StudyResult:
    """Run every cell of `spec` into `out` and write the table, report and figures.

    **Arguments:**

    - `spec`: a validated `StudySpec` (`load_spec`).
    - `out`: the study folder (module docstring). A finished study there (``study.csv``)
      is refused (`FileExistsError`) unless `resume` (reuse every complete cell, make
      the missing ones, write the outputs again) or `force` (move the previous cells and
      outputs aside to ``DIR/old-<UTC time>/`` and recompute every cell; chains and pours
      are kept and reused). An unfinished study is continued.
    - `workers`: local processes; `scheduler`: a Dask scheduler address instead.
    - `progress`: tqdm bars and one line per stage (stderr).
    """
    from . import figures as _figures
    from . import table as _table

    if resume and force:
        raise ValueError("resume and force exclude each other")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    out = Path(out)
    t0 = time.perf_counter()
    finished = (out / "study.csv").exists()
    if finished and not (resume or force):
        raise FileExistsError(
            f"{out} holds a finished study (study.csv): pass --resume to reuse its cells and "
            "write the outputs again, --force to recompute the cells (the old ones are moved "
            "aside), or choose another --out"
        )
    if force and (out / "cells").exists():
        aside = out / f"old-{_utc()}"
        aside.mkdir(parents=True)
        for p in [out / "cells", out / "spec.toml", *existing_outputs(out)]:
            if p.exists():
                shutil.move(str(p), str(aside / p.name))
        _log(progress, f"previous cells and outputs moved to {aside}")
    elif (out / "cells").exists() and not finished:
        _log(progress, f"{out}: unfinished study found; continuing it")
    cells = spec.cells()
    # a complete cell of another definition is refused before any work
    changed = []
    for c in cells:
        rec = _read_json(cell_path(out, c))
        if rec is not None and rec.get("fingerprint") != spec.fingerprint(c):
            changed.append(c.key)
    if changed:
        raise ValueError(
            f"{out}: cell(s) {', '.join(changed[:5])} were computed with another definition "
            "of their source or convention; use a new --out, or --force to recompute"
        )
    (out / "cells").mkdir(parents=True, exist_ok=True)
    (out / "runs").mkdir(exist_ok=True)
    if spec.path is not None:  # the SPEC that was run; an older, different one kept aside
        kept = out / "spec.toml"
        new = Path(spec.path).read_bytes()
        if kept.exists() and kept.read_bytes() != new:
            kept.rename(out / f"spec.old-{_utc()}.toml")
        if not kept.exists():
            kept.write_bytes(new)
    failures: dict[str, str] = {}
    computed: list[str] = []
    reused: list[str] = []

    # 1. packings: chains and pours (resumed when their files exist)
    todo_cells = [c for c in cells if not cell_path(out, c).exists()]
    need = {c.source for c in todo_cells}
    pjobs = [j for j in packing_jobs(spec, out) if j.source.name in need]
    pjobs = [
        j
        for j in pjobs
        if not (j.kind == "chain" and chain_complete(Path(j.path), j.source.configs))
        and not (j.kind == "pour" and (Path(j.path) / "pour.json").exists())
    ]
    # 1a. each calibrated reading's own Phi(A), before its chains
    bad_sources: set[str] = set()
    bad_chains: set[tuple[str, str]] = set()
    cal_sources = [s for s in spec.sources if needs_calibration(s) and s.name in need]
    for s in list(cal_sources):  # a stored table of another plan is refused before work
        stored_table(s, calibration_path(out, s.name))
    cal_todo = [s for s in cal_sources if not calibration_path(out, s.name).exists()]
    if cal_todo:
        _log(progress, f"{len(cal_todo)} reading(s) to calibrate")
        res = execute(
            _calibration_job,
            [(s, str(out)) for s in cal_todo],
            workers=workers,
            scheduler=scheduler,
            desc="calibration",
            progress=progress,
        )
        for s, r in zip(cal_todo, res, strict=True):
            if not r["ok"]:
                failures[f"calibration {s.name}"] = r["error"]
                bad_sources.add(s.name)
    # targets a calibrated reading does not reach: no chain, no cell (reported)
    gone = unreached(spec, out)
    if gone:
        _log(progress, f"{len(gone)} target(s) not reached by their reading (no cell)")
    cells = [c for c in cells if (c.source, c.phi) not in gone]
    todo_cells = [c for c in todo_cells if (c.source, c.phi) not in gone]
    pjobs = [
        j
        for j in pjobs
        if j.source.name not in bad_sources
        and not (j.kind == "chain" and (j.source.name, phi_label(j.phi)) in gone)
    ]
    if pjobs:
        _log(progress, f"{len(pjobs)} chain(s)/pour(s) to run or resume")
        inner = progress and workers == 1 and scheduler is None
        res = execute(
            _pack_job,
            [(j, inner) for j in pjobs],
            workers=workers,
            scheduler=scheduler,
            desc="packings",
            progress=progress,
        )
        for j, r in zip(pjobs, res, strict=True):
            if not r["ok"]:
                failures[j.label] = r["error"]
                if j.kind == "chain":  # the other Phi of the source still get their cells
                    bad_chains.add((j.source.name, phi_label(j.phi)))
                else:
                    bad_sources.add(j.source.name)
    for c in list(todo_cells):
        if c.source in bad_sources or (c.source, c.phi) in bad_chains:
            failures[c.key] = "its calibration or packings failed (see above)"
            todo_cells.remove(c)

    # 2. cells
    reused += [c.key for c in cells if cell_path(out, c).exists()]
    if todo_cells:
        _log(progress, f"{len(todo_cells)} cell(s) to identify, {len(reused)} complete")
        res = execute(
            _cell_job,
            [(spec, c, str(out)) for c in todo_cells],
            workers=workers,
            scheduler=scheduler,
            desc="cells",
            progress=progress,
        )
        for c, r in zip(todo_cells, res, strict=True):
            if r["ok"]:
                computed.append(c.key)
            else:
                failures[c.key] = r["error"]

    # 3. readings: every Phi of a (source, convention) together
    rjobs = []
    for s, c in spec.readings():
        cs = [x for x in cells if x.source == s and x.convention == c]
        if not cs or not all(cell_path(out, x).exists() for x in cs):
            continue
        rec = _read_json(reading_path(out, s, c))
        if rec is not None and rec.get("fingerprint") == _reading_fingerprint(spec, s, c, out):
            reused.append(f"{s}__{c}__{POOLED}")
            continue
        rjobs.append((s, c))
    if rjobs:
        res = execute(
            _reading_job,
            [(spec, s, c, str(out)) for s, c in rjobs],
            workers=workers,
            scheduler=scheduler,
            desc="readings",
            progress=progress,
        )
        for (s, c), r in zip(rjobs, res, strict=True):
            key = f"{s}__{c}__{POOLED}"
            if r["ok"]:
                computed.append(key)
            else:
                failures[key] = r["error"]

    # 4. table, score, report, figures
    table = _table.collect(spec, out)
    scores = _table.scores(table, spec)
    files = [out / "study.csv"]
    _write_atomic(out / "study.csv", lambda p: _table.write_csv(table, p))
    if make_figures and len(table):
        files += _figures.make_figures(spec, table, out)
    md = _table.markdown(spec, table, scores, failures=failures, out=out)
    _write_atomic(out / "study.md", lambda p: p.write_text(md, encoding="utf-8"))
    files.append(out / "study.md")
    wall = time.perf_counter() - t0
    _log(progress, f"done in {wall:.1f} s: {out / 'study.md'}")
    return StudyResult(out, table, scores, computed, reused, failures, files, wall)
