"""Ensembles of independent chains (seeds x Phi x N), in local processes or on Dask.

A sweep is a small mapping (a JSON or TOML file, or a dict) whose list-valued keys
``n``, ``seed`` (or ``seeds``), ``phi`` or ``amplitude`` are expanded as a Cartesian
product; every other key is one of the keywords of `sim.ChainSpec.from_keywords`, the
same for every chain. `expand_sweep` turns it into one validated `ChainSpec` per chain
(so a bad value is named before any chain runs). Example (TOML)::

    n = [2200]
    phi = [0.56, 0.58]
    seeds = [1, 2, 3]
    configs = 100
    calibration = "calibration_n2200.json"   # or a table {"2200": "file.json"}
    [params]                                 # RestructureParams fields
    mc_sweeps = 300

Each chain writes its own run file ``n{n}_phi{phi}_seed{seed}.h5`` (or ``_A{A}_``) in
the output directory. Chains run in a `concurrent.futures.ProcessPoolExecutor` by
default; with ``scheduler="tcp://host:8786"`` (the ``[distributed]`` extra) they are
submitted to that Dask cluster, whose workers must see the output directory (a shared
file system). A chain that fails is reported in the summary with its error; the others
go on. Because every chain is resumable, re-running the same sweep with
``resume=True`` completes whatever a kill interrupted.
"""

from __future__ import annotations

import datetime
import inspect
import itertools
import json
import os
import time
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .calibration_table import CalibrationTable
from .chain import run_chain, summarize_run
from .checks import check_int
from .spec import ChainSpec
from .store import check_output_dir, move_aside

_LIST_KEYS = ("n", "seed", "phi", "amplitude")
#: every other key of a sweep: a keyword of `ChainSpec.from_keywords`
_SPEC_KEYWORDS = tuple(
    k for k in inspect.signature(ChainSpec.from_keywords).parameters if k not in _LIST_KEYS
)


def load_sweep(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a sweep file (``.json`` or ``.toml``)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"sweep file {path}: no such file")
    ext = path.suffix.lower()
    try:
        if ext == ".json":
            with open(path) as fh:
                data = json.load(fh)
        elif ext == ".toml":
            with open(path, "rb") as fh:
                data = tomllib.load(fh)
        else:
            raise ValueError(f"sweep file {path}: unknown extension {ext!r} (use .json or .toml)")
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"sweep file {path}: cannot parse ({exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"sweep file {path}: top level must be a table / object")
    return data


def _as_list(key: str, value: Any) -> list[Any]:
    if isinstance(value, (list, tuple)):
        if not value:
            raise ValueError(f"sweep: {key} is an empty list")
        return list(value)
    return [value]


def expand_sweep(sweep: Mapping[str, Any]) -> list[ChainSpec]:
    """Expand a sweep mapping into one validated `ChainSpec` per chain. Unknown keys
    are refused, naming them; so is a bad value (naming the chain)."""
    sweep = dict(sweep)
    if "seeds" in sweep:
        if "seed" in sweep:
            raise ValueError("sweep: give seed or seeds, not both")
        sweep["seed"] = sweep.pop("seeds")
    known = set(_LIST_KEYS) | set(_SPEC_KEYWORDS)
    unknown = sorted(set(sweep) - known)
    if unknown:
        raise ValueError(
            f"sweep: unknown key(s) {', '.join(unknown)} (known: "
            f"{', '.join(sorted(known | {'seeds'}))})"
        )
    for key in ("n", "seed", "configs"):
        if key not in sweep:
            raise ValueError(f"sweep: {key} is required")
    if ("phi" in sweep) == ("amplitude" in sweep):
        raise ValueError("sweep: give exactly one of phi (targets) or amplitude")
    ctrl = "phi" if "phi" in sweep else "amplitude"
    ns = _as_list("n", sweep["n"])
    seeds = _as_list("seed", sweep["seed"])
    ctrls = _as_list(ctrl, sweep[ctrl])
    common = {k: v for k, v in sweep.items() if k in _SPEC_KEYWORDS}
    calib = common.pop("calibration", None)
    tables: dict[Any, CalibrationTable] = {}
    specs = []
    for n, c, s in itertools.product(ns, ctrls, seeds):
        kw = dict(common)
        kw.update(n=n, seed=s)
        kw[ctrl] = c
        if ctrl == "phi":
            ref = calib
            if isinstance(calib, Mapping) and calib.get("format") is None:
                if str(n) not in calib:
                    raise ValueError(f"sweep: calibration has no entry for n = {n}")
                ref = calib[str(n)]
            if ref is not None and not isinstance(ref, Mapping):
                key = os.fspath(ref) if isinstance(ref, (str, os.PathLike)) else id(ref)
                if key not in tables:  # each table file is read once
                    tables[key] = CalibrationTable.coerce(ref)
                ref = tables[key]
            kw["calibration"] = ref
        try:
            specs.append(ChainSpec.from_keywords(**kw))
        except ValueError as exc:
            raise ValueError(f"sweep: chain n = {n}, {ctrl} = {c}, seed = {s}: {exc}") from None
    if len({chain_filename(s) for s in specs}) != len(specs):
        raise ValueError("sweep: two chains would share a file name (duplicate values?)")
    return specs


def chain_filename(spec: ChainSpec) -> str:
    """File name of a chain: ``n{n}_phi{phi}_seed{seed}.h5`` or ``n{n}_A{A}_seed{seed}.h5``."""
    if spec.target_phi is not None:
        ctrl = f"phi{float(spec.target_phi):g}"
    else:
        ctrl = f"A{float(spec.params.amplitude):g}"
    return f"n{spec.n}_{ctrl}_seed{spec.seed}.h5"


def _run_one(job: Mapping[str, Any], progress: bool = False) -> dict[str, Any]:
    """Run one chain; never raises (the error goes into the summary)."""
    spec: ChainSpec = job["spec"]
    out = job["out"]
    t0 = time.perf_counter()
    try:
        path = run_chain(spec, out, resume=job["resume"], force=job["force"], progress=progress)
        res = summarize_run(path)
        res["ok"] = True
        res["error"] = None
    except Exception as exc:  # reported, never hidden
        res = {"file": str(out), "ok": False, "error": f"{type(exc).__name__}: {exc}"}
    res["wall_s"] = time.perf_counter() - t0
    d = spec.to_dict()
    d.pop("calibration", None)
    res["spec"] = d
    return res


def run_ensemble(
    specs: Sequence[ChainSpec] | Mapping[str, Any],
    *,
    out_dir: str | os.PathLike[str],
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Run many independent chains, each into its own file in `out_dir`.

    **Arguments:**

    - `specs`: a sweep mapping (`expand_sweep`) or a list of `ChainSpec`.
    - `workers`: local processes (default: CPU count, at most the number of chains).
    - `scheduler`: a Dask scheduler address; if given, chains run on that cluster
      (``dask.distributed.Client(scheduler)``) instead of local processes.
    - `resume`, `force`: as for `run_chain`, applied to every chain (with `resume`, a
      chain whose file does not exist yet is started).

    Progress: with one local worker each chain shows its bar over cycles; in parallel
    (processes or Dask) a bar over finished chains.

    Returns one summary per chain (`sim.chains.chain.summarize_run` plus ``ok``, ``error``,
    ``wall_s``) and writes them to ``out_dir/ensemble_summary.json`` (an older summary
    is moved aside, never overwritten).
    """
    from tqdm import tqdm

    if isinstance(specs, Mapping):
        specs = expand_sweep(specs)
    specs = list(specs)
    if not specs:
        raise ValueError("run_ensemble: no chains to run")
    bad = [s for s in specs if not isinstance(s, ChainSpec)]
    if bad:
        raise ValueError(f"run_ensemble: chains must be ChainSpec objects, got {bad[0]!r}")
    od = check_output_dir(out_dir)
    jobs = []
    for s in specs:
        out = od / chain_filename(s)
        if out.exists() and not (resume or force):
            raise FileExistsError(
                f"{out} exists; pass resume (--resume) to continue or force (--force) to move "
                "it aside"
            )
        jobs.append({"spec": s, "out": str(out), "resume": resume, "force": force})
    od.mkdir(exist_ok=True)

    results: list[dict[str, Any]] = []
    if scheduler is not None:
        try:
            from dask.distributed import Client, as_completed
        except ImportError:  # pragma: no cover - depends on the environment
            raise ImportError(
                "scheduler given but dask.distributed is not installed: "
                "pip install 'bridgestat[distributed]'"
            ) from None
        with Client(scheduler) as client:
            futs = client.map(_run_one, jobs, pure=False)
            for fut in tqdm(
                as_completed(futs), total=len(futs), disable=not progress, desc="chains"
            ):
                results.append(fut.result())
    else:
        if workers is None:
            workers = min(len(jobs), os.cpu_count() or 1)
        workers = check_int("workers", workers, 1, 4096)
        if workers == 1:
            for job in jobs:  # one chain at a time: its own progress bar over cycles
                results.append(_run_one(job, progress))
        else:
            from concurrent.futures import as_completed

            from .pool import process_pool

            with process_pool(workers) as ex:
                futs = [ex.submit(_run_one, job) for job in jobs]
                for fut in tqdm(
                    as_completed(futs), total=len(futs), disable=not progress, desc="chains"
                ):
                    results.append(fut.result())
    order = {j["out"]: i for i, j in enumerate(jobs)}
    results.sort(key=lambda r: order.get(r["file"], len(order)))
    summary = od / "ensemble_summary.json"
    if summary.exists():
        move_aside(summary)
    with open(summary, "x") as fh:
        json.dump(
            {
                "written": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
                "scheduler": scheduler,
                "chains": results,
            },
            fh,
            indent=1,
            default=str,
        )
    return results
