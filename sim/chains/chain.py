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

Everything is stored in a crash-safe run file (`sim.chains.store`); a killed chain resumes
exactly (`resume=True`).
"""

from __future__ import annotations

import dataclasses
import datetime
import math
import os
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..packing import Packing
from .store import RunWriter, cycle_seed, deposit_seed, load_run

MAX_N = 1_000_000
MAX_CONFIGS = 1_000_000
MAX_AMPLITUDE = 10.0
PHI_MAX_PHYSICAL = 0.7405  # close packing (pi / sqrt 18)


class SteadyStateError(RuntimeError):
    """The chain did not reach (or could not characterise) its steady state in budget."""


# ---------------------------------------------------------------------------- statistics
def _autocov_fft(x: np.ndarray) -> np.ndarray:
    n = x.size
    f = np.fft.rfft(x - x.mean(), n=2 * n)
    acov = np.fft.irfft(f * np.conjugate(f))[:n] / n
    return acov


def autocorrelation_time(
    x: Any, *, c: float = 5.0, return_window: bool = False
) -> float | tuple[float, int]:
    """Integrated autocorrelation time ``tau = 1 + 2 sum_{t=1}^{M} rho(t)`` of a series.

    The window M is chosen by Sokal's automatic windowing: the smallest M with
    ``M >= c * tau(M)`` (``c = 5`` by default). With this convention independent samples
    have tau = 1 and the variance of the mean of N samples is ``sigma^2 tau / N``; an
    AR(1) series ``x_t = a x_{t-1} + noise`` has tau = (1 + a) / (1 - a). The statistical
    error is about ``tau * sqrt(2 (2M + 1) / N)`` (Madras & Sokal 1988); reliable estimates
    need N >~ 50 tau. If no window satisfies the rule (series too short) the estimate at
    the largest window is returned. A constant series returns 1.

    **Arguments:**

    - `x`: 1-D series (at least 4 finite values).
    - `c`: Sokal's window constant.
    - `return_window`: also return M.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1 or x.size < 4:
        raise ValueError(f"autocorrelation_time: need a 1-D series of >= 4 values, got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("autocorrelation_time: series contains NaN or inf")
    if not (np.isfinite(c) and c > 0):
        raise ValueError(f"autocorrelation_time: c must be positive, got {c}")
    acov = _autocov_fft(x)
    if acov[0] <= 0:
        return (1.0, 0) if return_window else 1.0
    rho = acov / acov[0]
    taus = 2.0 * np.cumsum(rho) - 1.0  # taus[M] = 1 + 2 sum_{t=1}^{M} rho(t)
    ok = np.arange(taus.size) >= c * taus
    m = int(np.argmax(ok)) if np.any(ok) else taus.size - 1
    tau = float(max(taus[m], 1e-12))
    return (tau, m) if return_window else tau


def block_mean_error(
    x: Any, *, tau: float | None = None, min_blocks: int = 5
) -> tuple[float, float, int]:
    """Mean and standard error of a correlated series by block (batch) means.

    Blocks are ``ceil(2 tau)`` long (tau from `autocorrelation_time` when not given), so
    block means are nearly independent; if that leaves fewer than `min_blocks` blocks the
    series is cut into `min_blocks` blocks instead. Returns ``(mean, standard error,
    number of blocks)``; the error is the standard deviation of the block means over
    ``sqrt(blocks)``. Values past the last full block are dropped from the error (not from
    the mean)."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1 or x.size < 2 * min_blocks:
        raise ValueError(
            f"block_mean_error: need a 1-D series of >= {2 * min_blocks} values, got {x.shape}"
        )
    if tau is None:
        tau = float(autocorrelation_time(x))
    b = max(1, math.ceil(2.0 * tau))
    nb = x.size // b
    if nb < min_blocks:
        nb = min_blocks
        b = x.size // nb
    means = x[: nb * b].reshape(nb, b).mean(axis=1)
    return float(x.mean()), float(means.std(ddof=1) / math.sqrt(nb)), int(nb)


def _as_series_matrix(series: Any) -> tuple[list[str], np.ndarray]:
    if isinstance(series, Mapping):
        names = list(series.keys())
        arr = np.array([np.asarray(series[k], dtype=np.float64) for k in names])
    else:
        arr = np.asarray(series, dtype=np.float64)
        if arr.ndim == 1:
            arr = arr[None, :]
        names = [str(i) for i in range(arr.shape[0])]
    if arr.ndim != 2:
        raise ValueError("detect_steady_state: series must be 1-D, 2-D or a mapping of 1-D")
    if not np.all(np.isfinite(arr)):
        raise ValueError("detect_steady_state: series contains NaN or inf")
    return names, arr


def _windows_agree(x: np.ndarray, t: int, window: int, z: float) -> bool:
    a = x[t - 2 * window : t - window]
    b = x[t - window : t]
    ma, mb = a.mean(), b.mean()
    # fluctuations from the residuals about each window's least-squares line: neither a
    # step between the windows nor a drift inside them may pass for noise or for slow
    # correlation (which would widen the error bar and let a drift through)
    u = np.arange(window) - 0.5 * (window - 1)
    ra = a - ma - u * (u @ (a - ma)) / (u @ u)
    rb = b - mb - u * (u @ (b - mb)) / (u @ u)
    resid = np.concatenate([ra, rb])
    if not np.any(np.abs(resid) > 1e-12 * max(1.0, abs(ma))):
        return bool(abs(ma - mb) <= 1e-12 * max(1.0, abs(ma)))
    tau = max(1.0, float(autocorrelation_time(resid)))
    var = float(resid @ resid) / (2 * window - 4)
    se = math.sqrt(2.0 * var * tau / window)
    return bool(abs(ma - mb) <= z * se)


def detect_steady_state(
    series: Any,
    *,
    window: int = 20,
    z: float = 2.0,
    confirm: int | None = None,
    start: int | None = None,
) -> int | None:
    """First time ``t`` (number of values consumed) at which the series looks stationary.

    At each ``t >= 2 window`` the last two windows ``[t - 2W, t - W)`` and ``[t - W, t)``
    are compared: their means must agree within ``z`` standard errors of the difference,
    ``se^2 = 2 var tau / W``, with the variance and the integrated autocorrelation time
    (`autocorrelation_time`) of the residuals about each window's least-squares line
    (so that a drift inside the windows cannot inflate the error bar). Every
    observable (rows of a 2-D array or values of a mapping, e.g. ``{"phi": ..., "Z":
    ...}``) must pass at the same t. Returns that t (everything before it is warm-up),
    or ``None`` if no t qualifies.

    The test must hold at `confirm` consecutive times ``t - confirm + 1 .. t`` (default
    ``window // 2``): a single two-window t-test at level ~5 % (z = 2) is passed by
    chance now and then by a drift of a few standard errors when it is repeated after
    every cycle; requiring a run of passes suppresses that. A stationary series is
    detected after about ``2 window + confirm`` values. `start` skips earlier times.
    """
    window = int(window)
    if window < 3:
        raise ValueError(f"detect_steady_state: window must be >= 3, got {window}")
    if not (np.isfinite(z) and z > 0):
        raise ValueError(f"detect_steady_state: z must be positive, got {z}")
    confirm = max(1, window // 2) if confirm is None else int(confirm)
    if confirm < 1:
        raise ValueError(f"detect_steady_state: confirm must be >= 1, got {confirm}")
    _, arr = _as_series_matrix(series)
    first = 2 * window + confirm - 1
    t0 = first if start is None else max(first, int(start))
    for t in range(t0, arr.shape[1] + 1):
        if all(
            _windows_agree(row, u, window, z) for u in range(t - confirm + 1, t + 1) for row in arr
        ):
            return t
    return None


# ---------------------------------------------------------------------------- cell, params
def default_cell(n: int, *, aspect: float = 1.5, phi: float = 0.58) -> tuple[float, float]:
    """A square cell for `n` mobile spheres: ``lx = ly = L`` with the deposit about
    `aspect` times as high as wide at volume fraction `phi`, i.e.
    ``L = (n pi / 6 / (phi aspect))^(1/3)`` rounded to 0.01. For n = 2200 this gives
    L = 10.98 and a height of ~16 d (the bulk slab then excludes 3 d at the base and the
    surface, `sim.volume_fraction`)."""
    n = _check_n(n)
    length = (n * math.pi / 6.0 / (phi * aspect)) ** (1.0 / 3.0)
    length = round(length, 2)
    return length, length


def _check_int(name: str, value: Any, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise ValueError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if not lo <= value <= hi:
        raise ValueError(f"{name} = {value} is out of range: must be in [{lo}, {hi}]")
    return value


def _check_n(n: Any) -> int:
    return _check_int("n (number of spheres)", n, 1, MAX_N)


def _check_float(name: str, value: Any, lo: float, hi: float, *, open_lo: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v > hi or v < lo or (open_lo and v == lo):
        lo_s = f"({lo}" if open_lo else f"[{lo}"
        raise ValueError(f"{name} = {value!r} is out of range: must be in {lo_s}, {hi}]")
    return v


def check_amplitude(a: Any) -> float:
    """Validate a shaking amplitude A (the dilation z -> z_base + (1 + A)(z - z_base))."""
    return _check_float("amplitude (shaking amplitude A)", a, 0.0, MAX_AMPLITUDE, open_lo=True)


def check_target_phi(phi: Any) -> float:
    """Validate a target volume fraction (0 < phi < close packing 0.7405)."""
    return _check_float("phi (target volume fraction)", phi, 0.0, PHI_MAX_PHYSICAL, open_lo=True)


def _params_object(params: Any, amplitude: float | None) -> Any:
    import sim

    rp = sim.RestructureParams
    if params is None:
        obj = rp()
    elif isinstance(params, rp):
        obj = params
    elif isinstance(params, Mapping):
        obj = rp.from_dict(dict(params))
    else:
        raise ValueError(f"params must be a RestructureParams or a dict, got {type(params)}")
    if amplitude is not None:
        obj = dataclasses.replace(obj, amplitude=check_amplitude(amplitude))
    else:
        check_amplitude(obj.amplitude)
    return obj


# ---------------------------------------------------------------------------- cycles
def observe(packing: Packing, settings: Mapping[str, Any]) -> dict[str, float]:
    """Per-cycle observables: bulk Phi, bulk Z (contact tolerance `contact_tol`) and the
    number of unstable spheres."""
    from ..observables import coordination, volume_fraction

    mb, mt = settings["margin_bottom"], settings["margin_top"]
    try:
        phi = volume_fraction(packing, margin_bottom=mb, margin_top=mt)
        zc = coordination(packing, tol=settings["contact_tol"], margin_bottom=mb, margin_top=mt)
    except ValueError as exc:
        raise ValueError(
            f"n = {settings['n']} spheres in a {settings['lx']} x {settings['ly']} cell: {exc}"
        ) from None
    return {"phi": phi, "Z": zc, "n_unstable": packing.n_unstable}


def _deposit(settings: Mapping[str, Any]) -> Packing:
    import sim

    return sim.deposit(
        settings["n"], lx=settings["lx"], ly=settings["ly"], seed=deposit_seed(settings["seed"])
    )


def _cycle(packing: Packing, params: Any, seed: int, k: int) -> Packing:
    import sim

    return sim.restructure(packing, params, seed=cycle_seed(seed, k))


def _default_contact_tol(params: Any) -> float:
    from ..observables import DEFAULT_CONTACT_TOL

    for name in ("contact_tol", "contact_tolerance"):
        if hasattr(params, name):
            return float(getattr(params, name))
    return DEFAULT_CONTACT_TOL


# ---------------------------------------------------------------------------- the chain
def _or(value: Any, default: Any) -> Any:
    return default if value is None else value


def _move_aside(path: Path) -> Path:
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%S")
    for k in range(1000):
        suffix = f".old-{stamp}" + (f"-{k}" if k else "")
        new = path.with_name(path.stem + suffix + path.suffix)
        if not new.exists():
            os.rename(path, new)
            return new
    raise FileExistsError(f"cannot find a free name to move {path} aside")


def _log(enabled: bool, msg: str) -> None:
    if enabled:
        from tqdm import tqdm

        tqdm.write(msg, file=sys.stderr)


def _decide(
    series: Mapping[str, np.ndarray], c: int, commit: dict[str, Any], s: Mapping[str, Any]
) -> tuple[bool, dict[str, Any]]:
    """Advance the chain's phase after cycle `c` (series up to index c). Pure function
    of the series and the previous decisions, so a resumed chain decides identically.
    Returns (store this cycle?, new decisions)."""
    d = dict(commit)
    phase = d["phase"]
    if phase == "warmup":
        steady = False
        if s["warmup"] is not None:
            steady = c >= s["warmup"]
        elif c + 1 >= 2 * s["window"] + max(1, s["window"] // 2) - 1:
            sub = {k: series[k][: c + 1] for k in ("phi", "Z")}
            steady = detect_steady_state(sub, window=s["window"], z=s["z"], start=c + 1) == c + 1
        if steady:
            w = c if s["warmup"] is None else s["warmup"]  # a fixed warm-up may be 0
            d["warmup_cycles"] = w
            if s["every"] is not None:
                d.update(phase="sampling", spacing=s["every"], next_sample=w + s["every"])
                if c == d["next_sample"]:  # warmup = 0: the first cycle is sampled
                    d["next_sample"] = c + d["spacing"]
                    return True, d
            else:
                d.update(phase="tau", tau_start=c)
        elif c >= s["max_warmup"]:
            d["phase"], d["failed_phase"] = "failed", "warmup"
            d["failure"] = (
                f"no steady state detected within max_warmup = {s['max_warmup']} cycles "
                f"(window {s['window']}, z {s['z']})"
            )
        return False, d
    if phase == "tau":
        x = series["phi"][d["tau_start"] + 1 : c + 1]
        if x.size >= max(4, s["min_tau_cycles"]):
            tau = float(autocorrelation_time(x))
            if x.size >= s["tau_factor"] * tau:
                spacing = max(1, math.ceil(s["spacing_factor"] * tau))
                d.update(phase="sampling", tau_phi=tau, spacing=spacing, next_sample=c + spacing)
            elif x.size >= s["max_warmup"]:
                d["phase"], d["failed_phase"] = "failed", "tau"
                d["failure"] = (
                    f"autocorrelation time of Phi not resolved: tau = {tau:.1f} cycles from "
                    f"{x.size} cycles (need {s['tau_factor']} x tau; max_warmup = "
                    f"{s['max_warmup']})"
                )
        return False, d
    if phase == "sampling":
        if c == d["next_sample"]:
            if s.get("adaptive_spacing") and s["every"] is None:
                # tau from every steady cycle so far: the first estimate (from ~50 tau
                # cycles) has a ~60 % error; the spacing follows a larger tau, never a
                # smaller one
                x = series["phi"][d["tau_start"] + 1 : c + 1]
                tau = float(autocorrelation_time(x))
                d["tau_phi_running"] = tau
                d["spacing"] = max(d["spacing"], math.ceil(s["spacing_factor"] * tau))
            d["next_sample"] = c + d["spacing"]
            return True, d
        return False, d
    raise RuntimeError(f"chain in unexpected phase {phase!r}")


def run_chain(
    out: str | os.PathLike[str],
    *,
    n: int | None = None,
    configs: int | None = None,
    seed: int | None = None,
    lx: float | None = None,
    ly: float | None = None,
    amplitude: float | None = None,
    phi: float | None = None,
    calibration: Any = None,
    params: Any = None,
    every: int | None = None,
    warmup: int | None = None,
    max_warmup: int | None = None,
    window: int | None = None,
    z: float | None = None,
    spacing_factor: float | None = None,
    min_tau_cycles: int | None = None,
    tau_factor: float | None = None,
    margin_bottom: float | None = None,
    margin_top: float | None = None,
    contact_tol: float | None = None,
    adaptive_spacing: bool = True,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
) -> Path:
    """Run (or resume) a steady-state chain and store its configurations in `out`.

    **Arguments:**

    - `out`: the run file (HDF5, `sim.chains.store`). An existing file is refused unless
      `resume` (continue it) or `force` (move it aside to ``<stem>.old-<UTC time>.h5``;
      nothing stored is ever deleted or overwritten).
    - `n`: mobile spheres (the rough base comes on top, `sim.deposit`).
    - `configs`: configurations to store. On resume it may be raised to extend a run.
    - `seed`: master seed (>= 0); cycle k uses `sim.chains.store.cycle_seed` (seed, k).
    - `lx`, `ly`: cell (default `default_cell` (n)).
    - `amplitude`: shaking amplitude A (overrides ``params.amplitude``); or `phi`: a
      target bulk volume fraction, turned into A by `sim.chains.calibrate.amplitude_for_phi`
      with the `calibration` table (a `CalibrationTable` or the path of its JSON).
    - `params`: `sim.RestructureParams` (or its dict) for every other knob.
    - `every`: store every `every` cycles instead of ``ceil(spacing_factor * tau)``.
    - `warmup`: a fixed warm-up length in cycles instead of detecting the steady state
      (for tests and for repeating a known protocol).
    - `max_warmup` (default 2000): cycles allowed for the warm-up, and for the tau
      measurement; past them the chain stops with `SteadyStateError` (its file keeps
      everything, and ``resume`` with a larger `max_warmup` continues it).
    - `window`, `z` (defaults 20, 2.0): steady-state test (`detect_steady_state`).
    - `spacing_factor`, `min_tau_cycles`, `tau_factor` (defaults 2.0, 100, 50.0): tau is
      measured on at least ``max(min_tau_cycles, tau_factor * tau)`` steady cycles;
      spacing = ``ceil(spacing_factor * tau)``.

    On resume, every setting left ``None`` is taken from the file; one given must equal
    the stored value (`ValueError` naming it), except `configs` and `max_warmup`, which
    may be raised.
    - `adaptive_spacing`: at every stored configuration tau is re-estimated on all steady
      cycles so far and the spacing raised to ``ceil(spacing_factor * tau)`` if that is
      larger (never lowered): the first estimate, from ~`tau_factor` x tau cycles, has a
      relative error of ~sqrt(20 / tau_factor) (Madras-Sokal with M = 5 tau).
    - `margin_bottom`, `margin_top`, `contact_tol`: bulk slab and contact tolerance of
      the per-cycle Phi and Z (defaults of `sim.observables`; contact tolerance of the
      params when they have one).
    - `progress`: tqdm bar over cycles and one line per stored configuration (stderr).

    Returns the path of the run file. Read it with `sim.load_run`.
    """
    from tqdm import tqdm

    out = Path(out)
    if out.suffix.lower() not in (".h5", ".hdf5"):
        raise ValueError(f"out = {str(out)!r}: a run file must end in .h5 or .hdf5")
    if not out.parent.exists():
        raise FileNotFoundError(f"out = {str(out)!r}: directory {out.parent} does not exist")
    if resume and force:
        raise ValueError("resume and force exclude each other (continue the file, or move it)")

    # cheap checks first, so a bad value is named before anything runs
    if n is not None:
        n = _check_n(n)
    if amplitude is not None:
        amplitude = check_amplitude(amplitude)
    if phi is not None:
        phi = check_target_phi(phi)
    if configs is not None:
        configs = _check_int("configs", configs, 1, MAX_CONFIGS)
    if seed is not None:
        seed = _check_int("seed", seed, 0, 2**63 - 1)
    if every is not None:
        every = _check_int("every (spacing in cycles)", every, 1, 10**7)
    if warmup is not None:
        warmup = _check_int("warmup (cycles)", warmup, 0, 10**7)

    given: dict[str, Any] = {
        "n": n,
        "lx": lx,
        "ly": ly,
        "seed": seed,
        "every": every,
        "warmup": warmup,
        "target_phi": phi,
        "window": window,
        "z": z,
        "spacing_factor": spacing_factor,
        "min_tau_cycles": min_tau_cycles,
        "tau_factor": tau_factor,
        "margin_bottom": margin_bottom,
        "margin_top": margin_top,
        "contact_tol": contact_tol,
    }
    if out.exists() and resume:
        writer = RunWriter.open(out)
        try:
            _check_resume(writer, given, params, amplitude, configs)
            if configs is not None and configs != writer.settings["configs"]:
                writer.update_settings(configs=configs)
            if max_warmup is not None and max_warmup != writer.settings["max_warmup"]:
                mw = _check_int("max_warmup (cycles)", max_warmup, 1, 10**8)
                if mw < writer.settings["max_warmup"]:
                    raise ValueError(
                        f"{out}: max_warmup may only be raised on resume (stored "
                        f"{writer.settings['max_warmup']}, given {mw})"
                    )
                writer.update_settings(max_warmup=mw)
                if writer.commit.get("phase") == "failed":
                    c = dict(writer.commit)
                    c["phase"] = c.pop("failed_phase")
                    c.pop("failure", None)
                    writer.set_commit(c)
            return _drive(writer, progress=progress, tqdm=tqdm)
        finally:
            writer.close()

    if out.exists():
        if not force:
            raise FileExistsError(
                f"{out} exists; pass resume (--resume) to continue it or force (--force) to "
                "move it aside (nothing is ever overwritten)"
            )
        moved = _move_aside(out)
        _log(progress, f"{out}: existing file moved aside to {moved}")

    # ---- a new run: validate everything
    if n is None or configs is None or seed is None:
        missing = [k for k, v in (("n", n), ("configs", configs), ("seed", seed)) if v is None]
        raise ValueError(f"a new run needs {', '.join(missing)}")
    if (lx is None) != (ly is None):
        raise ValueError("give both lx and ly, or neither (default_cell)")
    if lx is None:
        lx, ly = default_cell(n)
    lx = _check_float("lx (cell width)", lx, 2.0, 1e4)
    ly = _check_float("ly (cell depth)", ly, 2.0, 1e4)
    window = _check_int("window (steady-state window, cycles)", _or(window, 20), 3, 10**6)
    max_warmup = _check_int("max_warmup (cycles)", _or(max_warmup, 2000), 2 * window, 10**8)
    z = _check_float("z (steady-state test)", _or(z, 2.0), 0.0, 100.0, open_lo=True)
    spacing_factor = _check_float(
        "spacing_factor", _or(spacing_factor, 2.0), 0.0, 1e3, open_lo=True
    )
    min_tau_cycles = _check_int("min_tau_cycles", _or(min_tau_cycles, 100), 4, 10**8)
    tau_factor = _check_float("tau_factor", _or(tau_factor, 50.0), 0.0, 1e4)

    calib_dict = None
    if phi is not None:
        if amplitude is not None:
            raise ValueError("give either amplitude or phi (a target volume fraction), not both")
        if calibration is None:
            raise ValueError(
                "phi (target volume fraction) needs a calibration table: run "
                "`bridgestat calibrate` (sim.chains.calibrate) and pass it as calibration"
            )
        from .calibrate import amplitude_for_phi, matching_calibration

        table = matching_calibration(calibration, n=n, lx=lx, ly=ly, params=params)
        amplitude = amplitude_for_phi(phi, table)
        calib_dict = table.to_dict()
    p = _params_object(params, amplitude)

    from ..observables import DEFAULT_MARGIN_BOTTOM, DEFAULT_MARGIN_TOP

    settings: dict[str, Any] = {
        "n": n,
        "lx": lx,
        "ly": ly,
        "seed": seed,
        "configs": configs,
        "every": every,
        "warmup": warmup,
        "max_warmup": max_warmup,
        "window": window,
        "z": z,
        "spacing_factor": spacing_factor,
        "min_tau_cycles": min_tau_cycles,
        "tau_factor": tau_factor,
        "margin_bottom": float(DEFAULT_MARGIN_BOTTOM if margin_bottom is None else margin_bottom),
        "margin_top": float(DEFAULT_MARGIN_TOP if margin_top is None else margin_top),
        "contact_tol": float(_default_contact_tol(p) if contact_tol is None else contact_tol),
        "target_phi": phi,
        "calibration": calib_dict,
        "adaptive_spacing": bool(adaptive_spacing),
    }
    _log(progress, f"{out}: depositing n = {n} spheres in a {lx} x {ly} cell (seed {seed})")
    t0 = time.perf_counter()
    initial = _deposit(settings)
    obs = observe(initial, settings)
    obs["wall_s"] = time.perf_counter() - t0
    writer = RunWriter.create(
        out,
        settings=settings,
        params=p.to_dict(),
        initial=initial,
        observables=obs,
        commit={"phase": "warmup"},
    )
    try:
        return _drive(writer, progress=progress, tqdm=tqdm)
    finally:
        writer.close()


def _check_resume(
    writer: RunWriter, given: Mapping[str, Any], params: Any, amplitude: Any, configs: Any
) -> None:
    s = writer.settings
    for key, val in given.items():
        if val is None:
            continue
        stored = s.get(key)
        same = (
            float(val) == float(stored)
            if isinstance(stored, (int, float)) and not isinstance(stored, bool)
            else val == stored
        )
        if not same:
            raise ValueError(
                f"{writer.path}: cannot resume with {key} = {val!r}: the run was started "
                f"with {key} = {stored!r}"
            )
    if params is not None or amplitude is not None:
        import sim

        stored_p = sim.RestructureParams.from_dict(writer.params)
        want = _params_object(params if params is not None else stored_p, amplitude)
        if want.to_dict() != stored_p.to_dict():
            diff = [k for k in stored_p.to_dict() if want.to_dict().get(k) != stored_p.to_dict()[k]]
            raise ValueError(
                f"{writer.path}: cannot resume with different restructuring parameters "
                f"({', '.join(diff)})"
            )


def _drive(writer: RunWriter, *, progress: bool, tqdm: Any) -> Path:
    import sim

    s = writer.settings
    p = sim.RestructureParams.from_dict(writer.params)
    packing, c = writer.state()
    series_lists = {k: list(v) for k, v in writer.series().items()}
    commit = {
        k: v
        for k, v in writer.commit.items()
        if k not in ("n_cycles", "n_configs", "state_slot", "state_cycle")
    }
    n_cfg = int(writer.commit["n_configs"])
    if commit["phase"] == "failed":
        raise SteadyStateError(f"{writer.path}: {commit.get('failure')}")
    if commit["phase"] == "done" and n_cfg < s["configs"]:
        commit["phase"] = "sampling"  # extended run
        writer.update_commit(phase="sampling")
    if n_cfg >= s["configs"]:
        _log(progress, f"{writer.path}: complete ({n_cfg} configurations)")
        return writer.path
    if c > 0:
        _log(progress, f"{writer.path}: resuming at cycle {c} ({n_cfg} configurations stored)")

    def _total() -> int | None:
        if commit["phase"] != "sampling":
            return None
        left = s["configs"] - n_cfg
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
        while n_cfg < s["configs"]:
            k = c + 1
            t0 = time.perf_counter()
            packing = _cycle(packing, p, s["seed"], k)
            obs = observe(packing, s)
            obs["wall_s"] = time.perf_counter() - t0
            for key in series_lists:
                series_lists[key].append(obs[key])
            arrays = {key: np.asarray(v) for key, v in series_lists.items()}
            store, commit = _decide(arrays, k, commit, s)
            if store:
                n_cfg += 1
                if n_cfg >= s["configs"]:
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
