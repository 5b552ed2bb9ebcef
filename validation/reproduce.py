"""The main job: simulate steady-state packings, find their bridges, fit, compare, plot.

`reproduce(out_dir, preset=...)`:

1. **simulate** one chain per volume fraction with `sim.run_chain` (HDF5 run files in
   ``runs_dir``, default ``<out_dir>/runs``), or reuse stored runs (``runs=[...]``,
   the CLI's ``--from``). An existing run file of the same name is *resumed*
   (`run_chain(resume=True)`): a killed job continues where it stopped and nothing
   is recomputed or overwritten;
2. **analyse** every configuration with `sim.find_bridges`, collecting one table of
   bridges (``bridges.csv``) and one of configurations (``configs.csv``: measured Phi,
   Z, fraction of spheres in bridges, unstable spheres, linear/path disagreements);
3. **fit** everything with `validation.analysis.analyse` (bootstrap over configurations);
4. **plot** every figure (`validation.figures`) and **write the table**
   (`validation.report`: results.json / results.md / results.tex).

Presets (`PRESETS`): ``smoke`` (seconds: used by the tests), ``quick`` (a few minutes
on a laptop, N = 1000, 20 configurations at each of Phi = 0.56 and 0.58: reduced
statistics, labelled as such on every figure and in the table) and ``paper`` (N =
2200, 100 configurations at each Phi, as the paper).

Volume fraction (calibrated, not predicted): without a calibration table each preset
uses a shaking amplitude per target Phi chosen from the measured Phi(A) of this
simulator (`PhiSpec.amplitude`); with ``calibration`` (a `bridgestat calibrate`
table) the amplitude is interpolated for each target by `sim.run_chain(phi=...)`.
Either way the Phi actually reached is measured and reported beside its target.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import figures as _figures
from . import report as _report
from .analysis import Analysis, AnalysisOptions, analyse
from .arguments import check_n_boot
from .outputs import check_output_dir


@dataclasses.dataclass(frozen=True)
class PhiSpec:
    """One volume fraction of a preset: the target, the amplitude used without a
    calibration table, and restructuring parameters other than the amplitude."""

    target: float
    amplitude: float
    params: dict[str, Any] | None = None


@dataclasses.dataclass(frozen=True)
class Preset:
    """A named size of the job.

    - `n`: mobile spheres per packing; `configs`: stored configurations per Phi.
    - `phis`: the volume fractions (`PhiSpec`).
    - `every`: spacing of stored configurations in cycles (``None``: measured from
      the autocorrelation time of Phi by `sim.run_chain`). The presets fix it: at N =
      1000 the chain measured tau_Phi = 1.1 cycles right after the warm-up but 7.5 over
      the whole run, so a spacing from the first estimate (3) leaves configurations
      correlated; 15 (quick) and 20 (paper) cycles are >= 2 tau. `warmup`: fixed warm-up
      in cycles (``None``: detected steady state); `max_warmup`: its budget.
    - `n_boot`: bootstrap replicates; `reduced`: flag "reduced statistics".
    - `analysis`: overrides of `AnalysisOptions` (e.g. lower per-n minimum counts).
    - `figure_dpi`: resolution of the PNG figures.
    """

    name: str
    n: int
    configs: int
    phis: tuple[PhiSpec, ...]
    every: int | None = None
    warmup: int | None = None
    max_warmup: int = 2000
    n_boot: int = 200
    reduced: bool = True
    description: str = ""
    analysis: dict[str, Any] = dataclasses.field(default_factory=dict)
    figure_dpi: int = 120


# Amplitudes measured with this simulator's defaults (MC T = 0.02, 300 sweeps, N = 1000,
# 25 cycles, mean of the last 15): A = 0.03 -> Phi = 0.595, 0.08 -> 0.586, 0.2 -> 0.557
# (Phi falls with A, as in the feasibility study); linear interpolation gives these.
# Use a calibration table (`bridgestat calibrate`) for precise targets.
_PHIS = (PhiSpec(0.56, 0.18), PhiSpec(0.58, 0.10))
# At N = 2200 (`bridgestat calibrate --n 2200`, 100 cycles per amplitude, steady-state means):
# Phi(A) = 0.5920 (0.05), 0.5769 (0.10), 0.5624 (0.15), 0.5501 (0.20), 0.5333 (0.30), +-0.0004;
# interpolation gives A = 0.160 for Phi = 0.56 and A = 0.090 for Phi = 0.58.
_PHIS_2200 = (PhiSpec(0.56, 0.160), PhiSpec(0.58, 0.090))

PRESETS: dict[str, Preset] = {
    "smoke": Preset(
        name="smoke",
        n=250,
        configs=3,
        phis=_PHIS,
        every=1,
        warmup=2,
        n_boot=10,
        description="CI smoke test: N = 250, 3 configurations per Phi, 2 warm-up cycles, "
        "one cycle apart (correlated); exercises every step, measures nothing",
        analysis={"theta_min_count": 5, "lsq_min_count": 2, "nu_min_count": 2, "nonlinear": False},
        figure_dpi=40,
    ),
    "quick": Preset(
        name="quick",
        n=1000,
        configs=20,
        phis=_PHIS,
        every=15,
        max_warmup=600,
        n_boot=100,
        description="reduced statistics: N = 1000, 20 decorrelated configurations at each "
        "of Phi = 0.56 and 0.58",
        analysis={"theta_min_count": 10},
    ),
    "paper": Preset(
        name="paper",
        n=2200,
        configs=100,
        phis=_PHIS_2200,
        # tau_Phi measured 3.5 cycles at Phi = 0.56 and 13.5 at 0.58 (N = 2200): 30 > 2 tau
        every=30,
        n_boot=200,
        reduced=False,
        description="the paper's data set: N = 2200, 100 decorrelated configurations at "
        "each of Phi = 0.56 and 0.58",
    ),
}

#: files written into the output folder besides the figures
OUTPUT_FILES = ("results.json", "results.md", "results.tex", "bridges.csv", "configs.csv")


@dataclasses.dataclass
class ReproduceResult:
    """What `reproduce` produced: the analysis, the files written, the metadata."""

    analysis: Analysis
    out_dir: Path
    figures: dict[str, list[Path]]
    report: dict[str, Path]
    runs: list[Path]
    meta: dict[str, Any]


def _log(progress: bool, msg: str) -> None:
    if progress:
        print(f"[reproduce] {msg}", file=sys.stderr, flush=True)


def existing_outputs(out_dir: str | os.PathLike[str]) -> list[Path]:
    """Output files of a previous `reproduce` in ``out_dir`` (results, tables, figures)."""
    out = Path(out_dir)
    names = list(OUTPUT_FILES) + [
        f"{lab}.{fmt}" for lab in _figures.FIGURES for fmt in _figures.FORMATS
    ]
    return [out / n for n in names if (out / n).exists()]


def simulate(
    preset: Preset,
    runs_dir: Path,
    *,
    seed: int,
    calibration: str | os.PathLike[str] | None = None,
    progress: bool = True,
) -> list[Path]:
    """One chain per `PhiSpec` of ``preset`` (resumed when its file exists)."""
    import sim

    runs_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, spec in enumerate(preset.phis):
        path = runs_dir / f"run-{preset.name}-phi{spec.target:.3f}-n{preset.n}-seed{seed + i}.h5"
        resume = path.exists()
        _log(progress, f"{'resuming' if resume else 'running'} chain {path.name}")
        kw: dict[str, Any] = {
            "n": preset.n,
            "configs": preset.configs,
            "seed": seed + i,
            "params": spec.params,
            "every": preset.every,
            "warmup": preset.warmup,
            "max_warmup": preset.max_warmup,
            "resume": resume,
            "progress": progress,
        }
        if calibration is not None:
            kw.update(phi=spec.target, calibration=calibration)
        else:
            kw.update(amplitude=spec.amplitude)
        if resume:  # the stored run knows its own settings; only extend it
            kw = {"configs": preset.configs, "resume": True, "progress": progress}
        paths.append(Path(sim.run_chain(path, **kw)))
    return paths


def _phi_target(run: Any, fallback: float | None) -> float:
    t = (run.settings or {}).get("target_phi")
    if t is not None:
        return float(t)
    if fallback is not None:
        return float(fallback)
    # no stored target: label the run by its measured mean Phi, to 0.01
    return float(np.round(np.mean(run.phi), 2))


def relative_path(path: str | os.PathLike[str], start: str | os.PathLike[str]) -> str:
    """``path`` relative to the folder ``start`` (POSIX separators), as results.json and
    configs.csv record a run: the record does not depend on where the job ran."""
    return Path(os.path.relpath(Path(path).absolute(), Path(start).absolute())).as_posix()


def sha256(path: str | os.PathLike[str]) -> str:
    """SHA-256 of a file's bytes (hex), read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def catalogue_runs(
    paths: Sequence[str | os.PathLike[str]],
    *,
    targets: Sequence[float | None] | None = None,
    progress: bool = True,
    relative_to: str | os.PathLike[str] | None = None,
) -> tuple[Any, Any]:
    """Bridges of every configuration of every run: (bridges, configs) DataFrames.

    ``config`` labels are unique over runs (run index * 1_000_000 + configuration);
    ``phi_target`` is the run's stored target, else ``targets[i]``, else its measured
    mean Phi rounded to 0.01. Columns of ``configs``: run, index, phi_target, phi, Z,
    n_unstable and the `BridgeCatalogue.summary` counts; ``run`` is the path as given, or
    relative to the folder ``relative_to``.
    """
    import pandas as pd
    from tqdm.auto import tqdm

    import sim

    tabs, rows = [], []
    for i, p in enumerate(paths):
        run = sim.load_run(p)
        if len(run) == 0:
            raise ValueError(f"run {p}: no stored configurations")
        target = _phi_target(run, None if targets is None else targets[i])
        for k in tqdm(
            range(len(run)), desc=f"bridges {Path(p).name}", unit="config", disable=not progress
        ):
            cat = sim.find_bridges(run[k])
            s = cat.summary()
            cid = i * 1_000_000 + k
            t = cat.table.copy()
            t.insert(0, "config", cid)
            t.insert(1, "phi_target", target)
            tabs.append(t)
            rows.append(
                {
                    "config": cid,
                    "run": str(p) if relative_to is None else relative_path(p, relative_to),
                    "index": k,
                    "phi_target": target,
                    "phi": float(run.phi[k]),
                    "Z": float(run.Z[k]),
                    "n_unstable": int(run.n_unstable[k]),
                    **{
                        key: s[key]
                        for key in (
                            "n_spheres",
                            "n_mobile",
                            "n_bridges",
                            "n_in_bridges",
                            "fraction_in_bridges",
                            "n_linear",
                            "linear_fraction",
                            "n_linear_path_disagree",
                            "n_no_axis",
                            "largest_bridge",
                        )
                        if key in s
                    },
                }
            )
    bridges = pd.concat(tabs, ignore_index=True) if tabs else pd.DataFrame()
    return bridges, pd.DataFrame(rows)


def reproduce(
    out_dir: str | os.PathLike[str],
    *,
    preset: str | Preset = "quick",
    runs: Sequence[str | os.PathLike[str]] | None = None,
    runs_dir: str | os.PathLike[str] | None = None,
    seed: int = 1,
    n_boot: int | None = None,
    calibration: str | os.PathLike[str] | None = None,
    force: bool = False,
    progress: bool = True,
    make_figures: bool = True,
) -> ReproduceResult:
    """Run the whole job into ``out_dir`` (see the module docstring).

    **Arguments:**

    - `out_dir`: where results.*, bridges.csv, configs.csv and the figures go. A
      finished job there (results.json present) is refused (FileExistsError) unless
      `force`; an unfinished one is continued (runs resumed, partial outputs replaced).
    - `preset`: a name of `PRESETS` or a `Preset`.
    - `runs`: stored run files to analyse instead of simulating (``--from``).
    - `runs_dir`: where new runs go (default ``<out_dir>/runs``); existing run files
      there are resumed, never overwritten.
    - `seed`: master seed; chain i gets seed + i. The bootstrap uses `seed` too.
    - `n_boot`: bootstrap replicates (default: the preset's), an integer >= 0.
    - `calibration`: a calibration table (`bridgestat calibrate`) to set Phi by target.
    - `make_figures`: False writes the tables only (``--no-figures``).

    Every check comes before any work (`validation.outputs.OutputPathError` for an output
    folder that cannot be written, FileExistsError, FileNotFoundError for a missing run
    file or calibration table, ValueError for a bad option); a refused call creates
    nothing. results.json and configs.csv record the runs by their path relative to
    ``out_dir`` and their SHA-256 (``meta.run_sha256``).
    """
    if isinstance(preset, str) and preset not in PRESETS:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {preset!r}")
    p = PRESETS[preset] if isinstance(preset, str) else preset
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    # every check before any work: outputs, options, inputs; a refused call creates nothing
    out = check_output_dir(out_dir)
    if not runs:
        runs_dir = check_output_dir(
            runs_dir if runs_dir is not None else out / "runs", what="--runs-dir"
        )
    opts = dict(p.analysis)
    opts.update(n_boot=p.n_boot if n_boot is None else check_n_boot(n_boot), seed=seed)
    options = AnalysisOptions(**opts)
    old = existing_outputs(out)
    # results.json is written last: without it the folder holds an unfinished job (killed
    # while simulating, analysing or plotting), which is continued; its partial outputs
    # are replaced. A finished job is refused unless `force`.
    if old and not force and (out / "results.json").exists():
        raise FileExistsError(
            f"{out} already holds outputs ({', '.join(x.name for x in old[:4])}...): "
            "pass --force to replace them, or choose another --out"
        )
    run_paths = [Path(r) for r in runs] if runs else []
    for r in run_paths:
        if not r.is_file():
            raise FileNotFoundError(f"--from {r}: no such run file")
    calibration_file = isinstance(calibration, str | os.PathLike)
    if calibration_file and not runs and not Path(calibration).is_file():
        raise FileNotFoundError(f"--calibration {calibration}: no such calibration table")
    if old and not (out / "results.json").exists():
        _log(progress, f"{out}: unfinished job found; continuing it (partial outputs replaced)")
    created = _missing_folders(out) + ([] if runs else _missing_folders(Path(runs_dir)))
    out.mkdir(parents=True, exist_ok=True)
    try:
        return _run_job(
            out,
            p,
            options,
            run_paths,
            runs,
            runs_dir,
            seed,
            calibration,
            calibration_file,
            progress,
            make_figures,
        )
    except BaseException:
        _remove_empty(created)  # a job that failed before writing anything leaves no folder
        raise


def _missing_folders(path: Path) -> list[Path]:
    """The folders of ``path`` (itself and its ancestors) that do not exist yet."""
    missing = []
    path = path.absolute()
    while not path.exists():
        missing.append(path)
        path = path.parent
    return missing


def _remove_empty(folders: Sequence[Path]) -> None:
    """Remove those of ``folders`` that are empty, deepest first."""
    for d in sorted(set(folders), key=lambda x: len(x.parts), reverse=True):
        try:
            d.rmdir()
        except OSError:
            pass


def _run_job(
    out: Path,
    p: Preset,
    options: AnalysisOptions,
    run_paths: list[Path],
    runs: Sequence[str | os.PathLike[str]] | None,
    runs_dir: Any,
    seed: int,
    calibration: Any,
    calibration_file: bool,
    progress: bool,
    make_figures: bool,
) -> ReproduceResult:
    """The work of `reproduce`, after every check passed."""
    t0 = time.perf_counter()
    if runs:
        _log(progress, f"analysing {len(run_paths)} stored run(s)")
    else:
        _log(progress, f"preset {p.name}: {p.description}")
        run_paths = simulate(
            p,
            Path(runs_dir),
            seed=seed,
            calibration=calibration,
            progress=progress,
        )
    t_sim = time.perf_counter() - t0
    targets = None if runs else [s.target for s in p.phis]
    bridges, configs = catalogue_runs(
        run_paths, targets=targets, progress=progress, relative_to=out
    )
    if len(bridges) == 0:
        raise RuntimeError("no bridges in any configuration: nothing to analyse")
    bridges.to_csv(out / "bridges.csv", index=False)
    configs.to_csv(out / "configs.csv", index=False)
    t_br = time.perf_counter() - t0 - t_sim
    _log(progress, f"fitting ({options.n_boot} bootstrap replicates over configurations)")
    an = analyse(bridges, configs, options, progress=progress)
    t_fit = time.perf_counter() - t0 - t_sim - t_br
    per_phi = configs.groupby("phi_target")["config"].count()
    n_sph = int(configs["n_spheres"].min()) if "n_spheres" in configs else 0
    # stored runs: "reduced" when smaller than the paper's data set (N ~ 2200, 100 per Phi)
    reduced = bool(p.reduced) if not runs else bool(n_sph < 2000 or int(per_phi.min()) < 100)
    meta = {
        "preset": p.name if not runs else "from-runs",
        "description": p.description if not runs else "stored runs",
        "reduced_statistics": reduced,
        "n_spheres": int(configs["n_spheres"].iloc[0]) if "n_spheres" in configs else None,
        "configs_per_phi": {
            f"{k:g}": int(v) for k, v in configs.groupby("phi_target")["config"].count().items()
        },
        "phis": sorted(float(x) for x in configs["phi_target"].unique()),
        "seed": seed,
        "n_boot": options.n_boot,
        "runs": [relative_path(r, out) for r in run_paths],
        "run_sha256": {relative_path(r, out): sha256(r) for r in run_paths},
        "calibration": (
            relative_path(calibration, out)
            if calibration_file
            else (str(calibration) if calibration is not None else None)
        ),
        "amplitudes": {f"{s.target:g}": s.amplitude for s in p.phis} if not runs else None,
        "wall_s": {"simulate": t_sim, "bridges": t_br, "fit": t_fit},
        "python": platform.python_version(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    banner = None
    if reduced:
        banner = (
            f"reduced statistics ({p.name} preset: N = {p.n}, {p.configs} configurations per Φ)"
            if not runs
            else f"reduced statistics (stored runs: N = {n_sph}, {int(per_phi.min())}+ "
            "configurations per Φ)"
        )
    figs: dict[str, list[Path]] = {}
    if make_figures:
        _log(progress, "plotting")
        figs = _figures.make_figures(an, out, overwrite=True, banner=banner, dpi=p.figure_dpi)
    t_plot = time.perf_counter() - t0 - t_sim - t_br - t_fit
    meta["wall_s"]["plot"] = t_plot
    rep = _report.write_report(an, out, meta=meta, overwrite=True)
    _log(progress, f"done in {time.perf_counter() - t0:.1f} s: {out / 'results.md'}")
    return ReproduceResult(an, out, figs, rep, run_paths, meta)


def load_results(out_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """Read ``results.json`` of a finished `reproduce`."""
    path = Path(out_dir) / "results.json"
    if not path.exists():
        raise FileNotFoundError(f"{path}: no results (run `bridgestat reproduce` first)")
    return json.loads(path.read_text())
