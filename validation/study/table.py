"""The study's table (``study.csv``, long format) and report (``study.md``).

``study.csv`` has exactly the columns ``source, convention, phi, quantity, value,
stderr``: one row per (cell, quantity). ``phi`` is the target volume fraction to two
decimals ("0.56"), ``measured`` for packings made without a target (DEM, packing
files; their Phi is the quantity ``phi``), or ``pooled`` for the reading's headline
numbers, fitted on all its Phi together as the paper quotes them: p, p_mle, nu_lin,
nu_all, linear_fraction, phi and sigma2_n4 at the Phi nearest 0.58; tau and tau_mle by
the pooled log-log fit; sigma_eq2 and a by the common `Thvar` fit over every Phi; Z
the pooled mean; fraction_in_bridges the largest per-Phi mean ("up to ~70 %"). The
per-Phi rows give sigma_eq2 and a of that Phi's profile alone. ``stderr`` is the
bootstrap standard error over configurations (NaN where none: counts, failed fits).
The joint score (`validation.study.score`) uses the pooled rows.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from .calibration import calibration_markdown
from .score import PAPER_TABLE, Score, rank, scores_from_table
from .spec import POOLED, StudySpec

COLUMNS = ("source", "convention", "phi", "quantity", "value", "stderr")
#: the paper's table, in the order of the report
PAPER_QUANTITIES = (
    "p",
    "tau",
    "nu_lin",
    "nu_all",
    "sigma_eq2",
    "a",
    "Z",
    "fraction_in_bridges",
    "linear_fraction",
)


def collect(spec: StudySpec, out: Path) -> Any:
    """Every stored cell and reading of `spec` in `out` as one long table (SPEC order)."""
    import pandas as pd

    from .run import reading_path

    rows = []
    for s, c in spec.readings():
        p = reading_path(out, s, c)
        if not p.exists():
            continue
        rec = json.loads(p.read_text(encoding="utf-8"))
        groups = list(rec["cells"].items()) + [(POOLED, rec["pooled"])]
        for phi, rs in groups:
            for r in rs:
                rows.append(
                    {
                        "source": s,
                        "convention": c,
                        "phi": phi,
                        "quantity": r["quantity"],
                        "value": r["value"],
                        "stderr": r["stderr"],
                    }
                )
    return pd.DataFrame(rows, columns=list(COLUMNS))


def poor_fits(spec: StudySpec, out: Path | None) -> set[tuple[str, str, str, str]]:
    """(source, convention, phi, quantity) whose fit failed its goodness-of-fit test
    (`validation.fits.POOR_FIT_P_VALUE`), from the stored reading records."""
    from .run import reading_path

    flags: set[tuple[str, str, str, str]] = set()
    if out is None:
        return flags
    for s, c in spec.readings():
        p = reading_path(out, s, c)
        if not p.exists():
            continue
        rec = json.loads(p.read_text(encoding="utf-8"))
        for phi, rs in list(rec["cells"].items()) + [(POOLED, rec["pooled"])]:
            flags |= {(s, c, phi, r["quantity"]) for r in rs if r.get("poor_fit")}
    return flags


def write_csv(table: Any, path: Path) -> None:
    table.to_csv(path, index=False, columns=list(COLUMNS), float_format="%.6g")


def scores(table: Any, spec: StudySpec) -> list[Score]:
    if len(table) == 0:
        return []
    return scores_from_table(table, spec)


def _fmt(v: float, se: float = math.nan) -> str:
    if not math.isfinite(v):
        return "n/a"
    if math.isfinite(se) and se > 0:
        return f"{v:.3g} ± {se:.2g}"
    return f"{v:.4g}"


def _pivot(
    table: Any, phi: str | None
) -> dict[tuple[str, str, str], dict[str, tuple[float, float]]]:
    out: dict[tuple[str, str, str], dict[str, tuple[float, float]]] = {}
    sel = table if phi is None else table[table["phi"] == phi]
    for r in sel.itertuples(index=False):
        out.setdefault((r.source, r.convention, r.phi), {})[r.quantity] = (r.value, r.stderr)
    return out


def spread(table: Any, spec: StudySpec) -> list[dict[str, Any]]:
    """Per paper quantity, the spread of the pooled values across readings and how many
    readings lie within 2 sigma of the paper (sigma as in the score)."""
    pooled = table[table["phi"] == POOLED]
    targets = {t.key: t for t in PAPER_TABLE}
    out = []
    for q in PAPER_QUANTITIES:
        g = pooled[pooled["quantity"] == q]
        vals = [
            (r.source, r.convention, r.value, r.stderr)
            for r in g.itertuples()
            if math.isfinite(r.value)
        ]
        if not vals:
            out.append({"quantity": q, "n": 0})
            continue
        lo = min(vals, key=lambda x: x[2])
        hi = max(vals, key=lambda x: x[2])
        ses = sorted(x[3] for x in vals if math.isfinite(x[3]))
        med_se = ses[len(ses) // 2] if ses else math.nan
        t = targets.get(q)
        within = None
        if t is not None:
            within = sum(abs(t.residual(v, se, spec.rel_tol(q))) <= 2 for _, _, v, se in vals)
        out.append(
            {
                "quantity": q,
                "n": len(vals),
                "min": lo[2],
                "min_at": f"{lo[0]} / {lo[1]}",
                "max": hi[2],
                "max_at": f"{hi[0]} / {hi[1]}",
                "range": hi[2] - lo[2],
                "range_over_se": (hi[2] - lo[2]) / med_se
                if med_se and math.isfinite(med_se)
                else math.nan,
                "within_2sigma": within,
                "paper": None if t is None else t.value,
            }
        )
    return out


def _source_line(s: Any) -> str:
    if s.kind == "simulator":
        if s.calibration:
            ctrl = f"calibration {Path(s.calibration).name}"
        elif s.calibrate is not None:
            ctrl = (
                f"calibrated to each Φ (A = {', '.join(f'{a:g}' for a in s.calibrate.amplitudes)},"
                f" {s.calibrate.cycles} cycles each; see Calibration)"
            )
        else:
            ctrl = "A " + ", ".join(f"{a:g} (Φ {p:.2f})" for p, a in s.amplitude)
        params = ", ".join(f"{k} = {v}" for k, v in s.params) or "defaults"
        return (
            f"simulator, N = {s.n}, {s.configs} configurations per Φ and seed, seeds "
            f"{list(s.seeds)}, {ctrl}; RestructureParams: {params}"
        )
    if s.kind == "dem":
        return (
            f"DEM pour (LAMMPS), protocol {s.protocol}, friction {s.friction:g}, N = {s.n}, "
            f"seeds {list(s.seeds)}"
        )
    if s.kind == "packings":
        return f"packing files ({len(s.packings)}), force column {s.force_column or 'auto'}"
    return f"run files: {', '.join(Path(f).name for f in s.files)}"


def _conv_line(c: Any) -> str:
    if c.triplets == "history":
        trip = "recorded triplets (history)"
    else:
        rise = "none" if c.max_rise is None else f"{c.max_rise:g} d"
        trip = f"inferred, rule {c.rule}, max_rise {rise}"
        if c.rule == "random":
            trip += f", rule_seed {c.rule_seed}"
    extra = ", ".join(f"{k} = {v}" for k, v in c.analysis)
    return f"{trip}; axis {c.axis_rule}, end-to-end {c.end_to_end}, normals {c.normal_weight}" + (
        f"; analysis: {extra}" if extra else ""
    )


def _estimator_notes(spec: StudySpec, ranked: list[Score], out: Path | None) -> list[str]:
    """Why a scored quantity is missing, from the reading's stored `analyse` failures."""
    if out is None:
        return []
    from .run import reading_path

    lines = []
    for sc in ranked:
        if not sc.missing:
            continue
        p = reading_path(out, sc.source, sc.convention)
        rec = json.loads(p.read_text(encoding="utf-8")) if p.exists() else {}
        why = "; ".join(rec.get("failures", [])[:6]) or "no reason stored"
        lines.append(f"- {sc.source} / {sc.convention}: {', '.join(sc.missing)} ({why})")
    return lines


def markdown(
    spec: StudySpec,
    table: Any,
    scores: list[Score],
    *,
    failures: dict[str, str] | None = None,
    out: Path | None = None,
) -> str:
    """``study.md``: readings, the pooled table, per-Phi numbers, spread, ranking."""
    L: list[str] = [f"# Study `{spec.name}`", ""]
    L += [
        "Every number of the paper's table under each reading (source x identification "
        "convention). Long table: `study.csv` (columns source, convention, phi, quantity, "
        "value, stderr; phi = target, `measured`, or `pooled` = the reading's headline "
        "numbers over all its Φ, as the paper quotes them). Errors: bootstrap over "
        f"configurations ({spec.n_boot} replicates).",
        "",
        "## Sources",
        "",
    ]
    L += [f"- **{s.name}**: {_source_line(s)}" for s in spec.sources]
    L += ["", "## Conventions", ""]
    L += [f"- **{c.name}**: {_conv_line(c)}" for c in spec.conventions]
    na = spec.not_applicable()
    if na:
        L += [
            "",
            "Not applicable (no cell): "
            + "; ".join(f"{s} x {c} ({why})" for s, c, why in na)
            + ".",
        ]
    targets = {t.key: t for t in PAPER_TABLE}
    # pooled table
    L += ["", "## The paper's table under each reading (pooled over Φ)", ""]
    head = ["reading"] + list(PAPER_QUANTITIES) + ["no triplet", "configs", "χ²"]
    L += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    prow = ["**paper**"]
    for q in PAPER_QUANTITIES:
        t = targets.get(q)
        if t is None:
            prow.append("")
        elif t.upper_bound:
            prow.append(f"≤ {t.value:g}")
        elif t.quoted_error:
            prow.append(f"{t.value:g} ± {t.quoted_error:g}")
        else:
            prow.append(f"{t.value:g}")
    L.append("| " + " | ".join(prow + ["", "", ""]) + " |")
    chi = {(s.source, s.convention): s for s in scores}
    poor = poor_fits(spec, out)

    def cell(s: str, c: str, phi: str, q: str, vals: dict) -> str:
        mark = " †" if (s, c, phi, q) in poor else ""
        return _fmt(*vals.get(q, (math.nan, math.nan))) + mark

    pooled = _pivot(table, POOLED)
    for (s, c, _), vals in pooled.items():
        row = [f"{s} / {c}"]
        row += [cell(s, c, POOLED, q, vals) for q in PAPER_QUANTITIES]
        row.append(_fmt(vals.get("no_triplet_fraction", (math.nan, math.nan))[0]))
        row.append(_fmt(vals.get("n_configs", (math.nan, math.nan))[0]))
        sc = chi.get((s, c))
        row.append("" if sc is None else f"{sc.chi2:.1f}" + ("*" if sc.missing else ""))
        L.append("| " + " | ".join(row) + " |")
    L += [
        "",
        "χ²: the joint-match score (below); * = some quantities not measured; † = poor "
        "fit (chi² p-value below validation.fits.POOR_FIT_P_VALUE; reported, not hidden). "
        "'no triplet': fraction of mobile spheres without a supporting triplet. A reading "
        "of one configuration (one pour) has analytic errors only, or none.",
    ]
    # per-Phi cells
    L += ["", "## Per volume fraction", ""]
    head = ["reading", "Φ target", "Φ measured"] + list(PAPER_QUANTITIES)
    L += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (s, c, phi), vals in _pivot(table, None).items():
        if phi == POOLED:
            continue
        row = [f"{s} / {c}", phi, _fmt(*vals.get("phi", (math.nan, math.nan)))]
        row += [cell(s, c, phi, q, vals) for q in PAPER_QUANTITIES]
        L.append("| " + " | ".join(row) + " |")
    L += calibration_markdown(spec, out, table)
    # spread
    L += ["", "## Spread across readings (pooled numbers)", ""]
    L += [
        "| quantity | paper | min (reading) | max (reading) | max - min "
        "| (max - min) / median se | within 2σ of paper |",
        "|---|---|---|---|---|---|---|",
    ]
    for d in spread(table, spec):
        if d["n"] == 0:
            L.append(f"| {d['quantity']} | | n/a | n/a | | | |")
            continue
        w = "" if d["within_2sigma"] is None else f"{d['within_2sigma']} of {d['n']}"
        pap = "" if d["paper"] is None else f"{d['paper']:g}"
        L.append(
            f"| {d['quantity']} | {pap} | {d['min']:.3g} ({d['min_at']}) | {d['max']:.3g} "
            f"({d['max_at']}) | {d['range']:.3g} | {d['range_over_se']:.3g} | {w} |"
        )
    # ranking
    L += ["", "## Joint match with the paper's table", ""]
    tol = ", ".join(
        f"{t.key} ± {t.quoted_error:g}"
        if t.quoted_error
        else f"{t.key} {spec.rel_tol(t.key) * 100:g} %"
        for t in PAPER_TABLE
    )
    L += [
        "χ² = Σ_q ((ours − paper) / σ_q)², σ_q² = se_q² + e_q², with e_q the paper's quoted "
        f"error where it gives one, else rel_tol_q × |paper| ({tol}); the fraction in "
        "bridges is one-sided (no penalty at or below 0.70). Residuals r_q = (ours − paper) / σ_q.",
        "",
    ]
    ranked = rank(scores)
    if ranked:
        best = ranked[0]
        res = ", ".join(f"{k} {r:+.2f}" for k, r in best.residuals)
        miss = f"; not measured: {', '.join(best.missing)}" if best.missing else ""
        L += [
            f"**Best-matching reading: {best.source} / {best.convention}**, χ² = {best.chi2:.1f} "
            f"over {best.n_scored} quantities (residuals: {res}{miss}).",
            "",
        ]
        keys = [t.key for t in PAPER_TABLE]
        L += ["| rank | reading | χ² | " + " | ".join(f"r({k})" for k in keys) + " |"]
        L += ["|" + "---|" * (3 + len(keys))]
        for i, sc in enumerate(ranked, 1):
            r = dict(sc.residuals)
            cells = [f"{r[k]:+.2f}" if k in r else "n/a" for k in keys]
            L.append(
                f"| {i} | {sc.source} / {sc.convention} | {sc.chi2:.1f} | "
                + " | ".join(cells)
                + " |"
            )
    else:
        L.append("No reading finished: nothing to rank.")
    notes = _estimator_notes(spec, ranked, out)
    if notes:
        L += ["", "## Not measured (estimators that could not run)", ""]
        L += notes
    if failures:
        L += ["", "## Failures", ""]
        L += [f"- `{k}`: {v}" for k, v in failures.items()]
    if out is not None:
        from .figures import figure_files

        figs = sorted({p.stem for p in figure_files(out)})
        if figs:
            L += ["", "## Figures", ""]
            L += [f"- `{f}.png` / `{f}.pdf`" for f in figs]
    return "\n".join(L) + "\n"
