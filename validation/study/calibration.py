"""Per-reading calibration of a study's simulator sources to their target Phi.

A simulator source with a `validation.study.spec.CalibrationPlan` (``calibrate = {...}``
in the SPEC) has its own steady-state Phi(A) measured before its chains run: one
`sim.calibrate` per source, with the source's N, cell and `RestructureParams`, stored as
``DIR/calibration/NAME.json`` (a `sim.CalibrationTable`, by
`sim.chains.calibrate.calibration_for`: written to a temporary name and renamed, so a
file that exists is complete) with ``NAME.csv`` and ``NAME.png`` beside it (made again
when missing). Each chain then runs at the amplitude interpolated for its target
(`sim.amplitude_for_phi`; no extrapolation: a target outside the measured range runs
at the nearest measured amplitude when that one's Phi is within `REACH_TOL`, and is
otherwise *not reached*, reported, with no cell). An existing table is reused when it was
measured for the same N, cell, parameters, amplitudes and cycles, and refused otherwise
(a changed plan needs a new ``--out`` or the old table removed): a calibration is never
silently mixed with another. A calibration killed half way is measured again whole.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
from typing import Any

from .spec import SimulatorSource, StudySpec, phi_label

CALIBRATION_DIR = "calibration"


def calibration_path(out: Path, source: str) -> Path:
    """``DIR/calibration/NAME.json``: the calibration table of simulator source NAME."""
    return Path(out) / CALIBRATION_DIR / f"{source}.json"


def needs_calibration(source: Any) -> bool:
    return isinstance(source, SimulatorSource) and source.calibrate is not None


def _cell(source: SimulatorSource) -> tuple[float, float]:
    """The source's cell as its chains resolve it (`sim.ChainSpec`)."""
    spec = source.chain_spec(source.phis[0], source.seeds[0])
    return spec.lx, spec.ly


def stored_table(source: SimulatorSource, path: Path) -> Any:
    """The table at `path` checked against the source and its plan (`ValueError` naming
    the mismatch), or None when there is none."""
    import sim

    if not path.exists():
        return None
    lx, ly = _cell(source)
    table = sim.matching_calibration(
        path, n=source.n, lx=lx, ly=ly, params=source.restructure_params()
    )
    plan = source.calibrate
    assert plan is not None
    mine = (tuple(plan.amplitudes), plan.cycles, plan.seed)
    theirs = (tuple(sorted(table.amplitude)), table.cycles, table.seed)
    if mine != theirs:
        raise ValueError(
            f"{path} was measured for amplitudes {list(theirs[0])}, {theirs[1]} cycles, seed "
            f"{theirs[2]}; the SPEC asks for {list(mine[0])}, {mine[1]} cycles, seed {mine[2]}: "
            "use a new --out, or remove that table to measure it again"
        )
    return table


def run_calibration(source: SimulatorSource, out: str | os.PathLike[str]) -> dict[str, Any]:
    """Measure (or reuse) the calibration table of `source` in the study folder `out`
    and return a summary: the path, whether it was reused, and the amplitude for each
    target Phi (or why there is none)."""
    from sim.chains.calibrate import plot_calibration

    plan = source.calibrate
    if plan is None:
        raise ValueError(f"source {source.name} has no calibration plan")
    path = calibration_path(Path(out), source.name)
    table = stored_table(source, path)
    reused = table is not None
    if table is None:
        from sim.chains.calibrate import calibration_for

        lx, ly = _cell(source)
        path.parent.mkdir(parents=True, exist_ok=True)
        table = calibration_for(
            path,
            n=source.n,
            lx=lx,
            ly=ly,
            params=source.restructure_params(),
            amplitudes=plan.amplitudes,
            cycles=plan.cycles,
            seed=plan.seed,
            progress=False,
        )
    if not path.with_suffix(".csv").exists():  # also after a kill between JSON and plots
        path.with_suffix(".csv").write_text(table.to_csv())
    if not path.with_suffix(".png").exists():
        plot_calibration(table, path.with_suffix(".png"))
    plans = amplitudes_for(source, table)
    return {
        "path": str(path),
        "reused": reused,
        "amplitude": {k: v.amplitude for k, v in plans.items()},
    }


#: How far (in Phi) a target may lie from the nearest measured steady-state Phi when it
#: cannot be interpolated (outside the measured range, or a curve that is not monotone
#: in A): within it, the chain runs at that measured amplitude (said in study.md);
#: beyond it, the target is *not reached* by the reading: no chain, no cell, and the
#: reading's pooled numbers come from its other Phi. 0.002 is ~10 block errors of a
#: calibration point and the Phi step the paper resolves (0.56 vs 0.58) over 10.
REACH_TOL = 0.002


@dataclasses.dataclass(frozen=True)
class PlannedAmplitude:
    """The amplitude a calibrated reading runs at for one target Phi: interpolated
    (``how = "interpolated"``), the nearest measured one (``"nearest"``, within
    `REACH_TOL`), or none (``"not reached"``, ``amplitude`` None); ``note`` says why."""

    target: float
    amplitude: float | None
    how: str
    note: str = ""


def plan_amplitude(phi: float, table: Any) -> PlannedAmplitude:
    """The amplitude for target `phi` from the calibration `table` (see
    `PlannedAmplitude`, `REACH_TOL`)."""
    import sim

    try:
        return PlannedAmplitude(phi, sim.amplitude_for_phi(phi, table), "interpolated")
    except ValueError as exc:
        why = str(exc)
    rows = [(a, p) for a, p, ok in zip(table.amplitude, table.phi, table.steady, strict=True) if ok]
    if not rows:
        return PlannedAmplitude(phi, None, "not reached", f"no steady amplitude ({why})")
    a_near, p_near = min(rows, key=lambda r: abs(r[1] - phi))
    lo, hi = min(p for _, p in rows), max(p for _, p in rows)
    span = f"measured Φ {lo:.4f}-{hi:.4f} over A {min(table.amplitude):g}-{max(table.amplitude):g}"
    if "monotone" in why:
        span += " (not monotone in A)"
    if abs(p_near - phi) <= REACH_TOL:
        return PlannedAmplitude(
            phi, float(a_near), "nearest", f"{span}: runs at A = {a_near:g} (Φ {p_near:.4f})"
        )
    return PlannedAmplitude(
        phi, None, "not reached", f"{span}; nearest Φ {p_near:.4f} at A = {a_near:g}"
    )


def amplitudes_for(source: SimulatorSource, table: Any) -> dict[str, PlannedAmplitude]:
    """Target Phi label -> the planned amplitude of each of the source's targets."""
    return {phi_label(phi): plan_amplitude(phi, table) for phi in source.phis}


def unreached(spec: StudySpec, out: Path) -> dict[tuple[str, str], str]:
    """(source, Phi label) -> why, for the targets that calibrated readings do not reach
    (read from the calibration tables in `out`; a reading not calibrated yet has none)."""
    import sim

    res: dict[tuple[str, str], str] = {}
    for s in spec.sources:
        if not needs_calibration(s):
            continue
        path = calibration_path(out, s.name)
        if not path.exists():
            continue
        for lab, plan in amplitudes_for(s, sim.CalibrationTable.load(path)).items():
            if plan.amplitude is None:
                res[(s.name, lab)] = plan.note
    return res


def calibration_markdown(spec: StudySpec, out: Path | None, table: Any = None) -> list[str]:
    """The ``## Calibration`` section of study.md: per calibrated source, the measured
    Phi(A) and, per target, the amplitude used and the Phi the chain's stored
    configurations have (from the study table, when given)."""
    if out is None:
        return []
    srcs = [s for s in spec.sources if needs_calibration(s)]
    if not srcs:
        return []
    import sim

    L = [
        "",
        "## Calibration of the simulator readings",
        "",
        "Each reading's own steady-state Φ(A) (`sim.calibrate`: one chain per amplitude "
        "from one deposit, common random numbers, block-mean errors), and the amplitude "
        "interpolated for each target; `Φ stored` is the mean over the reading's stored "
        "configurations (history convention or the first one).",
        "",
    ]
    for s in srcs:
        path = calibration_path(out, s.name)
        if not path.exists():
            L.append(f"- **{s.name}**: no calibration table ({path.name} missing)")
            continue
        t = sim.CalibrationTable.load(path)
        pts = ", ".join(
            f"{a:g}: {p:.4f} ± {e:.4f}" + ("" if ok else " (no steady state)")
            for a, p, e, ok in sorted(zip(t.amplitude, t.phi, t.phi_se, t.steady, strict=True))
        )
        L.append(f"- **{s.name}** (N = {t.n}, {t.cycles} cycles per A): Φ(A) = {pts}")
        for lab, plan in amplitudes_for(s, t).items():
            if plan.amplitude is None:
                L.append(f"  - Φ {lab}: **not reached** by this reading ({plan.note}): no cell")
                continue
            got = _stored_phi(table, s.name, lab)
            tail = "" if math.isnan(got[0]) else f"; Φ stored {got[0]:.4f} ± {got[1]:.4f}"
            near = f" (nearest measured: {plan.note})" if plan.how == "nearest" else ""
            L.append(f"  - Φ {lab}: A = {plan.amplitude:.4f}{near}{tail}")
    return L


def _stored_phi(table: Any, source: str, phi: str) -> tuple[float, float]:
    if table is None or not len(table):
        return math.nan, math.nan
    g = table[(table["source"] == source) & (table["phi"] == phi) & (table["quantity"] == "phi")]
    if not len(g):
        return math.nan, math.nan
    r = g.iloc[0]
    return float(r["value"]), float(r["stderr"])
