"""The joint-match score of a reading against the paper's table.

For each scored quantity q with our value x_q +- s_q and the paper's value P_q:

    chi^2 = sum_q r_q^2,   r_q = (x_q - P_q) / sigma_q,   sigma_q^2 = s_q^2 + e_q^2,

where e_q is the paper's quoted uncertainty where it gives one (Z = 4.6 +- 0.1) and
otherwise ``rel_tol_q * |P_q|`` (the SPEC's ``[study.tolerance]``, default
`DEFAULT_REL_TOL` = 10 %): the paper quotes p ~ 0.37 etc. without errors, and a 10 %
tolerance is our reading of "~". The fraction in bridges is a one-sided bound ("up to
~70 %"): r = 0 at or below it, (x - P) / sigma above it.

The paper's numbers come from the validation package's single definition,
`validation.report.PAPER_NUMBERS`; `PAPER_TABLE` selects the scored ones. A reading
whose estimate of some quantity is missing is scored on the others and ranked after
every complete reading (its missing quantities are named).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

from .spec import DEFAULT_REL_TOL

#: the quantities of the paper's table that enter the joint score
SCORED = ("p", "tau", "nu_lin", "nu_all", "sigma_eq2", "a", "Z", "fraction_in_bridges")


@dataclasses.dataclass(frozen=True)
class PaperTarget:
    """One scored number of the paper: value, quoted error (0: none), kind."""

    key: str
    value: float
    quoted_error: float = 0.0
    upper_bound: bool = False

    def sigma(self, stderr: float, rel_tol: float) -> float:
        e = self.quoted_error if self.quoted_error > 0 else rel_tol * abs(self.value)
        s = stderr if math.isfinite(stderr) else 0.0
        return math.sqrt(s * s + e * e)

    def residual(self, value: float, stderr: float, rel_tol: float) -> float:
        """(ours - paper) / sigma; 0 inside a one-sided bound; NaN when not measured."""
        if not math.isfinite(value):
            return math.nan
        d = value - self.value
        if self.upper_bound and d <= 0:
            return 0.0
        return d / self.sigma(stderr, rel_tol)


def _paper_table() -> tuple[PaperTarget, ...]:
    from validation.report import PAPER_NUMBERS

    by = {pn.key: pn for pn in PAPER_NUMBERS}
    return tuple(
        PaperTarget(
            key=k,
            value=float(by[k].paper),
            quoted_error=float(by[k].paper_stderr or 0.0),
            upper_bound=by[k].kind == "upper_bound",
        )
        for k in SCORED
    )


#: the scored numbers, from `validation.report.PAPER_NUMBERS`
PAPER_TABLE: tuple[PaperTarget, ...] = _paper_table()


@dataclasses.dataclass(frozen=True)
class Score:
    """The joint match of one reading: chi^2, residuals by quantity, missing quantities."""

    source: str
    convention: str
    chi2: float
    n_scored: int
    residuals: tuple[tuple[str, float], ...]
    missing: tuple[str, ...]

    @property
    def rank_key(self) -> tuple[int, float]:
        return (len(self.missing), self.chi2)


def joint_score(
    source: str,
    convention: str,
    values: Mapping[str, tuple[float, float]],
    rel_tol: Mapping[str, float] | None = None,
) -> Score:
    """Score one reading; `values` maps quantity -> (value, stderr) (pooled numbers)."""
    tol = rel_tol or {}
    res, missing = [], []
    for t in PAPER_TABLE:
        v, se = values.get(t.key, (math.nan, math.nan))
        r = t.residual(float(v), float(se), float(tol.get(t.key, DEFAULT_REL_TOL)))
        if math.isfinite(r):
            res.append((t.key, r))
        else:
            missing.append(t.key)
    chi2 = float(sum(r * r for _, r in res))
    return Score(source, convention, chi2, len(res), tuple(res), tuple(missing))


def rank(scores: Sequence[Score]) -> list[Score]:
    """Best first: complete readings by chi^2, then those with missing quantities."""
    return sorted(scores, key=lambda s: s.rank_key)


def scores_from_table(table: Any, spec: Any) -> list[Score]:
    """Scores of every reading in a study table (the ``phi == pooled`` rows)."""
    from .spec import POOLED

    pooled = table[table["phi"] == POOLED]
    tol = {t.key: spec.rel_tol(t.key) for t in PAPER_TABLE}
    out = []
    for (s, c), g in pooled.groupby(["source", "convention"], sort=False):
        vals = {
            q: (float(v), float(e))
            for q, v, e in zip(g["quantity"], g["value"], g["stderr"], strict=True)
        }
        out.append(joint_score(str(s), str(c), vals, tol))
    return rank(out)
