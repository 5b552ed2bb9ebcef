"""Ensembles of independent chains (seeds x Phi x N), in local processes or on Dask.

A sweep is a small mapping (a JSON or TOML file, or a dict) whose list-valued keys
``n``, ``seed`` (or ``seeds``), ``phi`` or ``amplitude`` are expanded as a Cartesian
product; every other key is passed to `sim.chains.chain.run_chain` for every chain. Example
(TOML)::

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
import itertools
import json
import multiprocessing
import os
import time
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .chain import _check_int, _move_aside, run_chain, summarize_run

_LIST_KEYS = ("n", "seed", "phi", "amplitude")
_CHAIN_KEYS = {
    "configs",
    "lx",
    "ly",
    "params",
    "every",
    "warmup",
    "max_warmup",
    "window",
    "z",
    "spacing_factor",
    "min_tau_cycles",
    "tau_factor",
    "margin_bottom",
    "margin_top",
    "contact_tol",
    "calibration",
}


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


def expand_sweep(sweep: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Expand a sweep mapping into one `run_chain` keyword set per chain (without
    ``out``). Unknown keys are refused, naming them."""
    sweep = dict(sweep)
    if "seeds" in sweep:
        if "seed" in sweep:
            raise ValueError("sweep: give seed or seeds, not both")
        sweep["seed"] = sweep.pop("seeds")
    unknown = sorted(set(sweep) - set(_LIST_KEYS) - _CHAIN_KEYS)
    if unknown:
        raise ValueError(
            f"sweep: unknown key(s) {', '.join(unknown)} (known: "
            f"{', '.join(sorted(set(_LIST_KEYS) | _CHAIN_KEYS | {'seeds'}))})"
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
    common = {k: v for k, v in sweep.items() if k in _CHAIN_KEYS}
    calib = common.pop("calibration", None)
    specs = []
    for n, c, s in itertools.product(ns, ctrls, seeds):
        spec = dict(common)
        spec.update(n=n, seed=s)
        spec[ctrl] = c
        if ctrl == "phi":
            if isinstance(calib, Mapping):
                if str(n) not in calib:
                    raise ValueError(f"sweep: calibration has no entry for n = {n}")
                spec["calibration"] = calib[str(n)]
            else:
                spec["calibration"] = calib
        specs.append(spec)
    if len({chain_filename(s) for s in specs}) != len(specs):
        raise ValueError("sweep: two chains would share a file name (duplicate values?)")
    return specs


def chain_filename(spec: Mapping[str, Any]) -> str:
    """File name of a chain: ``n{n}_phi{phi}_seed{seed}.h5`` or ``n{n}_A{A}_seed{seed}.h5``."""
    if spec.get("phi") is not None:
        ctrl = f"phi{float(spec['phi']):g}"
    else:
        ctrl = f"A{float(spec['amplitude']):g}"
    return f"n{spec['n']}_{ctrl}_seed{spec['seed']}.h5"


def _run_one(spec: Mapping[str, Any], progress: bool = False) -> dict[str, Any]:
    """Run one chain; never raises (the error goes into the summary)."""
    spec = dict(spec)
    t0 = time.perf_counter()
    out = spec["out"]
    try:
        path = run_chain(progress=progress, **spec)
        res = summarize_run(path)
        res["ok"] = True
        res["error"] = None
    except Exception as exc:  # reported, never hidden
        res = {"file": str(out), "ok": False, "error": f"{type(exc).__name__}: {exc}"}
    res["wall_s"] = time.perf_counter() - t0
    res["spec"] = {k: v for k, v in spec.items() if k not in ("out", "calibration")}
    return res


def run_ensemble(
    specs: Sequence[Mapping[str, Any]] | Mapping[str, Any],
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

    - `specs`: a sweep mapping (`expand_sweep`) or a list of `run_chain` keyword sets
      (without ``out``).
    - `workers`: local processes (default: CPU count, at most the number of chains).
    - `scheduler`: a Dask scheduler address; if given, chains run on that cluster
      (``dask.distributed.Client(scheduler)``) instead of local processes.
    - `resume`, `force`: as for `run_chain`, applied to every chain.

    Progress: with one local worker each chain shows its bar over cycles; in parallel
    (processes or Dask) a bar over finished chains.

    Returns one summary per chain (`sim.chains.chain.summarize_run` plus ``ok``, ``error``,
    ``wall_s``) and writes them to ``out_dir/ensemble_summary.json`` (an older summary
    is moved aside, never overwritten).
    """
    from tqdm import tqdm

    if isinstance(specs, Mapping):
        specs = expand_sweep(specs)
    specs = [dict(s) for s in specs]
    if not specs:
        raise ValueError("run_ensemble: no chains to run")
    od = Path(out_dir)
    od.mkdir(parents=True, exist_ok=True)
    jobs = []
    for s in specs:
        if "out" in s:
            raise ValueError("run_ensemble: chain specs must not set out (files are named)")
        if s.get("calibration") is not None and not isinstance(s["calibration"], Mapping):
            from .calibrate import CalibrationTable

            s["calibration"] = CalibrationTable.coerce(s["calibration"]).to_dict()
        out = od / chain_filename(s)
        if out.exists() and not (resume or force):
            raise FileExistsError(
                f"{out} exists; pass resume (--resume) to continue or force (--force) to move "
                "it aside"
            )
        jobs.append({**s, "out": str(out), "resume": resume, "force": force})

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
        workers = _check_int("workers", workers, 1, 4096)
        if workers == 1:
            for job in jobs:  # one chain at a time: its own progress bar over cycles
                results.append(_run_one(job, progress))
        else:
            from concurrent.futures import ProcessPoolExecutor, as_completed

            # forkserver: never fork a process that may run threads (JAX, Dask, BLAS)
            ctx = multiprocessing.get_context("forkserver")
            ctx.set_forkserver_preload(["sim"])  # import once in the server, not per worker
            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as ex:
                futs = [ex.submit(_run_one, job) for job in jobs]
                for fut in tqdm(
                    as_completed(futs), total=len(futs), disable=not progress, desc="chains"
                ):
                    results.append(fut.result())
    order = {j["out"]: i for i, j in enumerate(jobs)}
    results.sort(key=lambda r: order.get(r["file"], len(order)))
    summary = od / "ensemble_summary.json"
    if summary.exists():
        _move_aside(summary)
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
