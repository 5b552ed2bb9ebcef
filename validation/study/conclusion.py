"""The study's conclusion, computed from its tables: what is robust, what moves, what matches.

`conclude(study_csvs)` reads one or more ``study.csv`` tables written by
``bridgestat study`` (a file, or a folder holding one) and answers, from the ``phi =
pooled`` rows (each *reading*'s headline numbers, as the paper quotes them):

- per paper quantity (`validation.study.table.PAPER_QUANTITIES`): the smallest and
  largest value across the readings and which readings give them, the median, how many
  readings lie within 2 sigma of the paper, and whether the quantity is **robust** or
  **moves** (rule below); the same for the simulator readings and the DEM readings
  apart; how far the identification convention alone moves it (the largest spread
  across conventions of one source) and how far the source alone moves it (the largest
  spread across sources under one convention);
- the best joint match with the paper's table (lowest chi^2 of
  `validation.study.score.joint_score`, complete readings first) and its residuals;
- whether some reading gives the paper's headline together, p = 0.37 and
  sigma_eq^2 = 0.093 with tau ~ 2 and Z ~ 4.6 (`HEADLINE`): every one of the four within
  `MATCH_SIGMA` = 2 sigma of the paper, sigma as the joint score defines it.

**Readings.** A reading is one (study, source, convention) of a table; readings of
different tables are distinct even when they share a name (the same source at another
N, or the same chains analysed twice, count twice). The ``spec.toml`` beside each
``study.csv`` (``bridgestat study`` writes it) says the study's name, each source's
kind (``simulator`` and ``runs`` -> group *simulator*; ``dem`` and ``packings``, the
packing files of other DEM codes -> group *DEM*), each convention's triplet rule, and
the relative tolerances of the score (``[study.tolerance]``, default
`validation.study.spec.DEFAULT_REL_TOL`). A table without a SPEC beside it is read
with the default tolerances and sources of unknown kind (counted in "all", in neither
group). Conventions with the ``random`` rule are the study's *control* (a uniformly
random stable triplet): they are scored and ranked, but left out of the spreads and
the robust / moves classification, which describe readings of the paper's unknowns.

**Tolerance.** For a quantity the paper gives, e_q is its quoted error (Z: 0.1) or
``rel_tol_q x |paper|`` (the smallest ``rel_tol_q`` of the studies, so that tables with
different tolerances are judged by the strictest); for a quantity it does not give
(linear_fraction) ``DEFAULT_REL_TOL x |median across readings|``. The resolution is
sigma_q = sqrt(e_q^2 + se_q^2), se_q the median bootstrap standard error of the
readings: the sigma with which the joint score compares one reading with the paper.

**Resolved values.** A reading's value of a quantity is *resolved* when its standard
error is at most e_q (its own error no larger than the tolerance it is compared with; a
value without a standard error counts as resolved). An unresolved value (a failed or
under-powered fit, e.g. sigma_eq^2 = 74 +- 32 or a = 1000 at its fit bound) can neither
show that a quantity moves nor match the paper: the extremes, medians and
classifications are over resolved values, and the extremes over every value and the
number left out are reported beside them. "Within 2 sigma" counts every finite value,
as the joint score does.

**Rule (robust / moves).** A quantity is *robust* across a set of readings when every
resolved value lies in one band of width 2 sigma_q: ``max - min <= 2 sigma_q``, i.e. the
readings cannot be told apart at the resolution of the comparison with the paper;
otherwise it *moves*, by ``(max - min) / sigma_q`` resolutions. The set is every
non-control reading; the same rule gives the simulator and DEM classifications.

**Headline.** A reading gives the paper's headline when p, sigma_eq^2, tau and Z are
each resolved and within `MATCH_SIGMA` of the paper (its study's joint-score
residuals); the closest reading is the one with the smallest largest |residual| of the
four among those with all four resolved.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import statistics
import textwrap
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .score import PAPER_TABLE, PaperTarget, Score, joint_score
from .spec import DEFAULT_REL_TOL, POOLED
from .table import COLUMNS, PAPER_QUANTITIES

#: the paper's headline numbers that must match together (each within MATCH_SIGMA)
HEADLINE = ("p", "sigma_eq2", "tau", "Z")
#: |residual| at or below which a reading matches a paper number
MATCH_SIGMA = 2.0
#: the two kinds of packings compared
GROUPS = ("simulator", "dem")
_GROUP_LABEL = {"simulator": "simulator", "dem": "DEM", "unknown": "unknown kind"}
_KIND_GROUP = {"simulator": "simulator", "runs": "simulator", "dem": "dem", "packings": "dem"}
#: the file a folder given as a study holds, and the SPEC beside it
STUDY_CSV = "study.csv"
SPEC_FILE = "spec.toml"
_SHORT = {"fraction_in_bridges": "fraction", "sigma_eq2": "σ_eq²"}
#: pages of `StudyConclusion.pdf_pages`
CONCLUSION_PAGES = 2


class StudyTableError(ValueError):
    """A study table that cannot be read: names the file (and line) and the problem."""


# ----------------------------------------------------------------------------- reading


@dataclasses.dataclass(frozen=True)
class StudyTable:
    """The pooled rows of one ``study.csv`` and what its SPEC says about them.

    `pooled` holds (source, convention, quantity, value, stderr) in file order; `kinds`
    maps source -> SPEC kind ("unknown" without a SPEC), `rules` convention -> triplet
    rule ("history" for recorded triplets), `tolerance` quantity -> relative tolerance."""

    path: Path
    name: str
    spec_path: Path | None
    pooled: tuple[tuple[str, str, str, float, float], ...]
    kinds: tuple[tuple[str, str], ...] = ()
    rules: tuple[tuple[str, str], ...] = ()
    tolerance: tuple[tuple[str, float], ...] = ()

    def kind(self, source: str) -> str:
        return dict(self.kinds).get(source, "unknown")

    def rule(self, convention: str) -> str | None:
        return dict(self.rules).get(convention)

    def rel_tol(self, quantity: str) -> float:
        return dict(self.tolerance).get(quantity, DEFAULT_REL_TOL)


def _float_cell(text: str, where: str, column: str) -> float:
    if text.strip() == "":
        return math.nan
    try:
        return float(text)
    except ValueError:
        raise StudyTableError(f"{where}: column {column} is {text!r}, not a number") from None


def _read_spec(
    spec: Path, where: str
) -> tuple[str | None, dict[str, str], dict[str, str], dict[str, float]]:
    """Name, source kinds, convention rules and tolerances from a study's SPEC (read as
    TOML only: the SPEC was validated when the study ran, and a DEM source must not need
    LAMMPS here)."""
    try:
        data = tomllib.loads(spec.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise StudyTableError(
            f"{where}: the SPEC beside it, {spec}, is not valid TOML ({exc})"
        ) from None
    st = data.get("study", {})
    st = st if isinstance(st, dict) else {}
    name = st.get("name") if isinstance(st.get("name"), str) else None
    kinds = {
        str(t["name"]): str(t.get("kind", "unknown"))
        for t in data.get("source", [])
        if isinstance(t, dict) and "name" in t
    }
    rules = {}
    for t in data.get("convention", []):
        if isinstance(t, dict) and "name" in t:
            trip = t.get("triplets", "history")
            rules[str(t["name"])] = str(t.get("rule", "lowest")) if trip == "infer" else "history"
    tol = {}
    raw = st.get("tolerance", {})
    for k, v in raw.items() if isinstance(raw, dict) else ():
        if isinstance(v, bool) or not isinstance(v, int | float) or not v >= 0:
            raise StudyTableError(
                f"{where}: {spec}: study.tolerance.{k} = {v!r} is not a number >= 0"
            )
        tol[str(k)] = float(v)
    return name, kinds, rules, tol


def read_study_table(path: str | os.PathLike[str], *, what: str = "study") -> StudyTable:
    """Read ``study.csv`` (or the one in folder `path`) and the ``spec.toml`` beside it.

    Raises `StudyTableError` naming the file: missing, not a study table (its header is
    not exactly `validation.study.table.COLUMNS`), a row of the wrong length or with a
    value that is not a number (line number), no ``pooled`` row (no finished reading)."""
    p = Path(path)
    if p.is_dir():
        if not (p / STUDY_CSV).is_file():
            raise StudyTableError(f"{what} {p}: folder holds no {STUDY_CSV}")
        p = p / STUDY_CSV
    elif not p.is_file():
        raise StudyTableError(f"{what} {p}: no such file or folder")
    try:
        with p.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise StudyTableError(f"{what} {p}: cannot be read as CSV ({exc})") from None
    if not rows or tuple(c.strip() for c in rows[0]) != COLUMNS:
        got = textwrap.shorten(", ".join(rows[0]), 80) if rows else "empty file"
        raise StudyTableError(
            f"{what} {p}: not a study table (columns {got}; expected {', '.join(COLUMNS)})"
        )
    pooled = []
    for i, r in enumerate(rows[1:], start=2):
        if not r:
            continue
        if len(r) != len(COLUMNS):
            raise StudyTableError(
                f"{what} {p} line {i}: {len(r)} fields, expected {len(COLUMNS)} "
                f"({', '.join(COLUMNS)})"
            )
        src, conv, phi, q, v, se = r
        value = _float_cell(v, f"{what} {p} line {i}", "value")
        stderr = _float_cell(se, f"{what} {p} line {i}", "stderr")
        if phi == POOLED:
            pooled.append((src, conv, q, value, stderr))
    if not pooled:
        raise StudyTableError(
            f"{what} {p}: no '{POOLED}' rows (no finished reading to conclude on)"
        )
    spec = p.parent / SPEC_FILE
    name, kinds, rules, tol = (None, {}, {}, {})
    if spec.is_file():
        name, kinds, rules, tol = _read_spec(spec, f"{what} {p}")
    return StudyTable(
        path=p,
        name=name or p.parent.name or p.stem,
        spec_path=spec if spec.is_file() else None,
        pooled=tuple(pooled),
        kinds=tuple(sorted(kinds.items())),
        rules=tuple(sorted(rules.items())),
        tolerance=tuple(sorted(tol.items())),
    )


def read_study_tables(
    paths: Sequence[str | os.PathLike[str]], *, what: str = "study"
) -> list[StudyTable]:
    """`read_study_table` of each path; a table given twice is refused, and two studies
    of the same name are told apart by their folder (then by a number)."""
    if isinstance(paths, str | os.PathLike):
        paths = [paths]
    if not paths:
        raise StudyTableError(f"{what}: no study table given")
    tables: list[StudyTable] = []
    seen: dict[Path, str] = {}
    for x in paths:
        t = read_study_table(x, what=what)
        key = t.path.resolve()
        if key in seen:
            raise StudyTableError(f"{what} {x}: the table {t.path} is given twice")
        seen[key] = str(x)
        tables.append(t)
    names = [t.name for t in tables]
    out = []
    for i, t in enumerate(tables):
        name = t.name
        if names.count(name) > 1:
            name = f"{name} ({t.path.parent})"
            if sum(1 for u in tables[:i] if u.name == t.name and u.path.parent == t.path.parent):
                name = f"{name} #{i + 1}"
        out.append(dataclasses.replace(t, name=name))
    return out


# ----------------------------------------------------------------------------- results


@dataclasses.dataclass(frozen=True)
class Reading:
    """One (study, source, convention): its pooled numbers, group, and joint score."""

    study: str
    source: str
    convention: str
    group: str  # "simulator" | "dem" | "unknown"
    control: bool
    values: tuple[tuple[str, float, float], ...]  # (quantity, value, stderr)
    score: Score

    @property
    def label(self) -> str:
        return f"{self.study}: {self.source} / {self.convention}"

    def value(self, quantity: str) -> tuple[float, float]:
        for q, v, se in self.values:
            if q == quantity:
                return v, se
        return math.nan, math.nan

    def residual(self, quantity: str) -> float:
        return dict(self.score.residuals).get(quantity, math.nan)


@dataclasses.dataclass(frozen=True)
class Spread:
    """A quantity across a set of readings. `lo`, `hi` (and their readings), `median` and
    the classification (`robust`, None: no resolved value) are over the *resolved*
    values (standard error at most e_q); `lo_all`, `hi_all` over every finite value;
    `within`: how many finite values lie within `MATCH_SIGMA` of the paper (None: the
    paper gives no value)."""

    n: int
    n_resolved: int = 0
    lo: float = math.nan
    lo_at: str = ""
    hi: float = math.nan
    hi_at: str = ""
    median: float = math.nan
    lo_all: float = math.nan
    hi_all: float = math.nan
    within: int | None = None
    robust: bool | None = None

    @property
    def range(self) -> float:
        return self.hi - self.lo

    @property
    def n_unresolved(self) -> int:
        return self.n - self.n_resolved

    @property
    def verdict(self) -> str:
        if self.robust is None:
            if self.n == 0:
                return "not measured"
            return "not resolved" if self.n_resolved == 0 else "one resolved value"
        return "robust" if self.robust else "moves"

    def verdict_text(self) -> str:
        """The verdict, with how many values were resolved where some were not."""
        if self.robust is None and self.n_resolved == 1:
            return f"one resolved value of {self.n}"
        if self.n_unresolved and self.n_resolved:
            return f"{self.verdict} ({self.n_resolved} of {self.n} resolved)"
        return self.verdict


@dataclasses.dataclass(frozen=True)
class QuantityConclusion:
    """What the readings say about one paper quantity (the module's rule)."""

    key: str
    paper: float | None
    upper_bound: bool
    tolerance: float  # e_q
    sigma: float  # sigma_q = sqrt(e_q^2 + median se^2)
    all: Spread
    simulator: Spread
    dem: Spread
    by_convention: tuple[float, str]  # largest spread across conventions of one source
    by_source: tuple[float, str]  # largest spread across sources under one convention

    @property
    def verdict(self) -> str:
        return self.all.verdict

    @property
    def moves_by(self) -> float:
        """(max - min) / sigma_q across every non-control reading."""
        return self.all.range / self.sigma if self.sigma > 0 else math.nan

    def paper_text(self) -> str:
        if self.paper is None:
            return "–"
        return f"≤ {self.paper:g}" if self.upper_bound else f"{self.paper:g}"


@dataclasses.dataclass(frozen=True)
class StudyConclusion:
    """The conclusion of one or more studies (module docstring): `quantities` in the
    order of the paper's table, the `readings` ranked best joint match first,
    `headline_matches` the readings that give p, sigma_eq^2, tau and Z together."""

    tables: tuple[StudyTable, ...]
    readings: tuple[Reading, ...]
    quantities: tuple[QuantityConclusion, ...]
    headline_matches: tuple[Reading, ...]
    closest_headline: Reading | None

    @property
    def best(self) -> Reading | None:
        return self.readings[0] if self.readings else None

    @property
    def reproduces_headline(self) -> bool:
        return bool(self.headline_matches)

    def quantity(self, key: str) -> QuantityConclusion:
        return next(q for q in self.quantities if q.key == key)

    def robust(self) -> list[str]:
        return [q.key for q in self.quantities if q.verdict == "robust"]

    def moving(self) -> list[str]:
        return [q.key for q in self.quantities if q.verdict == "moves"]

    def controls(self) -> list[Reading]:
        return [r for r in self.readings if r.control]

    # ------------------------------------------------------------------ text
    def summary(self) -> list[str]:
        """The conclusion in a few sentences (plain text, one per item)."""
        out = []
        rob = [q for q in self.quantities if q.verdict == "robust"]
        mov = sorted(
            (q for q in self.quantities if q.verdict == "moves"), key=lambda q: -q.moves_by
        )
        n = sum(not r.control for r in self.readings)
        out.append(
            f"Robust across the {n} readings (resolved values within 2σ_q of each other): "
            + (
                ", ".join(
                    f"{q.key} {q.all.lo:.3g}–{q.all.hi:.3g} (paper {q.paper_text()}; "
                    f"{_within(q.all)} within 2σ"
                    + (f"; {q.all.n_resolved} of {q.all.n} resolved" if q.all.n_unresolved else "")
                    + ")"
                    for q in rob
                )
                if rob
                else "none"
            )
            + "."
        )
        if mov:
            out.append(
                "Moves: "
                + "; ".join(
                    f"{q.key} {q.all.lo:.3g}–{q.all.hi:.3g} ({q.moves_by:.3g} σ; convention "
                    f"alone up to {q.by_convention[0]:.3g}, source alone up to "
                    f"{q.by_source[0]:.3g})"
                    for q in mov
                )
                + "."
            )
        unres = [q for q in self.quantities if q.all.n_unresolved]
        if unres:
            out.append(
                "Left out as unresolved (standard error above the tolerance): "
                + ", ".join(f"{q.key} {q.all.n_unresolved} of {q.all.n}" for q in unres)
                + "."
            )
        for g in GROUPS:
            rs = [q for q in self.quantities if getattr(q, g).robust]
            ng = sum(r.group == g and not r.control for r in self.readings)
            if ng:
                label = _GROUP_LABEL[g][0].upper() + _GROUP_LABEL[g][1:]
                out.append(
                    f"{label} readings alone ({ng}): robust "
                    + (", ".join(q.key for q in rs) or "none")
                    + "; "
                    + ", ".join(
                        f"{q.key} {getattr(q, g).lo:.3g}–{getattr(q, g).hi:.3g}"
                        for q in self.quantities
                        if q.key in HEADLINE and getattr(q, g).n_resolved
                    )
                    + "."
                )
        b = self.best
        if b is not None:
            out.append(
                f"Best joint match: {b.label}, χ² = {b.score.chi2:.1f} over "
                f"{b.score.n_scored} quantities ("
                + ", ".join(f"{k} {r:+.2f}" for k, r in b.score.residuals)
                + ")."
            )
        target = ", ".join(f"{t.key} = {t.value:g}" for t in _targets(HEADLINE))
        if self.headline_matches:
            out.append(
                f"Yes: {', '.join(r.label for r in self.headline_matches)} give(s) {target} "
                f"together (each within {MATCH_SIGMA:g} σ)."
            )
        else:
            c = self.closest_headline
            near = (
                ""
                if c is None
                else f" Closest: {c.label} ("
                + ", ".join(f"{k} {c.value(k)[0]:.3g}, {c.residual(k):+.1f} σ" for k in HEADLINE)
                + ")."
            )
            out.append(
                f"No: no reading gives {target} together (each within {MATCH_SIGMA:g} σ).{near}"
            )
        return out

    def markdown(self, *, heading: str = "##") -> str:
        """The conclusion as a Markdown section: summary, the quantity table, the split by
        source kind, the ranking and the headline check."""
        h, hh = heading, heading + "#"
        L = [f"{h} What the readings say (computed from the study tables)", ""]
        L += [
            "Studies: "
            + "; ".join(
                f"`{t.name}` ({t.path}, {_count(self.readings, t.name)})" for t in self.tables
            )
            + ".",
            "",
        ]
        L += [f"- {s}" for s in self.summary()]
        L += ["", f"{hh} Each paper quantity across the readings", ""]
        L += [
            "Rule: robust when max − min ≤ 2σ_q over the resolved values of the non-control "
            "readings, σ_q² = e_q² + se_q² (e_q the paper's quoted error or its tolerance × "
            "|paper|, se_q the median standard error); otherwise it moves by "
            "(max − min)/σ_q. Resolved: standard error ≤ e_q; 'all values' gives the "
            "extremes with the unresolved ones too. Within 2σ: readings whose joint-score "
            "residual is at most 2 (one-sided for the fraction in bridges), every value. "
            "'convention alone': the largest spread across conventions of one source; "
            "'source alone': the largest spread across sources under one convention.",
            "",
        ]
        head = [
            "quantity",
            "paper",
            "σ_q",
            "verdict",
            "min (reading)",
            "max (reading)",
            "median",
            "moves by",
            "all values (unresolved)",
            "within 2σ",
            "convention alone",
            "source alone",
        ]
        L += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for q in self.quantities:
            a = q.all
            if a.n_resolved == 0:
                L.append(f"| {q.key} | {q.paper_text()} | | {a.verdict} |" + " |" * 8)
                continue
            L.append(
                f"| {q.key} | {q.paper_text()} | {q.sigma:.2g} | **{q.all.verdict_text()}** | "
                f"{a.lo:.3g} ({a.lo_at}) | {a.hi:.3g} ({a.hi_at}) | {a.median:.3g} | "
                f"{q.moves_by:.3g} σ | {_all_values(a)} | {_within(a)} | "
                f"{q.by_convention[0]:.3g} ({q.by_convention[1]}) | "
                f"{q.by_source[0]:.3g} ({q.by_source[1]}) |"
            )
        L += ["", f"{hh} Simulator and DEM packings apart", ""]
        head = ["quantity", "paper"] + [
            f"{_GROUP_LABEL[g]}: {x}" for g in GROUPS for x in ("min – max", "verdict", "within 2σ")
        ]
        L += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for q in self.quantities:
            cells = [q.key, q.paper_text()]
            for g in GROUPS:
                s: Spread = getattr(q, g)
                cells += (
                    ["n/a", s.verdict, _within(s)]
                    if s.n_resolved == 0
                    else [f"{s.lo:.3g} – {s.hi:.3g}", s.verdict_text(), _within(s)]
                )
            L.append("| " + " | ".join(cells) + " |")
        ctrl = self.controls()
        if ctrl:
            L += [
                "",
                f"Controls (random triplet rule), scored but not in the spreads: {len(ctrl)} "
                "readings.",
            ]
        L += ["", f"{hh} Joint match with the paper's table", ""]
        keys = [t.key for t in PAPER_TABLE]
        L += ["| rank | reading | χ² | " + " | ".join(f"r({k})" for k in keys) + " |"]
        L += ["|" + "---|" * (3 + len(keys))]
        for i, r in enumerate(self.readings[:10], 1):
            res = dict(r.score.residuals)
            star = "*" if r.score.missing else ""
            L.append(
                f"| {i} | {r.label} | {r.score.chi2:.1f}{star} | "
                + " | ".join(f"{res[k]:+.2f}" if k in res else "n/a" for k in keys)
                + " |"
            )
        L += [
            "",
            f"The 10 best of {len(self.readings)} readings; * = some quantities not measured "
            "(ranked after every complete reading).",
            "",
            f"{hh} The paper's headline together: "
            + ", ".join(f"{t.key} = {t.value:g}" for t in _targets(HEADLINE)),
            "",
        ]
        L.append(self.summary()[-1])
        L += ["", "Readings within 2σ of each headline number alone:", ""]
        for k in HEADLINE:
            ok = [
                r.label
                for r in self.readings
                if not r.control and abs(r.residual(k)) <= MATCH_SIGMA
            ]
            L.append(
                f"- {k}: {len(ok)}"
                + (f" ({', '.join(ok[:8])}{', ...' if len(ok) > 8 else ''})" if ok else "")
            )
        return "\n".join(L) + "\n"

    def latex(self) -> str:
        """A short LaTeX section: the summary and the quantity table (`validation.tex`)."""
        from validation.tex import itemize, tabular, tex_escape

        def rng(sp: Spread) -> str:
            if sp.n_resolved == 0:
                return sp.verdict
            return f"{sp.lo:.3g}--{sp.hi:.3g} ({sp.verdict_text()})"

        rows = [
            [
                tex_escape(q.key),
                tex_escape(q.paper_text()),
                q.all.verdict_text(),
                "n/a" if q.all.n_resolved == 0 else f"{q.all.lo:.3g}--{q.all.hi:.3g}",
                "n/a" if q.all.n_resolved == 0 else f"{q.moves_by:.3g}",
                tex_escape(_within(q.all)),
                rng(q.simulator),
                rng(q.dem),
            ]
            for q in self.quantities
        ]
        head = [
            "quantity",
            "paper",
            "verdict",
            "resolved values",
            r"moves by ($\sigma_q$)",
            r"within 2$\sigma$",
            "simulator",
            "DEM",
        ]
        studies = "; ".join(
            f"{tex_escape(t.name)} ({_count(self.readings, t.name)})" for t in self.tables
        )
        return (
            "\\section*{What the readings say}\n"
            "Computed from the study tables of \\texttt{bridgestat study}: " + studies + ". "
            "A quantity is robust when the spread of its resolved pooled values (standard "
            "error at most the tolerance) across the non-control readings is at most "
            "$2\\sigma_q$, the resolution of the joint score (the paper's error or "
            "tolerance, and the median standard error); otherwise it moves by "
            "(max $-$ min)/$\\sigma_q$.\n"
            + itemize(tex_escape(s).replace(r"$\sigma$\_q", r"$\sigma_q$") for s in self.summary())
            + "\n\\begin{center}\\resizebox{\\linewidth}{!}{%\n"
            + tabular(head, rows, "llllllll")
            + "}\\end{center}\n"
        )

    def pdf_pages(self) -> list[Any]:
        """`CONCLUSION_PAGES` A4 matplotlib figures (text and tables, as report.pdf's
        comparison table): the summary and the quantity table, then the split by source
        kind and the ranking. The caller saves and closes them."""
        from validation import figures as _figures

        plt = _figures._plt()
        figs = []
        # page 1: summary and the quantity table
        fig = _a4_page(plt, "What the readings say (computed from the study tables)")
        studies = "; ".join(f"{t.name} ({_count(self.readings, t.name)})" for t in self.tables)
        fig.text(
            0.5, 0.945, textwrap.fill("Studies: " + studies, 120), ha="center", va="top", fontsize=7
        )
        y = 0.92
        for s in self.summary():
            txt = textwrap.fill("• " + s, 125, subsequent_indent="  ")
            fig.text(0.04, y, txt, ha="left", va="top", fontsize=7)
            y -= 0.0112 * (txt.count("\n") + 1) + 0.005
        rule = (
            "Rule: robust when max − min ≤ 2σ_q over the resolved values (standard error ≤ "
            "e_q) of the non-control readings, σ_q² = e_q² + se_q² (e_q: the paper's quoted "
            "error, or its relative tolerance × |paper|; se_q: the median standard error); "
            "otherwise it moves by (max − min)/σ_q. Within 2σ: joint-score residual ≤ 2, "
            "every value. 'all values': extremes with the unresolved values (how many)."
        )
        txt = textwrap.fill(rule, 135)
        fig.text(0.04, y - 0.004, txt, ha="left", va="top", fontsize=6.5, style="italic")
        y -= 0.0105 * (txt.count("\n") + 1) + 0.02
        head = [
            "quantity",
            "paper",
            "verdict",
            "min (reading)",
            "max (reading)",
            "median",
            "moves by",
            "all values",
            "within 2σ",
        ]
        widths = (12, 5, 12, 25, 25, 6, 8, 12, 7)
        cells = []
        for q in self.quantities:
            a = q.all
            if a.n_resolved == 0:
                cells.append([q.key, q.paper_text(), a.verdict, "", "", "", "", "", _within(a)])
                continue
            cells.append(
                [
                    q.key,
                    q.paper_text(),
                    q.all.verdict_text(),
                    f"{a.lo:.3g} ({a.lo_at})",
                    f"{a.hi:.3g} ({a.hi_at})",
                    f"{a.median:.3g}",
                    f"{q.moves_by:.3g} σ",
                    _all_values(a),
                    _within(a),
                ]
            )
        _draw_table(fig, (0.03, 0.03, 0.94, y - 0.03), head, cells, widths)
        figs.append(fig)
        # page 2: simulator vs DEM, convention vs source, the ranking, the headline
        fig = _a4_page(plt, "Simulator and DEM packings apart; the joint match with the paper")
        head = ["quantity", "paper", "simulator", "DEM", "convention alone", "source alone"]
        widths = (12, 5, 24, 24, 28, 28)
        cells = []
        for q in self.quantities:
            row = [q.key, q.paper_text()]
            for g in GROUPS:
                sp: Spread = getattr(q, g)
                row.append(
                    sp.verdict
                    if sp.n_resolved == 0
                    else f"{sp.lo:.3g} – {sp.hi:.3g}, {sp.verdict_text()}, {_within(sp)} within 2σ"
                )
            row += [
                f"{q.by_convention[0]:.3g} ({q.by_convention[1]})",
                f"{q.by_source[0]:.3g} ({q.by_source[1]})",
            ]
            cells.append(row)
        _draw_table(fig, (0.03, 0.55, 0.94, 0.39), head, cells, widths)
        keys = [t.key for t in PAPER_TABLE]
        head = ["rank", "reading", "χ²"] + [f"r({_SHORT.get(k, k)})" for k in keys]
        widths = (4, 36, 6) + (7,) * len(keys)
        cells = []
        for i, r in enumerate(self.readings[:10], 1):
            res = dict(r.score.residuals)
            chi = f"{r.score.chi2:.1f}" + ("*" if r.score.missing else "")
            cells.append(
                [str(i), r.label, chi] + [f"{res[k]:+.2f}" if k in res else "n/a" for k in keys]
            )
        fig.text(
            0.04,
            0.535,
            f"The 10 best joint matches of {len(self.readings)} readings (χ² of the study's "
            "score; r = (ours − paper)/σ; * = some quantities not measured)",
            ha="left",
            va="top",
            fontsize=7,
        )
        _draw_table(fig, (0.03, 0.2, 0.94, 0.32), head, cells, widths)
        txt = textwrap.fill(self.summary()[-1], 115)
        fig.text(0.04, 0.17, txt, ha="left", va="top", fontsize=8, weight="bold")
        figs.append(fig)
        return figs


def _a4_page(plt: Any, title: str) -> Any:
    """An A4 portrait figure with `title` at its top (a page of report.pdf)."""
    fig = plt.figure(figsize=(8.27, 11.69))
    fig.text(0.5, 0.97, title, ha="center", va="top", fontsize=12)
    return fig


def _draw_table(
    fig: Any,
    rect: tuple[float, float, float, float],
    head: list[str],
    cells: list[list[str]],
    widths: Sequence[int],
) -> None:
    ax = fig.add_axes(rect)
    ax.axis("off")
    wrapped = [[textwrap.fill(c, w) for c, w in zip(row, widths, strict=True)] for row in cells]
    if not wrapped:
        ax.text(0.5, 0.5, "no reading", ha="center", va="center")
        return
    tab = ax.table(
        cellText=wrapped,
        colLabels=head,
        colWidths=[w / sum(widths) for w in widths],
        loc="upper center",
        cellLoc="left",
    )
    tab.auto_set_font_size(False)
    tab.set_fontsize(6)
    h = rect[3]
    for (i, _), cell in tab.get_celld().items():
        lines = 1 if i == 0 else max(c.count("\n") + 1 for c in wrapped[i - 1])
        cell.set_height((0.011 * lines + 0.007) / h)


def _all_values(s: Spread) -> str:
    if s.n_unresolved == 0:
        return "same"
    return f"{s.lo_all:.3g} – {s.hi_all:.3g} ({s.n_unresolved})"


def _within(s: Spread) -> str:
    return "–" if s.within is None else f"{s.within} of {s.n}"


def _count(readings: Sequence[Reading], study: str) -> str:
    rs = [r for r in readings if r.study == study]
    by = {g: sum(r.group == g for r in rs) for g in ("simulator", "dem", "unknown")}
    parts = [f"{v} {_GROUP_LABEL[g]}" for g, v in by.items() if v]
    return f"{len(rs)} readings: " + ", ".join(parts)


def _targets(keys: Sequence[str]) -> list[PaperTarget]:
    by = {t.key: t for t in PAPER_TABLE}
    return [by[k] for k in keys]


# ----------------------------------------------------------------------------- the rule


def _resolved(se: float, e: float) -> bool:
    """A value is resolved when its standard error is at most the tolerance e_q (no
    standard error: resolved, the value carries no stated error)."""
    return not math.isfinite(se) or se <= e


def _spread(
    readings: Sequence[Reading], key: str, target: PaperTarget | None, e: float, sigma: float
) -> Spread:
    vals = [(r, *r.value(key)) for r in readings]
    vals = [(r, v, se) for r, v, se in vals if math.isfinite(v)]
    if not vals:
        return Spread(0)
    within = None
    if target is not None:
        within = sum(abs(r.residual(key)) <= MATCH_SIGMA for r, _, _ in vals)
    lo_all = min(v for _, v, _ in vals)
    hi_all = max(v for _, v, _ in vals)
    res = [x for x in vals if _resolved(x[2], e)]
    if not res:
        return Spread(len(vals), 0, lo_all=lo_all, hi_all=hi_all, within=within)
    lo = min(res, key=lambda x: x[1])
    hi = max(res, key=lambda x: x[1])
    return Spread(
        n=len(vals),
        n_resolved=len(res),
        lo=lo[1],
        lo_at=lo[0].label,
        hi=hi[1],
        hi_at=hi[0].label,
        median=statistics.median(v for _, v, _ in res),
        lo_all=lo_all,
        hi_all=hi_all,
        within=within,
        # one value cannot show agreement across readings
        robust=None if len(res) < 2 else (hi[1] - lo[1]) <= 2.0 * sigma,
    )


def _largest_spread(
    readings: Sequence[Reading], key: str, group_by: str, e: float
) -> tuple[float, str]:
    """The largest (max - min) of the resolved values of `key` among readings sharing
    (study, `group_by`)."""
    groups: dict[tuple[str, str], list[float]] = {}
    for r in readings:
        v, se = r.value(key)
        if math.isfinite(v) and _resolved(se, e):
            groups.setdefault((r.study, getattr(r, group_by)), []).append(v)
    best = (0.0, "–")
    for (study, name), vs in groups.items():
        if len(vs) > 1 and max(vs) - min(vs) > best[0]:
            best = (max(vs) - min(vs), f"{study}: {name}")
    return best


def conclude(
    study_csvs: Sequence[str | os.PathLike[str]] | str | os.PathLike[str],
    *,
    what: str = "study",
) -> StudyConclusion:
    """The conclusion of the study tables `study_csvs` (each a ``study.csv`` or a folder
    holding one): see the module docstring for the readings, the tolerance and the rule.

    Raises `StudyTableError` (a ValueError) naming a table that cannot be read, headed by
    `what` (the argument's name: ``--study`` on the command line)."""
    tables = read_study_tables(study_csvs, what=what)
    readings: list[Reading] = []
    for t in tables:
        by: dict[tuple[str, str], list[tuple[str, float, float]]] = {}
        for s, c, q, v, se in t.pooled:
            by.setdefault((s, c), []).append((q, v, se))
        tol = {k.key: t.rel_tol(k.key) for k in PAPER_TABLE}
        for (s, c), vals in by.items():
            score = joint_score(s, c, {q: (v, se) for q, v, se in vals}, tol)
            readings.append(
                Reading(
                    study=t.name,
                    source=s,
                    convention=c,
                    group=_KIND_GROUP.get(t.kind(s), "unknown"),
                    control=t.rule(c) == "random",
                    values=tuple(vals),
                    score=score,
                )
            )
    # best joint match first: the score's own order (`validation.study.score.rank`)
    ranked = tuple(sorted(readings, key=lambda r: r.score.rank_key))
    core = [r for r in ranked if not r.control]
    targets = {t.key: t for t in PAPER_TABLE}
    quantities = []
    for key in PAPER_QUANTITIES:
        t = targets.get(key)
        vals = [r.value(key) for r in core]
        finite = [v for v, _ in vals if math.isfinite(v)]
        ses = [se for v, se in vals if math.isfinite(v) and math.isfinite(se)]
        # (se_q: the median over every finite value, resolved or not)
        if t is not None:
            rel = min(tb.rel_tol(key) for tb in tables)
            e = t.quoted_error if t.quoted_error > 0 else rel * abs(t.value)
        else:
            e = DEFAULT_REL_TOL * abs(statistics.median(finite)) if finite else math.nan
        se_med = statistics.median(ses) if ses else 0.0
        sigma = math.hypot(e, se_med)
        quantities.append(
            QuantityConclusion(
                key=key,
                paper=None if t is None else t.value,
                upper_bound=bool(t is not None and t.upper_bound),
                tolerance=e,
                sigma=sigma,
                all=_spread(core, key, t, e, sigma),
                simulator=_spread([r for r in core if r.group == "simulator"], key, t, e, sigma),
                dem=_spread([r for r in core if r.group == "dem"], key, t, e, sigma),
                by_convention=_largest_spread(core, key, "source", e),
                by_source=_largest_spread(core, key, "convention", e),
            )
        )

    tol_of = {q.key: q.tolerance for q in quantities}

    def headline_worst(r: Reading) -> float:
        """max |r_q| over the headline; inf when one is not measured or not resolved."""
        if not all(_resolved(r.value(k)[1], tol_of[k]) for k in HEADLINE):
            return math.inf
        rs = [abs(r.residual(k)) for k in HEADLINE]
        return max(rs) if all(math.isfinite(x) for x in rs) else math.inf

    def headline_ok(r: Reading) -> bool:
        return headline_worst(r) <= MATCH_SIGMA

    matches = tuple(r for r in ranked if headline_ok(r))
    measured = [r for r in ranked if math.isfinite(headline_worst(r))]
    closest = min(measured, key=headline_worst) if measured else None
    return StudyConclusion(
        tables=tuple(tables),
        readings=ranked,
        quantities=tuple(quantities),
        headline_matches=matches,
        closest_headline=closest,
    )


# ----------------------------------------------------------------------------- outputs

#: what `write_conclusion` writes
CONCLUSION_FILES = ("conclusion.md", "conclusion.pdf")


def write_conclusion(
    study_csvs: Sequence[str | os.PathLike[str]],
    out_dir: str | os.PathLike[str],
    *,
    force: bool = False,
    what: str = "study",
) -> tuple[Path, Path, StudyConclusion]:
    """``conclusion.md`` and ``conclusion.pdf`` (`StudyConclusion.pdf_pages`) of the
    study tables into ``out_dir``. Everything is checked first (tables, the folder,
    existing outputs, refused unless `force`); a refused call writes nothing."""
    from matplotlib.backends.backend_pdf import PdfPages

    from validation import figures as _figures
    from validation.outputs import check_output_dir

    out = check_output_dir(out_dir)
    res = conclude(study_csvs, what=what)
    old = [out / n for n in CONCLUSION_FILES if (out / n).exists()]
    if old and not force:
        raise FileExistsError(
            f"{out} already holds {', '.join(p.name for p in old)}: pass --force to replace "
            "them, or choose another --out"
        )
    out.mkdir(parents=True, exist_ok=True)
    md = out / CONCLUSION_FILES[0]
    md.write_text(res.markdown(heading="#"), encoding="utf-8")
    pdf = out / CONCLUSION_FILES[1]
    plt = _figures._plt()
    with PdfPages(pdf, metadata={"Creator": "bridgestat", "CreationDate": None}) as doc:
        for fig in res.pdf_pages():
            try:
                doc.savefig(fig)
            finally:
                plt.close(fig)
    return md, pdf, res
