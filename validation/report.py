"""The comparison table: every number of the paper beside ours, with agreement in standard errors.

`comparison(analysis)` builds the rows; `write_report(analysis, out_dir)` writes
``results.json``, ``results.md`` and ``results.tex``.

Each row carries: our value and standard error (bootstrap over configurations), the
paper's value (ALGORITHMS.md section 4; each defined once, by its quantity in
`validation.quantities`, table rows in the order of `validation.quantities.QUANTITIES`)
and its quoted uncertainty where it gives one
(only Z = 4.6 +- 0.1; the others are quoted as "~" and get none), n_sigma = (ours -
paper) / sqrt(se^2 + se_paper^2), a status and a **role**:

- ``calibrated``: set by us through the shaking amplitude (Phi), so agreement is by
  construction, not a test;
- ``measured``: an emergent property of the simulated packings compared with the
  paper's simulation (p, tau, nu, Z, ...);
- ``theory fit``: a parameter of the paper's theory fitted to our data (sigma_eq^2, a);
  agreement tests that our packings give the paper's parameters, the fit's chi^2/dof
  tests the theory's form;
- ``prediction``: a law the theory predicts with no free parameter (Z_n ~ n^{1/2}).

Status: ``agrees`` (|n_sigma| <= 2), ``tension`` (2 < |n_sigma| <= 3), ``disagrees``
(> 3), ``not measured`` (the estimator could not run: the reason is given), and for
the paper's bounds (azimuth flatness within 2 %, up to ~70 % in bridges) ``within
bound`` / ``exceeds bound``. ``poor fit`` is appended when the fit's chi^2 p-value is
below `validation.fits.POOR_FIT_P_VALUE`: such numbers are reported, not hidden.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from .analysis import Analysis
from .fits import Estimate
from .quantities import PAPER_NUMBERS as PAPER_NUMBERS
from .quantities import PaperNumber as PaperNumber
from .tex import tex_escape as tex_escape

#: keys that must be in results.json
REQUIRED_KEYS = ("p", "tau", "nu_lin", "nu_all", "sigma_eq2", "a", "Z", "phi")


_KIND = {pn.key: pn.kind for pn in PAPER_NUMBERS}


def _status(pn: PaperNumber, e: Estimate) -> tuple[float | None, str]:
    if e is None or not math.isfinite(e.value):
        reason = e.notes if e is not None else "not computed"
        return None, f"not measured ({reason})" if reason else "not measured"
    poor = ", poor fit" if e.poor_fit else ""
    if pn.kind == "none" or pn.paper is None:
        return None, "no paper value" + poor
    se = e.stderr if math.isfinite(e.stderr) else 0.0
    den = math.sqrt(se**2 + pn.paper_stderr**2)
    ns = (e.value - pn.paper) / den if den > 0 else (0.0 if e.value == pn.paper else math.inf)
    if pn.kind == "upper_bound":
        st = "within bound" if e.value <= pn.paper else "exceeds bound"
        ns = None  # a bound is not a value: no n_sigma
        if pn.key == "azimuth_max_dev" and e.quality is not None and e.value > pn.paper:
            # a bound below the counting noise cannot be resolved: say so
            if math.isfinite(e.quality.p_value) and e.quality.p_value >= 1e-3:
                st += f" (flat within counting noise, chi2 p = {e.quality.p_value:.2g})"
        return ns, st + poor
    a = abs(ns)
    st = "agrees" if a <= 2 else ("tension" if a <= 3 else "disagrees")
    if pn.role == "calibrated":
        st = "calibrated, " + st
    return ns, st + poor


def comparison(analysis: Analysis) -> list[dict[str, Any]]:
    """The rows of the table, in `PAPER_NUMBERS` order (JSON-ready dicts)."""
    rows = []
    for pn in PAPER_NUMBERS:
        e = analysis.estimates.get(pn.key)
        ns, st = _status(pn, e)
        d = e.to_dict() if e is not None else Estimate.missing(pn.key, "not computed").to_dict()
        d.update(
            {
                "key": pn.key,
                "label": pn.label,
                "paper": pn.paper,
                "paper_stderr": pn.paper_stderr if pn.paper_stderr else None,
                "n_sigma": ns if ns is None or math.isfinite(ns) else None,
                "status": st,
                "role": pn.role,
                "figure": pn.figure,
                "paper_note": pn.note,
            }
        )
        rows.append(d)
    return rows


def results_dict(analysis: Analysis, meta: dict[str, Any] | None = None) -> dict[str, Any]:
    """results.json: one entry per key (value, stderr, paper, n_sigma, status, ...) plus
    ``meta`` (preset, reduced-statistics flag, ...), ``per_phi`` estimates, ``counts``
    (configurations, bridges, estimator failures) and the analysis ``options``."""
    out: dict[str, Any] = {r["key"]: r for r in comparison(analysis)}
    for k in REQUIRED_KEYS:
        if k not in out:  # pragma: no cover - PAPER_NUMBERS lists them all
            raise KeyError(k)
    out["meta"] = dict(meta or {})
    out["meta"]["reference_phi"] = analysis.reference_phi
    out["per_phi"] = {
        f"{phi:g}": {k: e.to_dict() for k, e in est.items()}
        for phi, est in analysis.per_phi.items()
    }
    counts = dict(analysis.counts)
    counts["per_phi"] = {f"{k:g}": v for k, v in counts.get("per_phi", {}).items()}
    out["counts"] = counts
    out["options"] = analysis.options.to_dict()
    return out


def _fmt(x: Any, nd: int = 4) -> str:
    if x is None:
        return "–"
    if isinstance(x, float) and not math.isfinite(x):
        return "–"
    return f"{x:.{nd}g}"


def _ours(r: dict[str, Any]) -> str:
    if r["value"] is None:
        return "–"
    se = f" ± {_fmt(r['stderr'], 2)}" if r["stderr"] is not None else ""
    return f"{_fmt(r['value'])}{se}"


def _paper(r: dict[str, Any]) -> str:
    if r["paper"] is None:
        return "–"
    bound = "≤ " if _KIND.get(r["key"]) == "upper_bound" else "~"
    if r["paper_stderr"]:
        return f"{_fmt(r['paper'])} ± {_fmt(r['paper_stderr'])}"
    return f"{bound}{_fmt(r['paper'])}"


def _quality(r: dict[str, Any]) -> str:
    q = r.get("quality")
    if not q or q.get("chi2_per_dof") is None:
        return ""
    return f"χ²/dof = {q['chi2_per_dof']:.2f} ({q['dof']}), p = {_fmt(q['p_value'], 2)}"


#: the numbers `summary` prints (the headline of the job)
SUMMARY_KEYS = ("phi", "Z", "p", "tau", "nu_lin", "nu_all", "sigma_eq2", "a")
_ASCII = {"±": "+-", "≤": "<=", "–": "-", "σ": "sigma"}


def _ascii(s: str) -> str:
    for k, v in _ASCII.items():
        s = s.replace(k, v)
    return s


def summary(analysis: Analysis, keys: tuple[str, ...] = SUMMARY_KEYS) -> str:
    """The terminal summary of the job (ASCII): for each headline number, ours with its
    standard error, the paper's value, n_sigma and the status of the comparison."""
    rows = {r["key"]: r for r in comparison(analysis)}
    lines = [f"  {'':10s} {'ours':>18s}  {'paper':>12s}  {'n_sigma':>7s}  status"]
    for k in keys:
        r = rows.get(k)
        if r is None:
            continue
        lines.append(
            f"  {k:10s} {_ascii(_ours(r)):>18s}  {_ascii(_paper(r)):>12s}  "
            f"{_ascii(_fmt(r['n_sigma'], 2)):>7s}  {_ascii(r['status'])}"
        )
    return "\n".join(lines)


def markdown(analysis: Analysis, meta: dict[str, Any] | None = None) -> str:
    """results.md: the comparison table, per-Phi numbers, counts and failures."""
    meta = meta or {}
    rows = comparison(analysis)
    lines = ["# Reproduction of Mehta, Barker & Luck (2004): comparison table", ""]
    if meta.get("reduced_statistics"):
        lines += [
            f"**Reduced statistics ({meta.get('preset', '?')} preset)**: "
            "uncertainties are large and some fits are under-powered.",
            "",
        ]
    for k in ("preset", "n_spheres", "configs_per_phi", "phis", "seed", "n_boot", "runs"):
        if k in meta:
            lines.append(f"- {k}: {meta[k]}")
    for run, digest in (meta.get("run_sha256") or {}).items():
        lines.append(f"- SHA-256 of {run}: `{digest}`")
    lines += [f"- reference Φ (single-Φ figures): {analysis.reference_phi:g}", ""]
    lines += [
        "| quantity | paper | ours | n_σ | status | role | fit quality | figure |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['label']} (`{r['key']}`) | {_paper(r)} | {_ours(r)} | "
            f"{_fmt(r['n_sigma'], 2)} | {r['status']} | {r['role']} | {_quality(r)} | "
            f"{r['figure']} |"
        )
    notes = [
        f"- `{r['key']}`: {r['notes']}" for r in rows if r.get("notes") and r["value"] is not None
    ]
    notes += [f"- `{r['key']}` (paper): {r['paper_note']}" for r in rows if r.get("paper_note")]
    if notes:
        lines += ["", "## Notes", ""] + notes
    lines += ["", "## Per volume fraction", ""]
    keys = (
        "phi",
        "Z",
        "p",
        "p_mle",
        "tau",
        "tau_mle",
        "nu_lin",
        "nu_all",
        "sigma_eq2",
        "a",
        "fraction_in_bridges",
        "linear_fraction",
    )
    phis = sorted(analysis.per_phi)
    lines.append("| quantity | " + " | ".join(f"Φ = {p:g}" for p in phis) + " |")
    lines.append("|---|" + "---|" * len(phis))
    for k in keys:
        cells = []
        for p in phis:
            e = analysis.per_phi[p].get(k)
            cells.append(_ours(e.to_dict()) if e is not None else "–")
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    lines += ["", "## Counts", ""]
    for p, c in sorted(analysis.counts.get("per_phi", {}).items()):
        lines.append(f"- Φ = {p:g}: " + ", ".join(f"{k} {v}" for k, v in c.items()))
    fails = analysis.counts.get("failures", [])
    lines += ["", f"## Estimator failures ({len(fails)})", ""]
    lines += [f"- {f}" for f in fails] or ["- none"]
    lines += [
        "",
        "Uncertainties: bootstrap over configurations (B = "
        f"{analysis.options.n_boot}, seed {analysis.options.seed}); n_σ = (ours - paper) / "
        "sqrt(se² + se_paper²), where only Z has a quoted paper error. s = n - "
        f"{analysis.options.s_offset:g} in Thvar.",
        "",
    ]
    return "\n".join(lines)


def latex(analysis: Analysis, meta: dict[str, Any] | None = None) -> str:
    """results.tex: the comparison table as a LaTeX table (booktabs not required)."""
    meta = meta or {}
    rows = comparison(analysis)
    cap = "Paper's numbers beside ours (bootstrap standard errors over configurations)."
    if meta.get("reduced_statistics"):
        cap += f" Reduced statistics ({meta.get('preset', '?')} preset)."
    lines = [
        r"\begin{table}[htb]",
        r"\centering\small",
        r"\begin{tabular}{lllllll}",
        r"\hline",
        r"quantity & paper & ours & $n_\sigma$ & status & role & $\chi^2$/dof \\",
        r"\hline",
    ]
    for r in rows:
        q = r.get("quality") or {}
        chi = _fmt(q.get("chi2_per_dof"), 3) if q.get("chi2_per_dof") is not None else "--"
        cells = [
            r["label"],
            _paper(r),
            _ours(r),
            _fmt(r["n_sigma"], 2),
            r["status"],
            r["role"],
            chi,
        ]
        lines.append(" & ".join(tex_escape(c) for c in cells) + r" \\")
    lines += [
        r"\hline",
        r"\end{tabular}",
        rf"\caption{{{tex_escape(cap)}}}",
        r"\label{tab:results}",
        r"\end{table}",
        "",
    ]
    return "\n".join(lines)


def write_report(
    analysis: Analysis,
    out_dir: str | os.PathLike[str],
    *,
    meta: dict[str, Any] | None = None,
    overwrite: bool = False,
) -> dict[str, Path]:
    """Write results.json, results.md and results.tex into ``out_dir``.

    Existing files are refused (FileExistsError) unless ``overwrite``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "results.json", "md": out / "results.md", "tex": out / "results.tex"}
    if not overwrite:
        exist = [str(p) for p in paths.values() if p.exists()]
        if exist:
            raise FileExistsError(f"write_report: refusing to overwrite {exist} (use overwrite)")
    text = json.dumps(_clean(results_dict(analysis, meta)), indent=2, allow_nan=False)
    paths["json"].write_text(text)
    paths["md"].write_text(markdown(analysis, meta))
    paths["tex"].write_text(latex(analysis, meta))
    return paths


def _clean(x: Any) -> Any:
    """JSON-safe copy: numpy scalars/arrays to Python, nan/inf to None, keys to str."""
    import numpy as np

    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, bool | np.bool_):
        return bool(x)
    if isinstance(x, int | np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        v = float(x)
        return v if math.isfinite(v) else None
    if x is None or isinstance(x, str):
        return x
    return str(x)
