"""Steady-state chains of restructuring cycles (ALGORITHMS.md section 1, "A long chain of
cycles reaches a steady state").

A chain starts from a sequential drop-and-roll deposit (`sim.deposit`, cycle 0) and
applies restructuring cycles (`sim.restructure`, cycles 1, 2, ...). After every cycle
it measures the bulk volume fraction Phi (`sim.volume_fraction`) and the mean
coordination Z (`sim.coordination`). It then

1. **warms up** until the steady state is *detected* (`detect_steady_state`): the means
   of Phi and Z over the last two windows of `window` cycles agree within `z` combined
   standard errors (autocorrelation-corrected); every cycle up to the detection counts
   as warm-up;
2. **measures the integrated autocorrelation time** tau of Phi
   (`autocorrelation_time`, Sokal's automatic windowing) on a stretch of steady-state
   cycles at least `min_tau_cycles` long and at least `tau_factor` x tau;
3. **samples** configurations every ``spacing = ceil(spacing_factor * tau)`` cycles
   (or every `every` cycles when given) until `configs` are stored; at each stored
   configuration tau is re-estimated on all steady cycles so far and the spacing is
   raised if the better estimate asks for it (`adaptive_spacing`).

The paper sampled ~100 configurations one every 100 cycles; here the spacing is
measured, not assumed. With the convention ``tau = 1 + 2 sum_t rho(t)`` (so that the
variance of a mean of M samples is ``sigma^2 tau / M``; an AR(1) series with
coefficient a has tau = (1 + a)/(1 - a)), the default spacing of 2 tau leaves
correlations ``rho <~ exp(-2 tau / tau_exp) ~ exp(-4)`` between stored configurations.

What a chain does is fixed by one `sim.chains.spec.ChainSpec` (system, restructuring
parameters, steady-state rule, sampling policy), validated when it is built and stored
whole in the run file. Everything is stored in a crash-safe run file
(`sim.chains.store`); a killed chain resumes exactly (``run_chain(spec, out,
resume=True)``).
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..engine.deposit import deposit
from ..engine.restructure import RestructureParams, restructure
from ..observables import coordination, volume_fraction
from ..packing import Packing
from .spec import ChainSpec
from .store import (
    COMMIT_BOOKKEEPING,
    RunFileError,
    RunWriter,
    check_run_output,
    cycle_seed,
    deposit_seed,
    load_run,
    move_aside,
    run_lock,
)
from .timeseries import autocorrelation_time, block_mean_error, detect_steady_state


class SteadyStateError(RuntimeError):
    """The chain did not reach (or could not characterise) its steady state in budget."""


# ---------------------------------------------------------------------------- cycles
def observe(packing: Packing, spec: ChainSpec) -> dict[str, float]:
    """Per-cycle observables: bulk Phi, bulk Z (contact tolerance ``spec.contact_tol``)
    and the number of unstable spheres, in the bulk slab of ``spec``'s margins."""
    mb, mt = spec.margin_bottom, spec.margin_top
    try:
        phi = volume_fraction(packing, margin_bottom=mb, margin_top=mt)
        zc = coordination(packing, tol=spec.contact_tol, margin_bottom=mb, margin_top=mt)
    except ValueError as exc:
        raise ValueError(f"n = {spec.n} spheres in a {spec.lx} x {spec.ly} cell: {exc}") from None
    return {"phi": phi, "Z": zc, "n_unstable": packing.n_unstable}


def initial_deposit(spec: ChainSpec) -> Packing:
    """Cycle 0 of the chain: the sequential drop-and-roll deposit of ``spec.n`` spheres
    (seed `sim.chains.store.deposit_seed` (spec.seed))."""
    return deposit(spec.n, lx=spec.lx, ly=spec.ly, seed=deposit_seed(spec.seed))


def restructure_cycle(packing: Packing, params: RestructureParams, seed: int, k: int) -> Packing:
    """Cycle ``k >= 1`` of the chain with master seed `seed` (seed
    `sim.chains.store.cycle_seed` (seed, k), so any cycle can be repeated alone)."""
    return restructure(packing, params, seed=cycle_seed(seed, k))


# ---------------------------------------------------------------------------- the chain
def _log(enabled: bool, msg: str) -> None:
    if enabled:
        from tqdm import tqdm

        tqdm.write(msg, file=sys.stderr)


def _decide(
    series: Mapping[str, np.ndarray], c: int, commit: dict[str, Any], spec: ChainSpec
) -> tuple[bool, dict[str, Any]]:
    """Advance the chain's phase after cycle `c` (series up to index c). Pure function
    of the series and the previous decisions, so a resumed chain decides identically.
    Returns (store this cycle?, new decisions)."""
    st, sa = spec.steady, spec.sampling
    d = dict(commit)
    phase = d["phase"]
    if phase == "warmup":
        steady = False
        if st.warmup is not None:
            steady = c >= st.warmup
        elif c + 1 >= 2 * st.window + max(1, st.window // 2) - 1:
            sub = {k: series[k][: c + 1] for k in ("phi", "Z")}
            steady = detect_steady_state(sub, window=st.window, z=st.z, start=c + 1) == c + 1
        if steady:
            w = c if st.warmup is None else st.warmup  # a fixed warm-up may be 0
            d["warmup_cycles"] = w
            if sa.every is not None:
                d.update(phase="sampling", spacing=sa.every, next_sample=w + sa.every)
                if c == d["next_sample"]:  # warmup = 0: the first cycle is sampled
                    d["next_sample"] = c + d["spacing"]
                    return True, d
            else:
                d.update(phase="tau", tau_start=c)
        elif c >= st.max_warmup:
            d["phase"], d["failed_phase"] = "failed", "warmup"
            d["failure"] = (
                f"no steady state detected within max_warmup = {st.max_warmup} cycles "
                f"(window {st.window}, z {st.z})"
            )
        return False, d
    if phase == "tau":
        x = series["phi"][d["tau_start"] + 1 : c + 1]
        if x.size >= max(4, st.min_tau_cycles):
            tau = float(autocorrelation_time(x))
            if x.size >= st.tau_factor * tau:
                spacing = max(1, math.ceil(sa.spacing_factor * tau))
                d.update(phase="sampling", tau_phi=tau, spacing=spacing, next_sample=c + spacing)
            elif x.size >= st.max_warmup:
                d["phase"], d["failed_phase"] = "failed", "tau"
                d["failure"] = (
                    f"autocorrelation time of Phi not resolved: tau = {tau:.1f} cycles from "
                    f"{x.size} cycles (need {st.tau_factor} x tau; max_warmup = "
                    f"{st.max_warmup})"
                )
        return False, d
    if phase == "sampling":
        if c == d["next_sample"]:
            if sa.adaptive_spacing and sa.every is None:
                # tau from every steady cycle so far: the first estimate (from ~50 tau
                # cycles) has a ~60 % error; the spacing follows a larger tau, never a
                # smaller one
                x = series["phi"][d["tau_start"] + 1 : c + 1]
                tau = float(autocorrelation_time(x))
                d["tau_phi_running"] = tau
                d["spacing"] = max(d["spacing"], math.ceil(sa.spacing_factor * tau))
            d["next_sample"] = c + d["spacing"]
            return True, d
        return False, d
    raise RuntimeError(f"chain in unexpected phase {phase!r}")


def run_chain(
    spec: ChainSpec | str | os.PathLike[str],
    out: str | os.PathLike[str] | None = None,
    *,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    **keywords: Any,
) -> Path:
    """Run (or resume) the steady-state chain `spec` and store its configurations in `out`.

    **Arguments:**

    - `spec`: the `ChainSpec` (system, restructuring parameters, steady-state rule,
      sampling policy). It is stored whole in the run file (``sim.load_run(out).spec``).
    - `out`: the run file (HDF5, `sim.chains.store`). An existing file is refused unless
      `resume` (continue it) or `force` (move it aside to ``<stem>.old-<UTC time>.h5``;
      nothing stored is ever deleted or overwritten). The output is checked (name,
      folder, writable) before anything runs, and the run file's lock
      (`sim.chains.store.run_lock`) is held while it is written or moved aside: a file
      that another process is writing is refused (`RunFileError`).
    - `resume`: continue `out` when it exists (and start it when it does not). The
      stored spec must equal `spec` except ``sampling.configs`` (any value: raise it to
      extend a run) and ``steady.max_warmup`` (may only be raised: a chain that failed
      to reach its steady state then continues).
    - `progress`: tqdm bar over cycles and one line per stored configuration (stderr).

    The older keyword form ``run_chain(out, n=..., configs=..., seed=..., amplitude=...
    or phi=... with calibration=..., params=..., every=..., warmup=..., ...)`` still
    works: the keywords (those of `ChainSpec.from_keywords`) build the spec. With
    ``resume=True`` the keywords may be left out: every keyword not given is taken from
    the stored spec, one given must equal the stored value (`ValueError` naming it),
    except `configs` and `max_warmup`.

    Returns the path of the run file. Read it with `sim.load_run`.
    """
    if isinstance(spec, ChainSpec):
        if out is None:
            raise ValueError("run_chain(spec, out): out (the run file) is missing")
        if keywords:
            raise ValueError(
                f"run_chain(spec, out): the spec holds every setting; unexpected keyword(s) "
                f"{', '.join(sorted(keywords))}"
            )
        given: ChainSpec | dict[str, Any] = spec
    else:
        if out is not None:
            raise ValueError("run_chain: give a ChainSpec and out, or out and keywords")
        out, given = spec, {k: v for k, v in keywords.items() if v is not None}
    out = Path(out)
    if resume and force:
        raise ValueError("resume and force exclude each other (continue the file, or move it)")
    check_run_output(out)
    continuing = resume and out.exists()
    if not continuing and isinstance(given, dict):
        given = ChainSpec.from_keywords(**given)  # a new run: validate everything first
    with run_lock(out):
        if continuing:
            writer = RunWriter.open(out)
            try:
                new = _resumed_spec(writer, given)
                return _drive(writer, new, progress=progress)
            finally:
                writer.close()
        assert isinstance(given, ChainSpec)
        if out.exists():
            if not force:
                raise FileExistsError(
                    f"{out} exists; pass resume (--resume) to continue it or force (--force) "
                    "to move it aside (nothing is ever overwritten)"
                )
            moved = move_aside(out)
            _log(progress, f"{out}: existing file moved aside to {moved}")
        return _start(given, out, progress=progress)


def _start(spec: ChainSpec, out: Path, *, progress: bool) -> Path:
    _log(
        progress,
        f"{out}: depositing n = {spec.n} spheres in a {spec.lx} x {spec.ly} cell "
        f"(seed {spec.seed})",
    )
    t0 = time.perf_counter()
    initial = initial_deposit(spec)
    obs = observe(initial, spec)
    obs["wall_s"] = time.perf_counter() - t0
    writer = RunWriter.create(
        out,
        settings=spec.to_settings(),
        params=spec.params.to_dict(),
        spec=spec.to_dict(),
        initial=initial,
        observables=obs,
        commit={"phase": "warmup"},
    )
    try:
        return _drive(writer, spec, progress=progress)
    finally:
        writer.close()


_EXTENSIBLE = ("configs", "max_warmup")


def _resumed_spec(writer: RunWriter, given: ChainSpec | Mapping[str, Any]) -> ChainSpec:
    """The spec a resumed chain continues with: the stored one, with `configs` and a
    raised `max_warmup` taken from `given` (a spec, or the keywords given); anything
    else that differs is refused, naming it."""
    path = writer.path
    stored = writer.spec
    if stored is None:
        raise RunFileError(
            f"{path}: the run's settings do not describe a chain (not written by "
            "run_chain); it cannot be continued"
        )
    if isinstance(given, ChainSpec):
        new = given
    else:
        kw = dict(given)
        amplitude = kw.pop("amplitude", None)
        if amplitude is not None:
            want = RestructureParams.from_dict({**stored.params.to_dict(), "amplitude": amplitude})
            if want.amplitude != stored.params.amplitude:
                raise ValueError(
                    f"{path}: cannot resume with different restructuring parameters (amplitude)"
                )
        mw = kw.get("max_warmup")
        if mw is not None and mw < stored.steady.max_warmup:
            raise ValueError(
                f"{path}: max_warmup may only be raised on resume (stored "
                f"{stored.steady.max_warmup}, given {mw})"
            )
        new = stored.replace(**kw)
    a, b = new.to_settings(), stored.to_settings()
    for key, val in a.items():
        if key not in _EXTENSIBLE and val != b.get(key):
            raise ValueError(
                f"{path}: cannot resume with {key} = {val!r}: the run was started with "
                f"{key} = {b.get(key)!r}"
            )
    pa, pb = new.params.to_dict(), stored.params.to_dict()
    diff = [k for k in pb if pa.get(k) != pb[k]]
    if diff:
        raise ValueError(
            f"{path}: cannot resume with different restructuring parameters ({', '.join(diff)})"
        )
    if new.steady.max_warmup < stored.steady.max_warmup:
        raise ValueError(
            f"{path}: max_warmup may only be raised on resume (stored "
            f"{stored.steady.max_warmup}, given {new.steady.max_warmup})"
        )
    if new != stored or not writer.has_spec_record:
        writer.update_spec(new)
    if new.steady.max_warmup > stored.steady.max_warmup and writer.commit.get("phase") == "failed":
        c = dict(writer.commit)
        c["phase"] = c.pop("failed_phase")
        c.pop("failure", None)
        writer.set_commit(c)
    return new


def _drive(writer: RunWriter, spec: ChainSpec, *, progress: bool) -> Path:
    from tqdm import tqdm

    configs = spec.sampling.configs
    packing, c = writer.state()
    series_lists = {k: list(v) for k, v in writer.series().items()}
    commit = {k: v for k, v in writer.commit.items() if k not in COMMIT_BOOKKEEPING}
    n_cfg = int(writer.commit["n_configs"])
    if commit["phase"] == "failed":
        raise SteadyStateError(f"{writer.path}: {commit.get('failure')}")
    if commit["phase"] == "done" and n_cfg < configs:
        commit["phase"] = "sampling"  # extended run
        writer.update_commit(phase="sampling")
    if n_cfg >= configs:
        _log(progress, f"{writer.path}: complete ({n_cfg} configurations)")
        return writer.path
    if c > 0:
        _log(progress, f"{writer.path}: resuming at cycle {c} ({n_cfg} configurations stored)")

    def _total() -> int | None:
        if commit["phase"] != "sampling":
            return None
        left = configs - n_cfg
        return commit["next_sample"] + (left - 1) * commit["spacing"]

    bar = tqdm(
        total=_total(),
        initial=c,
        desc=writer.path.name,
        unit="cycle",
        disable=not progress,
        file=sys.stderr,
    )
    try:
        while n_cfg < configs:
            k = c + 1
            t0 = time.perf_counter()
            packing = restructure_cycle(packing, spec.params, spec.seed, k)
            obs = observe(packing, spec)
            obs["wall_s"] = time.perf_counter() - t0
            for key in series_lists:
                series_lists[key].append(obs[key])
            arrays = {key: np.asarray(v) for key, v in series_lists.items()}
            store, commit = _decide(arrays, k, commit, spec)
            if store:
                n_cfg += 1
                if n_cfg >= configs:
                    commit["phase"] = "done"
                    sampled = arrays["phi"][commit["warmup_cycles"] + 1 :]
                    if sampled.size >= 4:
                        commit["tau_phi_final"] = float(autocorrelation_time(sampled))
            writer.append_cycle(k, packing, obs, store=store, commit=commit)
            c = k
            if store:
                _log(
                    progress,
                    f"{writer.path.name}: stored configuration {n_cfg - 1} (cycle {k}, "
                    f"Phi = {obs['phi']:.4f}, Z = {obs['Z']:.3f}, unstable "
                    f"{obs['n_unstable']})",
                )
            if commit["phase"] == "failed":
                raise SteadyStateError(f"{writer.path}: {commit['failure']}")
            tot = _total()
            if tot is not None:
                bar.total = tot
            bar.set_postfix_str(
                f"{commit['phase']} Phi={obs['phi']:.4f} Z={obs['Z']:.2f} cfg={n_cfg}"
            )
            bar.update(1)
    finally:
        bar.close()
    tf = commit.get("tau_phi_final")
    _log(
        progress,
        f"{writer.path}: done, {n_cfg} configurations; warm-up {commit.get('warmup_cycles')} "
        f"cycles, tau_Phi = {commit.get('tau_phi')} (final {tf}), spacing "
        f"{commit.get('spacing')}",
    )
    return writer.path


def summarize_run(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Summary of a stored run: configurations, Phi and Z (mean and block standard error
    over the steady-state cycles), tau, warm-up, spacing, seconds per cycle, unstable
    spheres per cycle."""
    run = load_run(path)
    ser = run.series
    w = run.warmup_cycles
    out: dict[str, Any] = {
        "file": str(path),
        "n": run.settings["n"],
        "seed": run.seed,
        "amplitude": run.params.get("amplitude"),
        "target_phi": run.settings.get("target_phi"),
        "configs": len(run),
        "phase": run.phase,
        "cycles": int(ser["phi"].size - 1),
        "warmup_cycles": w,
        "tau_phi": run.tau_phi,
        "tau_phi_final": run.tau_phi_final,
        "spacing": run.spacing,
        "seconds_per_cycle": float(np.median(ser["wall_s"][1:])) if ser["phi"].size > 1 else None,
        "unstable_per_cycle": float(np.mean(ser["n_unstable"][1:]))
        if ser["phi"].size > 1
        else None,
    }
    if w is not None and ser["phi"].size - (w + 1) >= 10:
        for key in ("phi", "Z"):
            m, se, _ = block_mean_error(ser[key][w + 1 :])
            out[f"{key}_mean"], out[f"{key}_se"] = m, se
    if len(run):
        out["phi_configs_mean"] = float(run.phi.mean())
        out["Z_configs_mean"] = float(run.Z.mean())
    if len(run) >= 4:
        # decorrelation check: lag-1 correlation of Phi over stored configurations
        # (about N(0, 1/configs) for independent ones)
        out["phi_configs_lag1"] = float(np.corrcoef(run.phi[:-1], run.phi[1:])[0, 1])
    out["tau_phi_running"] = run.commit.get("tau_phi_running")
    return out
