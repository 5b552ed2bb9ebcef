"""The study's conclusion (`validation.study.conclusion`) on hand-built study tables.

Each table is written as ``bridgestat study`` writes it (``study.csv`` in long format
and ``spec.toml`` beside it), with pooled numbers chosen so that the answer is known:
values at the paper's numbers match it (residual 0), a quantity equal in every reading
is robust, spreads just inside and just outside 2 sigma_q fall on either side of the
rule. The paper's numbers are taken from `validation.study.score.PAPER_TABLE`, never
re-typed. No randomness.
"""

from __future__ import annotations

import json
import math
import re
import shutil
from pathlib import Path

import pytest

from validation.cli import main
from validation.study.conclusion import (
    CONCLUSION_PAGES,
    HEADLINE,
    MATCH_SIGMA,
    StudyTableError,
    conclude,
)
from validation.study.score import PAPER_TABLE
from validation.study.spec import DEFAULT_REL_TOL
from validation.study.table import COLUMNS, PAPER_QUANTITIES

PAPER = {t.key: t.value for t in PAPER_TABLE}
REPO = Path(__file__).parents[2]
SE = 1e-4  # standard error of every hand-built value: far below every tolerance


def paper_values(**changes: float) -> dict[str, float]:
    """The paper's table (linear_fraction, which it does not give: 0.75), with changes."""
    vals = {q: PAPER.get(q, 0.75) for q in PAPER_QUANTITIES}
    vals.update(changes)
    return vals


def write_study(
    folder: Path,
    readings: dict[tuple[str, str], dict[str, float]],
    *,
    kinds: dict[str, str] | None = None,
    rules: dict[str, str] | None = None,
    tolerance: dict[str, float] | None = None,
    name: str | None = None,
    stderr: dict[tuple[str, str, str], float] | None = None,
    spec: bool = True,
) -> Path:
    """study.csv (pooled rows and one per-Phi row per reading) and spec.toml in `folder`."""
    folder.mkdir(parents=True, exist_ok=True)
    lines = [",".join(COLUMNS)]
    for (s, c), vals in readings.items():
        lines.append(f"{s},{c},0.58,p,{vals['p'] + 0.2},{SE}")  # per-Phi rows are ignored
        for q, v in vals.items():
            se = (stderr or {}).get((s, c, q), SE)
            lines.append(f"{s},{c},pooled,{q},{v},{'' if math.isnan(se) else se}")
    (folder / "study.csv").write_text("\n".join(lines) + "\n")
    if spec:
        kinds = kinds or {}
        rules = rules or {}
        t = ["[study]", f'name = "{name or folder.name}"']
        if tolerance:
            t.append("[study.tolerance]")
            t += [f"{k} = {v}" for k, v in tolerance.items()]
        for s in dict.fromkeys(s for s, _ in readings):
            t += ["[[source]]", f'name = "{s}"', f'kind = "{kinds.get(s, "simulator")}"']
        for c in dict.fromkeys(c for _, c in readings):
            rule = rules.get(c, "history")
            t += ["[[convention]]", f'name = "{c}"']
            t += (
                ['triplets = "history"']
                if rule == "history"
                else [
                    'triplets = "infer"',
                    f'rule = "{rule}"',
                ]
            )
        (folder / "spec.toml").write_text("\n".join(t) + "\n")
    return folder / "study.csv"


def sigma_q(key: str, rel_tol: float = DEFAULT_REL_TOL) -> float:
    """The module's resolution for hand-built values (all standard errors SE)."""
    t = next(t for t in PAPER_TABLE if t.key == key)
    e = t.quoted_error if t.quoted_error > 0 else rel_tol * abs(t.value)
    return math.hypot(e, SE)


# ----------------------------------------------------------------------------- answers


def test_a_reading_that_matches_jointly_is_named(tmp_path):
    csv = write_study(
        tmp_path / "s",
        {
            ("sim-paper", "history"): paper_values(),
            ("sim-default", "history"): paper_values(p=0.56, sigma_eq2=0.20),
            ("dem-gentle", "lowest"): paper_values(p=0.58, tau=1.7),
        },
        kinds={"dem-gentle": "dem"},
        rules={"lowest": "lowest"},
    )
    c = conclude([csv])
    assert c.reproduces_headline
    assert [r.label for r in c.headline_matches] == ["s: sim-paper / history"]
    assert c.best.label == "s: sim-paper / history"
    assert c.best.score.chi2 == pytest.approx(0.0, abs=1e-9)
    assert c.closest_headline.label == "s: sim-paper / history"
    md = c.markdown()
    assert "Yes: s: sim-paper / history" in md
    # p: two readings far from 0.37, one at it
    assert c.quantity("p").all.within == 1
    assert c.quantity("p").all.lo_at == "s: sim-paper / history"
    assert c.quantity("p").all.hi_at == "s: dem-gentle / lowest"


def test_no_reading_matches_and_the_closest_is_named(tmp_path):
    s = sigma_q("p")
    csv = write_study(
        tmp_path / "s",
        {
            # p at +3 sigma: fails the headline, largest |r| = 3
            ("near", "history"): paper_values(p=PAPER["p"] + 3 * s),
            # everything else right but Z at +5 sigma
            ("far", "history"): paper_values(Z=PAPER["Z"] + 5 * sigma_q("Z")),
        },
    )
    c = conclude(csv)
    assert not c.reproduces_headline and c.headline_matches == ()
    assert c.closest_headline.label == "s: near / history"
    assert c.closest_headline.residual("p") == pytest.approx(3.0, rel=1e-6)
    assert "No: no reading gives" in c.summary()[-1]
    assert set(HEADLINE) == {"p", "sigma_eq2", "tau", "Z"}
    # just inside 2 sigma on all four: a match
    csv2 = write_study(
        tmp_path / "t",
        {("edge", "history"): paper_values(p=PAPER["p"] + 0.99 * MATCH_SIGMA * s)},
    )
    assert [r.source for r in conclude(csv2).headline_matches] == ["edge"]


def test_robust_and_moving_quantities(tmp_path):
    st = sigma_q("tau")
    readings = {
        (f"sim-{i}", "history"): paper_values(
            p=0.30 + 0.1 * i,  # 0.30 .. 0.60: moves
            tau=PAPER["tau"] + (1.9 * st if i == 3 else 0.0),  # spread 1.9 sigma: robust
            nu_all=PAPER["nu_all"] + (2.1 * sigma_q("nu_all") if i == 3 else 0.0),  # moves
        )
        for i in range(4)
    }
    c = conclude(write_study(tmp_path / "s", readings))
    assert c.quantity("nu_lin").verdict == "robust"  # the same in every reading
    assert c.quantity("nu_lin").all.range == 0.0
    assert c.quantity("tau").verdict == "robust"
    assert c.quantity("nu_all").verdict == "moves"
    p = c.quantity("p")
    assert p.verdict == "moves"
    assert p.all.lo == pytest.approx(0.30) and p.all.hi == pytest.approx(0.60)
    assert p.moves_by == pytest.approx(0.30 / sigma_q("p"), rel=1e-9)
    assert p.all.lo_at == "s: sim-0 / history" and p.all.hi_at == "s: sim-3 / history"
    assert "nu_lin" in c.robust() and "p" in c.moving()
    # one source, one convention each: the spread is the sources'
    assert p.by_source == (pytest.approx(0.30), "s: history")
    assert p.by_convention == (0.0, "–")


def test_the_study_tolerance_sets_the_rule(tmp_path):
    # a spread of 0.10 in p: moves at the default 10 % of 0.37, robust at 20 %
    readings = {("a", "history"): paper_values(), ("b", "history"): paper_values(p=0.47)}
    assert conclude(write_study(tmp_path / "d", readings)).quantity("p").verdict == "moves"
    c = conclude(write_study(tmp_path / "w", readings, tolerance={"p": 0.2}))
    assert c.quantity("p").verdict == "robust"
    assert c.quantity("p").tolerance == pytest.approx(0.2 * PAPER["p"])


def test_simulator_and_dem_apart(tmp_path):
    # sigma_eq2: 0.20 in every simulator reading, 0.17 in every DEM reading
    readings = {
        ("sim-a", "history"): paper_values(sigma_eq2=0.20),
        ("sim-a", "lowest"): paper_values(sigma_eq2=0.20),
        ("dem-a", "lowest"): paper_values(sigma_eq2=0.17),
        ("dem-b", "force"): paper_values(sigma_eq2=0.17),
        ("packs", "lowest"): paper_values(sigma_eq2=0.17),
        ("dem-a", "random"): paper_values(sigma_eq2=0.9, p=0.9),  # the control
    }
    csv = write_study(
        tmp_path / "s",
        readings,
        kinds={"dem-a": "dem", "dem-b": "dem", "packs": "packings"},
        rules={"lowest": "lowest", "force": "force", "random": "random"},
    )
    c = conclude(csv)
    q = c.quantity("sigma_eq2")
    assert q.verdict == "moves"  # 0.03 > 2 x 0.0093
    assert q.simulator.verdict == "robust" and q.simulator.n == 2
    assert q.dem.verdict == "robust" and q.dem.n == 3
    assert (q.simulator.lo, q.dem.hi) == (pytest.approx(0.20), pytest.approx(0.17))
    # the control is scored and ranked, never in the spreads
    assert [r.label for r in c.controls()] == ["s: dem-a / random"]
    assert len(c.readings) == 6 and q.all.n == 5
    assert c.quantity("p").all.hi == pytest.approx(PAPER["p"])
    # convention alone moves nothing here; source alone moves sigma_eq2 by 0.03
    assert q.by_convention[0] == 0.0
    assert q.by_source == (pytest.approx(0.03), "s: lowest")
    # without a SPEC: no kinds, no controls
    (tmp_path / "s" / "spec.toml").unlink()
    c2 = conclude(csv)
    assert c2.quantity("sigma_eq2").simulator.n == 0 and c2.controls() == []
    assert {r.group for r in c2.readings} == {"unknown"}


def test_unresolved_values_are_left_out_and_reported(tmp_path):
    # a failed fit: sigma_eq2 = 74 +- 40 (standard error far above the tolerance)
    readings = {
        ("a", "history"): paper_values(),
        ("b", "history"): paper_values(sigma_eq2=74.0),
        ("c", "history"): paper_values(),
    }
    csv = write_study(tmp_path / "s", readings, stderr={("b", "history", "sigma_eq2"): 40.0})
    c = conclude(csv)
    q = c.quantity("sigma_eq2")
    assert q.verdict == "robust" and q.all.n_resolved == 2 and q.all.n_unresolved == 1
    assert q.all.hi_all == pytest.approx(74.0) and q.all.hi == pytest.approx(PAPER["sigma_eq2"])
    # its residual is small (se 40), but an unresolved value cannot match the headline
    b = next(r for r in c.readings if r.source == "b")
    assert abs(b.residual("sigma_eq2")) <= MATCH_SIGMA
    assert "s: b / history" not in [r.label for r in c.headline_matches]
    assert "sigma_eq2 1 of 3" in " ".join(c.summary())


def test_several_tables_and_their_outputs(tmp_path):
    a = write_study(tmp_path / "a", {("sim", "history"): paper_values(p=0.5)})
    b = write_study(tmp_path / "b", {("sim", "history"): paper_values(p=0.6)}, name="a")
    c = conclude([tmp_path / "a", b])  # a folder and a file; both named "a"
    assert len(c.readings) == 2 and len({r.study for r in c.readings}) == 2
    assert c.quantity("p").all.range == pytest.approx(0.1)
    md = c.markdown()
    assert "| p | 0.37 |" in md and "**moves**" in md
    tex = c.latex()
    assert tex.startswith("\\section*{What the readings say}") and "nu\\_lin" in tex
    figs = c.pdf_pages()
    assert len(figs) == CONCLUSION_PAGES
    import matplotlib.pyplot as plt

    for f in figs:
        plt.close(f)
    with pytest.raises(StudyTableError, match="given twice"):
        conclude([a, tmp_path / "a"])


# ----------------------------------------------------------------------------- errors


@pytest.fixture
def bad_tables(tmp_path):
    good = write_study(tmp_path / "good", {("sim", "history"): paper_values()})
    out = {"good": good, "missing": tmp_path / "nothing.csv", "empty_dir": tmp_path / "empty"}
    (tmp_path / "empty").mkdir()
    cols = tmp_path / "cols.csv"
    cols.write_text("source,convention,phi,quantity,value\nsim,history,pooled,p,0.5\n")
    out["columns"] = cols
    val = tmp_path / "val" / "study.csv"
    val.parent.mkdir()
    val.write_text(
        ",".join(COLUMNS) + "\nsim,history,pooled,p,0.5,0.01\nsim,history,pooled,tau,abc,0.1\n"
    )
    out["value"] = val
    nopool = tmp_path / "nopool.csv"
    nopool.write_text(",".join(COLUMNS) + "\nsim,history,0.58,p,0.5,0.01\n")
    out["no_pooled"] = nopool
    toml = write_study(tmp_path / "toml", {("sim", "history"): paper_values()})
    (toml.parent / "spec.toml").write_text("[study\nname = ")
    out["toml"] = toml
    return out


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("missing", "no such file or folder"),
        ("empty_dir", "holds no study.csv"),
        ("columns", "not a study table"),
        ("value", "line 3: column value is 'abc'"),
        ("no_pooled", "no 'pooled' rows"),
        ("toml", "spec.toml, is not valid TOML"),
    ],
)
def test_bad_tables_are_named(bad_tables, case, message, tmp_path, capsys):
    with pytest.raises(StudyTableError, match=re.escape(message)):
        conclude([bad_tables["good"], bad_tables[case]])
    # the command line: rc 2, the problem named, nothing written
    res = tmp_path / "res"
    res.mkdir(exist_ok=True)
    shutil.copy(REPO / "paper" / "results.json", res / "results.json")
    out = tmp_path / "out"
    rc = main(
        [
            "paper",
            "--results",
            str(res),
            "--out",
            str(out),
            "--study",
            str(bad_tables["good"]),
            str(bad_tables[case]),
        ]
    )
    assert rc == 2 and not out.exists()
    err = capsys.readouterr().err
    assert message in err and f"--study {bad_tables[case]}" in err
    assert main(["study", "--conclude", str(bad_tables[case]), "--out", str(out)]) == 2
    assert not out.exists()
    assert "--conclude" in capsys.readouterr().err


# ----------------------------------------------------------------------------- the report


def _pages(pdf: Path) -> int:
    return len(re.findall(rb"/Type\s*/Page(?![a-zA-Z])", pdf.read_bytes()))


def test_paper_report_gets_the_conclusion(tmp_path, capsys):
    from validation import figures
    from validation.paper import table_pages, write_paper
    from validation.quantities import PAPER_NUMBERS

    res = tmp_path / "res"  # a finished job: results.json only (figure pages say so)
    res.mkdir()
    shutil.copy(REPO / "paper" / "results.json", res / "results.json")
    rows = sum(pn.key in json.loads((res / "results.json").read_text()) for pn in PAPER_NUMBERS)
    a = write_study(tmp_path / "study-a", {("sim", "history"): paper_values(p=0.5)})
    b = write_study(
        tmp_path / "study-b",
        {("dem", "lowest"): paper_values()},
        kinds={"dem": "dem"},
        rules={"lowest": "lowest"},
    )
    out = tmp_path / "paper"
    assert (
        main(
            [
                "paper",
                "--results",
                str(res),
                "--out",
                str(out),
                "--study",
                str(a),
                "--study",
                str(b.parent),
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "study_conclusion.md (2 readings of 2 studies" in printed
    assert "together: yes: study-b: dem / lowest" in printed
    n_plain = table_pages(rows) + len(figures.FIGURES)
    assert _pages(out / "report.pdf") == n_plain + CONCLUSION_PAGES
    md = (out / "study_conclusion.md").read_text()
    assert "Yes: study-b: dem / lowest" in md
    tex = (out / "reproduction.tex").read_text()
    i, j = tex.index("\\input{results.tex}"), tex.index("What the readings say")
    assert i < j < tex.index("\\clearpage")
    # without --study: today's outputs, and a replaced folder keeps no stale conclusion
    assert main(["paper", "--results", str(res), "--out", str(out), "--force"]) == 0
    assert _pages(out / "report.pdf") == n_plain
    assert not (out / "study_conclusion.md").exists()
    assert "What the readings say" not in (out / "reproduction.tex").read_text()
    # the library call
    r = write_paper(tmp_path / "lib", results=res, study=[a], progress=False)
    assert r.conclusion is not None and r.conclusion.best.label == "study-a: sim / history"
    assert r.conclusion_md == tmp_path / "lib" / "study_conclusion.md"


def test_study_conclude_command(tmp_path, capsys):
    a = write_study(tmp_path / "s", {("sim", "history"): paper_values()})
    out = tmp_path / "c"
    assert main(["study", "--conclude", str(a), "--out", str(out)]) == 0
    assert (out / "conclusion.md").read_text().startswith("# What the readings say")
    assert _pages(out / "conclusion.pdf") == CONCLUSION_PAGES
    assert "Yes: s: sim / history" in capsys.readouterr().out
    assert main(["study", "--conclude", str(a), "--out", str(out)]) == 2  # exists
    assert main(["study", "--conclude", str(a), "--out", str(out), "--force"]) == 0
    assert main(["study", "--out", str(out)]) == 2  # neither SPEC nor --conclude


def test_committed_studies_agree_with_the_study_score():
    """On a committed study, the best joint match is the study's own ranking's
    (`validation.study.score.scores_from_table`, which study.md uses)."""
    import pandas as pd

    from validation.study.score import scores_from_table

    folder = REPO / "paper" / "study" / "finalists"
    if not (folder / "study.csv").exists():
        pytest.skip("no committed finalists study")
    c = conclude([folder])

    class Tol:
        tol = dict(c.tables[0].tolerance)

        def rel_tol(self, q):
            return self.tol.get(q, DEFAULT_REL_TOL)

    table = pd.read_csv(folder / "study.csv", dtype={"phi": str})
    best = scores_from_table(table, Tol())[0]
    assert (c.best.source, c.best.convention) == (best.source, best.convention)
    assert c.best.score.chi2 == pytest.approx(best.chi2, rel=1e-12)
    # the spread of p over the non-control, resolved readings, from the table directly
    t = c.tables[0]
    e = c.quantity("p").tolerance
    pooled = table[(table["phi"] == "pooled") & (table["quantity"] == "p")]
    keep = [
        t.rule(cv) != "random" and not (se > e)
        for cv, se in zip(pooled["convention"], pooled["stderr"], strict=True)
    ]
    assert c.quantity("p").all.lo == pytest.approx(pooled[keep]["value"].min(), rel=1e-12)
    assert c.quantity("p").all.hi == pytest.approx(pooled[keep]["value"].max(), rel=1e-12)
