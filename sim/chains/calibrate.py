"""Volume-fraction control: the steady-state bulk volume fraction Phi(A) against the
shaking amplitude A, and the amplitude for a target Phi.

The paper's packings have Phi ~ 0.55-0.61 (data at 0.56 and 0.58) and it sets Phi
through the shaking amplitude (ALGORITHMS.md section 1: "Phi is set by the parameters
(mainly A)"). The feasibility study (section 5) found Phi falling with A (0.575 at A =
0.1, 0.55 at 0.3, 0.539 at 0.5) and rising with deeper Monte Carlo compression (0.587 at
A = 0.1 with T = 0.005 and 2000 sweeps).

`calibrate` runs one chain per amplitude, all from the same deposit and with the same
per-cycle seeds (common random numbers, so differences between amplitudes are not
blurred by independent noise), detects each chain's steady state
(`sim.chains.chain.detect_steady_state`), and reports the mean of Phi over the steady cycles
with a block-means standard error (`sim.chains.chain.block_mean_error`). `amplitude_for_phi`
inverts the measured curve by piecewise-linear interpolation; the interpolation error
is second order in the amplitude spacing and is not included in the error bars.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .chain import (
    _check_int,
    _check_n,
    _cycle,
    _deposit,
    _params_object,
    autocorrelation_time,
    block_mean_error,
    check_amplitude,
    check_target_phi,
    default_cell,
    detect_steady_state,
    observe,
)

CALIBRATION_FORMAT = "bridgestat.calibration"


@dataclasses.dataclass(frozen=True)
class CalibrationTable:
    """Steady-state Phi(A) (and Z(A)) with block standard errors.

    Per amplitude: ``phi``, ``phi_se``, ``Z``, ``Z_se``, ``tau_phi`` (integrated
    autocorrelation time over the steady cycles), ``warmup`` (detected warm-up in
    cycles, -1 if no steady state was detected: then the second half of the chain is
    used and ``steady`` is False), ``unstable`` (mean unstable spheres per cycle).
    ``params`` are the `RestructureParams` (as a dict) other than the amplitude."""

    n: int
    lx: float
    ly: float
    seed: int
    cycles: int
    params: dict[str, Any]
    amplitude: tuple[float, ...]
    phi: tuple[float, ...]
    phi_se: tuple[float, ...]
    Z: tuple[float, ...]
    Z_se: tuple[float, ...]
    tau_phi: tuple[float, ...]
    warmup: tuple[int, ...]
    steady: tuple[bool, ...]
    unstable: tuple[float, ...]

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d = {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}
        d["format"] = CALIBRATION_FORMAT
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> CalibrationTable:
        if d.get("format") != CALIBRATION_FORMAT:
            raise ValueError(f"not a bridgestat calibration table (format {d.get('format')!r})")
        names = [f.name for f in dataclasses.fields(cls)]
        missing = [k for k in names if k not in d]
        if missing:
            raise ValueError(f"calibration table lacks {', '.join(missing)}")
        kw = {k: tuple(d[k]) if isinstance(d[k], list) else d[k] for k in names}
        return cls(**kw)

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the table as JSON; refuses to overwrite an existing file."""
        path = Path(path)
        with open(path, "x") as fh:
            json.dump(self.to_dict(), fh, indent=1)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> CalibrationTable:
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"calibration file {path}: no such file")
        try:
            with open(path) as fh:
                d = json.load(fh)
        except json.JSONDecodeError as exc:
            raise ValueError(f"calibration file {path}: not JSON ({exc})") from None
        try:
            return cls.from_dict(d)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"calibration file {path}: {exc}") from None

    @classmethod
    def coerce(cls, obj: Any) -> CalibrationTable:
        """A table from a table, its dict, or the path of its JSON file."""
        if isinstance(obj, cls):
            return obj
        if isinstance(obj, Mapping):
            return cls.from_dict(obj)
        if isinstance(obj, (str, os.PathLike)):
            return cls.load(obj)
        raise ValueError(f"calibration must be a CalibrationTable, dict or path, got {obj!r}")

    def to_csv(self) -> str:
        cols = ["amplitude", "phi", "phi_se", "Z", "Z_se", "tau_phi", "warmup", "steady"]
        rows = [",".join(cols + ["unstable"])]
        for i in range(len(self.amplitude)):
            vals = [getattr(self, c)[i] for c in cols] + [self.unstable[i]]
            rows.append(",".join(str(v) for v in vals))
        return "\n".join(rows) + "\n"

    def reachable(self) -> tuple[float, float]:
        """The measured (steady) Phi range ``(min, max)``."""
        ph = [p for p, s in zip(self.phi, self.steady, strict=True) if s]
        if not ph:
            raise ValueError("calibration table has no amplitude with a detected steady state")
        return min(ph), max(ph)


def _phi_knobs(params: Mapping[str, Any]) -> str:
    mc = [k for k in params if "temperature" in k.lower() or "sweeps" in k.lower()]
    return ", ".join(mc) if mc else "the Monte Carlo compression parameters"


def amplitude_for_phi(target: float, table: CalibrationTable) -> float:
    """Shaking amplitude A giving the steady-state bulk volume fraction `target`, by
    piecewise-linear interpolation of the measured Phi(A) (steady amplitudes only).

    Refuses (`ValueError`) a target outside the measured range, saying the reachable
    range and which parameters move Phi, and a curve that is not monotone in A (noise
    larger than the spacing of the amplitudes: measure longer)."""
    target = check_target_phi(target)
    table = CalibrationTable.coerce(table)
    rows = sorted(
        (a, p) for a, p, s in zip(table.amplitude, table.phi, table.steady, strict=True) if s
    )
    if len(rows) < 2:
        raise ValueError(
            "calibration table: need at least two amplitudes with a detected steady state"
        )
    a = np.array([r[0] for r in rows])
    p = np.array([r[1] for r in rows])
    lo, hi = float(p.min()), float(p.max())
    if not lo <= target <= hi:
        raise ValueError(
            f"phi (target volume fraction) = {target} is outside the calibrated range "
            f"[{lo:.4f}, {hi:.4f}] (amplitudes {a.min():g} to {a.max():g}, n = {table.n}). "
            "Phi falls as the shaking amplitude A rises. Higher Phi: a smaller A than "
            "calibrated, or deeper Monte Carlo compression ("
            f"{_phi_knobs(table.params)}: lower temperature, more sweeps); lower Phi: a "
            "larger A. Calibrate a wider amplitude range, or with other parameters (--param)"
        )
    dp = np.diff(p)
    if not (np.all(dp < 0) or np.all(dp > 0)):
        raise ValueError(
            "calibration table: Phi(A) is not monotone in A "
            f"(A = {a.tolist()}, Phi = {np.round(p, 4).tolist()}): the noise exceeds the "
            "change between amplitudes; calibrate with more cycles or wider spacing"
        )
    order = np.argsort(p)
    return float(np.interp(target, p[order], a[order]))


def matching_calibration(
    path: Any,
    *,
    n: int,
    lx: float | None = None,
    ly: float | None = None,
    params: Any = None,
) -> CalibrationTable:
    """Load the calibration table `path` (a table, its dict or its JSON file) and check
    that it was measured for the same ``n``, cell and restructuring parameters
    (amplitude aside); `ValueError` naming the first mismatch otherwise."""
    table = CalibrationTable.coerce(path)
    if isinstance(path, (CalibrationTable, Mapping)):
        path = "table"
    if lx is None or ly is None:
        lx, ly = default_cell(n)
    want = json.loads(json.dumps(_params_object(params, table.amplitude[0]).to_dict()))
    want.pop("amplitude", None)
    checks = [("n", n, table.n), ("lx", float(lx), table.lx), ("ly", float(ly), table.ly)]
    checks += [(f"params.{k}", v, table.params.get(k)) for k, v in want.items()]
    for name, mine, theirs in checks:
        if mine != theirs:
            raise ValueError(
                f"calibration {path} was measured with {name} = {theirs!r}, this run "
                f"has {name} = {mine!r}; pass another calibration (--calibration FILE)"
            )
    return table


def _one_amplitude(
    initial: Any, settings: Mapping[str, Any], params: Any, cycles: int, progress: bool
) -> dict[str, Any]:
    from tqdm import tqdm

    series: dict[str, list[float]] = {"phi": [], "Z": [], "n_unstable": []}
    packing = initial
    obs = observe(packing, settings)
    for key in series:
        series[key].append(obs[key])
    for k in tqdm(
        range(1, cycles + 1),
        desc=f"A = {params.amplitude:g}",
        unit="cycle",
        disable=not progress,
        leave=False,
    ):
        packing = _cycle(packing, params, settings["seed"], k)
        obs = observe(packing, settings)
        for key in series:
            series[key].append(obs[key])
    arr = {k: np.asarray(v, dtype=np.float64) for k, v in series.items()}
    w = detect_steady_state(
        {"phi": arr["phi"], "Z": arr["Z"]}, window=settings["window"], z=settings["z"]
    )
    steady = w is not None
    start = w if steady else (cycles + 1) // 2
    x = arr["phi"][start:]
    res: dict[str, Any] = {"amplitude": float(params.amplitude), "warmup": w if steady else -1}
    res["steady"] = bool(steady and x.size >= 10)
    if x.size < 10:
        x = arr["phi"][(cycles + 1) // 2 :]
        start = (cycles + 1) // 2
    res["phi"], res["phi_se"], _ = block_mean_error(x, min_blocks=min(5, x.size // 2))
    zz = arr["Z"][start:]
    res["Z"], res["Z_se"], _ = block_mean_error(zz, min_blocks=min(5, zz.size // 2))
    res["tau_phi"] = float(autocorrelation_time(x))
    res["unstable"] = float(arr["n_unstable"][1:].mean())
    res["phi_series"] = arr["phi"].tolist()
    return res


def calibrate(
    n: int,
    amplitudes: Sequence[float],
    *,
    seed: int,
    cycles: int,
    lx: float | None = None,
    ly: float | None = None,
    params: Any = None,
    window: int = 10,
    z: float = 2.0,
    workers: int = 1,
    progress: bool = True,
    out_dir: str | os.PathLike[str] | None = None,
) -> CalibrationTable:
    """Measure the steady-state bulk Phi(A) for each amplitude in `amplitudes`.

    **Arguments:**

    - `n`, `lx`, `ly`, `seed`: the deposit (as `sim.chains.chain.run_chain`).
    - `amplitudes`: shaking amplitudes A (each in (0, 10], distinct).
    - `cycles`: restructuring cycles per amplitude (the steady state must be detected
      within them, with at least 10 steady cycles left for the mean; otherwise the
      amplitude is flagged ``steady = False`` and left out of `amplitude_for_phi`).
    - `params`: the other `RestructureParams` (their amplitude is replaced).
    - `window`, `z`: the steady-state test (`detect_steady_state`).
    - `workers`: amplitudes run in this many local processes.
    - `out_dir`: if given, writes ``calibration.json``, ``calibration.csv``,
      ``calibration.png`` and ``calibration.pdf`` there (refusing to overwrite).
    """
    from tqdm import tqdm

    n = _check_n(n)
    seed = _check_int("seed", seed, 0, 2**63 - 1)
    cycles = _check_int("cycles (per amplitude)", cycles, 20, 10**7)
    workers = _check_int("workers", workers, 1, 1024)
    window = _check_int("window", window, 3, cycles // 2)
    amps = [check_amplitude(a) for a in amplitudes]
    if len(amps) < 1:
        raise ValueError("amplitudes: give at least one amplitude")
    if len(set(amps)) != len(amps):
        raise ValueError(f"amplitudes: duplicates in {amps}")
    if (lx is None) != (ly is None):
        raise ValueError("give both lx and ly, or neither (default_cell)")
    if lx is None:
        lx, ly = default_cell(n)
    out_paths: dict[str, Path] = {}
    if out_dir is not None:
        od = Path(out_dir)
        od.mkdir(parents=True, exist_ok=True)
        for ext in ("json", "csv", "png", "pdf"):
            out_paths[ext] = od / f"calibration.{ext}"
            if out_paths[ext].exists():
                raise FileExistsError(f"{out_paths[ext]} exists; nothing is overwritten")

    base = _params_object(params, amps[0])
    from ..observables import DEFAULT_MARGIN_BOTTOM, DEFAULT_MARGIN_TOP
    from .chain import _default_contact_tol

    settings = {
        "n": n,
        "lx": float(lx),
        "ly": float(ly),
        "seed": seed,
        "window": window,
        "z": float(z),
        "margin_bottom": DEFAULT_MARGIN_BOTTOM,
        "margin_top": DEFAULT_MARGIN_TOP,
        "contact_tol": _default_contact_tol(base),
    }
    initial = _deposit(settings)
    plist = [dataclasses.replace(base, amplitude=a) for a in amps]
    results: list[dict[str, Any]]
    if workers == 1:
        results = [
            _one_amplitude(initial, settings, pp, cycles, progress)
            for pp in tqdm(plist, desc="calibrate", unit="A", disable=not progress)
        ]
    else:
        from concurrent.futures import ProcessPoolExecutor

        # forkserver: never fork a process that may run threads (JAX, Dask, BLAS)
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["sim"])  # import once in the server, not per worker
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as ex:
            futs = [ex.submit(_one_amplitude, initial, settings, pp, cycles, False) for pp in plist]
            results = [f.result() for f in tqdm(futs, desc="calibrate", disable=not progress)]
    pd = base.to_dict()
    pd.pop("amplitude", None)
    table = CalibrationTable(
        n=n,
        lx=float(lx),
        ly=float(ly),
        seed=seed,
        cycles=cycles,
        params=pd,
        amplitude=tuple(r["amplitude"] for r in results),
        phi=tuple(r["phi"] for r in results),
        phi_se=tuple(r["phi_se"] for r in results),
        Z=tuple(r["Z"] for r in results),
        Z_se=tuple(r["Z_se"] for r in results),
        tau_phi=tuple(r["tau_phi"] for r in results),
        warmup=tuple(int(r["warmup"]) for r in results),
        steady=tuple(bool(r["steady"]) for r in results),
        unstable=tuple(r["unstable"] for r in results),
    )
    if out_paths:
        table.save(out_paths["json"])
        with open(out_paths["csv"], "x") as fh:
            fh.write(table.to_csv())
        plot_calibration(table, out_paths["png"], series=[r["phi_series"] for r in results])
        plot_calibration(table, out_paths["pdf"], series=[r["phi_series"] for r in results])
    return table


def plot_calibration(
    table: CalibrationTable,
    path: str | os.PathLike[str],
    *,
    series: Sequence[Sequence[float]] | None = None,
) -> None:
    """Plot Phi(A) with error bars (and, if given, the per-cycle Phi series)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ncol = 2 if series is not None else 1
    fig, axes = plt.subplots(1, ncol, figsize=(5 * ncol, 3.8), squeeze=False)
    ax = axes[0, 0]
    a = np.array(table.amplitude)
    ok = np.array(table.steady)
    ax.errorbar(
        a[ok],
        np.array(table.phi)[ok],
        yerr=np.array(table.phi_se)[ok],
        fmt="o-",
        capsize=3,
        label="steady state",
    )
    if np.any(~ok):
        ax.errorbar(
            a[~ok],
            np.array(table.phi)[~ok],
            yerr=np.array(table.phi_se)[~ok],
            fmt="x",
            color="gray",
            label="no steady state detected",
        )
    for ref in (0.56, 0.58):
        ax.axhline(ref, color="k", lw=0.5, ls=":")
    ax.set_xlabel("shaking amplitude A")
    ax.set_ylabel(r"bulk volume fraction $\Phi$")
    ax.set_title(f"N = {table.n}, {table.cycles} cycles per A")
    ax.legend(fontsize=8)
    if series is not None:
        ax2 = axes[0, 1]
        for amp, s in zip(table.amplitude, series, strict=True):
            ax2.plot(np.arange(len(s)), s, lw=0.8, label=f"A = {amp:g}")
        ax2.set_xlabel("cycle")
        ax2.set_ylabel(r"$\Phi$")
        ax2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def summary_line(table: CalibrationTable) -> str:
    parts = [
        f"A={a:g}: Phi={p:.4f}+-{e:.4f}" + ("" if s else " (no steady state)")
        for a, p, e, s in zip(table.amplitude, table.phi, table.phi_se, table.steady, strict=True)
    ]
    return "; ".join(parts)


__all__ = [
    "CalibrationTable",
    "amplitude_for_phi",
    "calibrate",
    "matching_calibration",
    "plot_calibration",
    "summary_line",
]
