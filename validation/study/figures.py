"""Figures of a study (PNG and PDF): each paper quantity against the readings.

- ``study_quantities``: one panel per quantity of the paper's table; the readings
  (source / convention) on the x axis; the pooled number (black) and the per-Phi
  numbers (coloured) with their standard errors; the paper's value as a band of +-
  its tolerance (the score's e_q), or the allowed region of a one-sided bound.
- ``study_vs_{knob}``: where the SPEC varies one numeric knob (a `RestructureParams`
  field across simulator sources, such as the collectivity or the MC depth, or
  ``max_rise`` across inferring conventions), the pooled p, fraction in bridges,
  sigma_eq2 and tau against it, one line per other factor, with the paper's band.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from .score import PAPER_TABLE
from .spec import MEASURED, POOLED, SimulatorSource, StudySpec
from .table import PAPER_QUANTITIES

FORMATS = ("png", "pdf")
KNOB_QUANTITIES = ("p", "fraction_in_bridges", "sigma_eq2", "tau")


def figure_files(out: Path) -> list[Path]:
    return sorted(p for f in FORMATS for p in Path(out).glob(f"study_*.{f}"))


def _band(ax: Any, q: str, spec: StudySpec) -> None:
    t = next((t for t in PAPER_TABLE if t.key == q), None)
    if t is None:
        return
    e = t.quoted_error if t.quoted_error else spec.rel_tol(q) * abs(t.value)
    lo, hi = ax.get_ylim()
    if t.upper_bound:
        # the allowed region below the bound; keep the data and the bound in view
        ax.axhspan(t.value - 10 * abs(t.value), t.value, color="tab:green", alpha=0.12, lw=0)
        ax.axhline(t.value, color="tab:green", ls="--", lw=1, label="paper (bound)")
        ax.set_ylim(min(lo, t.value - 0.05 * abs(t.value)), max(hi, t.value + 0.02 * abs(t.value)))
    else:
        ax.axhspan(t.value - e, t.value + e, color="tab:green", alpha=0.18, lw=0)
        ax.axhline(t.value, color="tab:green", ls="--", lw=1, label="paper")


def _robust_range(values: list[float], q: str) -> tuple[float, float]:
    """The y range of a panel: the data's interquartile range widened by 3 IQR on each side
    (Tukey's far-out fences), and the paper's value, so that one poor fit (sigma_eq^2 = 100
    beside 0.1) does not flatten every other reading; values beyond are drawn as arrows."""
    import numpy as np

    t = next((t for t in PAPER_TABLE if t.key == q), None)
    v = np.asarray([x for x in values if math.isfinite(x)], dtype=float)
    if v.size == 0:
        return (0.0, 1.0) if t is None else (t.value * 0.5, t.value * 1.5)
    q1, q3 = np.percentile(v, [25, 75])
    iqr = max(q3 - q1, 1e-3 * max(abs(q1), abs(q3), 1e-12))
    inside = v[(v >= q1 - 3 * iqr) & (v <= q3 + 3 * iqr)]
    lo, hi = float(inside.min()), float(inside.max())
    if t is not None:
        lo, hi = min(lo, t.value), max(hi, t.value)
    if hi - lo < 1e-12:
        lo, hi = lo - 0.5, hi + 0.5
    return lo, hi


def _save(fig: Any, out: Path, stem: str) -> list[Path]:
    files = []
    for f in FORMATS:
        p = out / f"{stem}.{f}"
        tmp = out / f".{stem}.tmp.{f}"
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
        tmp.replace(p)
        files.append(p)
    return files


def _quantities_figure(spec: StudySpec, table: Any, out: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    readings = [
        r
        for r in spec.readings()
        if ((table["source"] == r[0]) & (table["convention"] == r[1])).any()
    ]
    if not readings:
        return []
    labels = [f"{s} / {c}" for s, c in readings]
    phis = sorted({p for p in table["phi"].unique() if p not in (POOLED,)})
    colours = {p: plt.cm.viridis(i / max(1, len(phis) - 1)) for i, p in enumerate(phis)}
    nq = len(PAPER_QUANTITIES)
    # one wide panel per quantity, readings along a shared x axis (labels once, at the bottom)
    fig, axes = plt.subplots(
        nq,
        1,
        figsize=(max(8.0, 0.3 * len(readings) + 2.0), 1.9 * nq + 1.5),
        sharex=True,
        squeeze=False,
    )
    width = 0.5
    multi = {
        (s, c)
        for s, c in readings
        if len(table[(table["source"] == s) & (table["convention"] == c)]["phi"].unique()) > 2
    }
    for ax, q in zip(axes.ravel(), PAPER_QUANTITIES, strict=False):
        sub = table[table["quantity"] == q]
        points = []  # (x, value, stderr, style)
        for i, (s, c) in enumerate(readings):
            g = sub[(sub["source"] == s) & (sub["convention"] == c)]
            for r in g.itertuples(index=False):
                if r.phi == POOLED:  # left of the per-Phi numbers when they are drawn
                    x = i - 0.15 if (s, c) in multi else i
                    kw = {"color": "k", "marker": "s", "ms": 5, "zorder": 3}
                elif (s, c) not in multi:  # one Phi: its numbers are the pooled ones
                    continue
                else:
                    k = phis.index(r.phi)
                    x = i + 0.05 + width * 0.5 * k / max(1, len(phis) - 1)
                    kw = {"color": colours[r.phi], "marker": "o", "ms": 3.5}
                if math.isfinite(r.value):
                    se = r.stderr if math.isfinite(r.stderr) else 0.0
                    points.append((x, float(r.value), float(se), kw))
        lo, hi = _robust_range([p[1] for p in points], q)
        off = 0
        for x, v, se, kw in points:
            if lo <= v <= hi:
                ax.errorbar([x], [v], yerr=[se], ls="none", capsize=2, **kw)
            else:  # a value far outside the others (a poor fit): an arrow at the edge
                off += 1
                edge = hi if v > hi else lo
                ax.plot([x], [edge], marker="^" if v > hi else "v", color=kw["color"], ms=6)
        if points:
            ax.set_ylim(lo - 0.04 * (hi - lo), hi + 0.04 * (hi - lo))
        _band(ax, q, spec)
        title = q if not off else f"{q} ({off} off scale: arrows)"
        ax.set_title(title, fontsize=9, loc="left")
        ax.set_xlim(-0.6, len(readings) - 0.4)
        ax.grid(axis="x", color="0.9", lw=0.5)
    axes[-1, 0].set_xticks(range(len(readings)))
    axes[-1, 0].set_xticklabels(labels, rotation=90, fontsize=7)
    handles = [plt.Line2D([], [], color="k", marker="s", ls="none", label="pooled")]
    handles += [
        plt.Line2D(
            [],
            [],
            color=colours[p],
            marker="o",
            ls="none",
            label=f"Φ {p}" if p != MEASURED else "Φ measured",
        )
        for p in phis
    ]
    h = fig.get_figheight()
    fig.suptitle(
        f"study {spec.name}: the paper's quantities under each reading",
        fontsize=11,
        y=1 - 0.12 / h,
    )
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.75 / h))
    fig.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, 1 - 0.4 / h),
        ncol=len(handles),
        fontsize=8,
        frameon=False,
    )
    files = _save(fig, out, "study_quantities")
    plt.close(fig)
    return files


def varied_knobs(spec: StudySpec) -> dict[str, dict[str, list[tuple[str, float]]]]:
    """``{knob: {group: [(reading key, x), ...]}}`` for every numeric knob the SPEC varies.

    Simulator knobs: `RestructureParams` overrides that take more than one numeric value
    across simulator sources (a source without the override has the default); groups
    are conventions. ``max_rise``: across inferring conventions of the same rule (no
    limit plotted at the right, as ``none``); groups are (source, rule)."""
    import dataclasses

    import sim

    knobs: dict[str, dict[str, list[tuple[str, float]]]] = {}
    sims = [s for s in spec.sources if isinstance(s, SimulatorSource)]
    defaults = dataclasses.asdict(sim.RestructureParams())
    keys = sorted({k for s in sims for k, _ in s.params})
    for k in keys:
        vals = {}
        for s in sims:
            v = dict(s.params).get(k, defaults.get(k))
            if isinstance(v, bool) or not isinstance(v, int | float):
                break
            vals[s.name] = float(v)
        else:
            if len(set(vals.values())) > 1:
                groups: dict[str, list[tuple[str, float]]] = {}
                for s_name, x in vals.items():
                    for c in spec.conventions:
                        if (s_name, c.name) in spec.readings():
                            groups.setdefault(c.name, []).append((f"{s_name}__{c.name}", x))
                knobs[k] = groups
    infer = [c for c in spec.conventions if c.triplets == "infer"]
    rises = {c.max_rise for c in infer}
    if len(rises) > 1:
        finite = [r for r in rises if r is not None]
        none_x = (max(finite) + 0.25) if finite else 1.0
        groups = {}
        for s, cname in spec.readings():
            c = spec.convention(cname)
            if c.triplets != "infer":
                continue
            x = none_x if c.max_rise is None else c.max_rise
            groups.setdefault(f"{s} ({c.rule})", []).append((f"{s}__{cname}", x))
        knobs["max_rise"] = {g: v for g, v in groups.items() if len({x for _, x in v}) > 1}
        if not knobs["max_rise"]:
            del knobs["max_rise"]
        else:
            knobs["max_rise"]["_none_x"] = [("", none_x)] if None in rises else []
    return knobs


def _knob_figure(spec: StudySpec, table: Any, out: Path, knob: str, groups: dict) -> list[Path]:
    import matplotlib.pyplot as plt

    none_x = groups.pop("_none_x", [])
    pooled = table[table["phi"] == POOLED]
    val = {
        (f"{r.source}__{r.convention}", r.quantity): (r.value, r.stderr)
        for r in pooled.itertuples(index=False)
    }
    fig, axes = plt.subplots(1, len(KNOB_QUANTITIES), figsize=(3.6 * len(KNOB_QUANTITIES), 3.0))
    for ax, q in zip(axes, KNOB_QUANTITIES, strict=True):
        for g, pts in groups.items():
            pts = sorted(pts, key=lambda t: t[1])
            xs, ys, es = [], [], []
            for key, x in pts:
                v, se = val.get((key, q), (math.nan, math.nan))
                if math.isfinite(v):
                    xs.append(x)
                    ys.append(v)
                    es.append(se if math.isfinite(se) else 0.0)
            if xs:
                ax.errorbar(xs, ys, yerr=es, marker="o", ms=4, capsize=2, label=g)
        _band(ax, q, spec)
        ax.set_xlabel(knob)
        ax.set_title(q, fontsize=10)
        knob_xs = [x for pts in groups.values() for _, x in pts]
        if (  # knobs that are scanned by factors (sweeps, turns per round): a log axis
            knob in ("mc_sweeps", "turns_per_round", "max_turns_each")
            and ax.has_data()
            and all(x > 0 for x in knob_xs)
            and max(knob_xs) >= 10 * min(knob_xs)
        ):
            ax.set_xscale("log")
            ticks = sorted(set(knob_xs))
            ax.set_xticks(ticks)
            ax.set_xticklabels([f"{x:g}" for x in ticks])
            ax.minorticks_off()
        if none_x:  # the finite values where they are, "none" (no limit) at the right
            xs = sorted({x for pts in groups.values() for _, x in pts})
            ax.set_xticks(xs)
            ax.set_xticklabels(["none" if x == none_x[0][1] else f"{x:g}" for x in xs])
    axes[0].legend(fontsize=6)
    fig.suptitle(f"study {spec.name}: pooled numbers against {knob}", y=1.03, fontsize=11)
    fig.tight_layout()
    files = _save(fig, out, f"study_vs_{knob}")
    plt.close(fig)
    return files


def make_figures(spec: StudySpec, table: Any, out: Path) -> list[Path]:
    """Write every figure of the study into `out`; returns the files."""
    import matplotlib

    matplotlib.use("Agg")
    files = _quantities_figure(spec, table, out)
    for knob, groups in varied_knobs(spec).items():
        files += _knob_figure(spec, table, out, knob, dict(groups))
    return files
