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
(`sim.chains.timeseries.detect_steady_state`), and reports the mean of Phi over the steady cycles
with a block-means standard error (`sim.chains.timeseries.block_mean_error`). `amplitude_for_phi`
inverts the measured curve by piecewise-linear interpolation; the interpolation error
is second order in the amplitude spacing and is not included in the error bars.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..engine.restructure import RestructureParams
from .calibration_table import CalibrationTable as CalibrationTable
from .calibration_table import amplitude_for_phi as amplitude_for_phi
from .calibration_table import matching_calibration as matching_calibration
from .chain import initial_deposit, observe, restructure_cycle
from .checks import check_int, check_n, check_seed
from .spec import ChainSpec, SamplingPolicy, SteadyStateRule, default_cell, params_object
from .store import check_output_dir
from .timeseries import autocorrelation_time, block_mean_error, detect_steady_state


def _one_amplitude(initial: Any, spec: ChainSpec, cycles: int, progress: bool) -> dict[str, Any]:
    from tqdm import tqdm

    params = spec.params
    series: dict[str, list[float]] = {"phi": [], "Z": [], "n_unstable": []}
    packing = initial
    obs = observe(packing, spec)
    for key in series:
        series[key].append(obs[key])
    for k in tqdm(
        range(1, cycles + 1),
        desc=f"A = {params.amplitude:g}",
        unit="cycle",
        disable=not progress,
        leave=False,
    ):
        packing = restructure_cycle(packing, params, spec.seed, k)
        obs = observe(packing, spec)
        for key in series:
            series[key].append(obs[key])
    arr = {k: np.asarray(v, dtype=np.float64) for k, v in series.items()}
    w = detect_steady_state(
        {"phi": arr["phi"], "Z": arr["Z"]}, window=spec.steady.window, z=spec.steady.z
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
    params: RestructureParams | None = None,
    window: int = 10,
    z: float = 2.0,
    workers: int = 1,
    progress: bool = True,
    out_dir: str | os.PathLike[str] | None = None,
) -> CalibrationTable:
    """Measure the steady-state bulk Phi(A) for each amplitude in `amplitudes`.

    **Arguments:**

    - `n`, `lx`, `ly`, `seed`: the deposit (as `sim.ChainSpec`).
    - `amplitudes`: shaking amplitudes A (distinct; each one a valid
      ``RestructureParams.amplitude``).
    - `cycles`: restructuring cycles per amplitude (the steady state must be detected
      within them, with at least 10 steady cycles left for the mean; otherwise the
      amplitude is flagged ``steady = False`` and left out of `amplitude_for_phi`).
    - `params`: the other `RestructureParams` (their amplitude is replaced).
    - `window`, `z`: the steady-state test (`SteadyStateRule`, `detect_steady_state`).
    - `workers`: amplitudes run in this many local processes.
    - `out_dir`: if given, writes ``calibration.json``, ``calibration.csv``,
      ``calibration.png`` and ``calibration.pdf`` there (refusing to overwrite; checked
      before anything runs).

    Each amplitude's chain is a `ChainSpec` (the same n, cell, seed and steady-state
    rule; its sampling policy is unused: the calibration keeps every cycle).
    """
    from tqdm import tqdm

    n = check_n(n)
    seed = check_seed(seed)
    cycles = check_int("cycles (per amplitude)", cycles, 20, 10**7)
    workers = check_int("workers", workers, 1, 1024)
    window = check_int("window", window, 3, cycles // 2)
    base = params_object(params)
    plist = [dataclasses.replace(base, amplitude=a) for a in amplitudes]  # validates A
    amps = [float(pp.amplitude) for pp in plist]
    if len(amps) < 1:
        raise ValueError("amplitudes: give at least one amplitude")
    if len(set(amps)) != len(amps):
        raise ValueError(f"amplitudes: duplicates in {amps}")
    if (lx is None) != (ly is None):
        raise ValueError("give both lx and ly, or neither (default_cell)")
    if lx is None:
        lx, ly = default_cell(n)
    steady = SteadyStateRule(window=window, z=z, max_warmup=cycles)
    specs = [
        ChainSpec(
            n=n,
            seed=seed,
            sampling=SamplingPolicy(configs=1),
            lx=lx,
            ly=ly,
            params=pp,
            steady=steady,
        )
        for pp in plist
    ]
    out_paths: dict[str, Path] = {}
    if out_dir is not None:
        od = check_output_dir(out_dir)
        for ext in ("json", "csv", "png", "pdf"):
            out_paths[ext] = od / f"calibration.{ext}"
            if out_paths[ext].exists():
                raise FileExistsError(f"{out_paths[ext]} exists; nothing is overwritten")

    base = dataclasses.replace(base, amplitude=amps[0])
    initial = initial_deposit(specs[0])
    results: list[dict[str, Any]]
    if workers == 1:
        results = [
            _one_amplitude(initial, sp, cycles, progress)
            for sp in tqdm(specs, desc="calibrate", unit="A", disable=not progress)
        ]
    else:
        from .pool import process_pool

        with process_pool(workers) as ex:
            futs = [ex.submit(_one_amplitude, initial, sp, cycles, False) for sp in specs]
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
        out_paths["json"].parent.mkdir(exist_ok=True)
        table.save(out_paths["json"])
        with open(out_paths["csv"], "x") as fh:
            fh.write(table.to_csv())
        plot_calibration(table, out_paths["png"], series=[r["phi_series"] for r in results])
        plot_calibration(table, out_paths["pdf"], series=[r["phi_series"] for r in results])
    return table


def calibration_for(
    path: str | os.PathLike[str],
    *,
    n: int,
    lx: float | None = None,
    ly: float | None = None,
    params: RestructureParams | None = None,
    amplitudes: Sequence[float],
    cycles: int,
    seed: int = 0,
    workers: int = 1,
    progress: bool = True,
) -> CalibrationTable:
    """The calibration table at `path` when it exists (checked to match n, cell and
    params: `matching_calibration`), else measured (`calibrate` with `seed`) for
    `amplitudes` and saved there: to a temporary name, renamed when complete, so that a
    calibration killed half way leaves no table behind."""
    path = Path(path)
    params = params_object(params)
    if lx is None and ly is None:
        lx, ly = default_cell(n)
    if path.exists():
        return matching_calibration(path, n=check_n(n), lx=lx, ly=ly, params=params)
    table = calibrate(
        n,
        amplitudes,
        seed=seed,
        cycles=cycles,
        lx=lx,
        ly=ly,
        params=params,
        workers=workers,
        progress=progress,
    )
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.unlink(missing_ok=True)
    table.save(tmp)
    os.replace(tmp, path)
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
    "calibration_for",
    "matching_calibration",
    "plot_calibration",
    "summary_line",
]
