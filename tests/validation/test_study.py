"""`bridgestat study`: SPEC validation before any work, the joint score, a tiny study end to
end (two simulator readings x two conventions x one Phi) and its resume.

No statistical test here: the tiny study (N = 150, 2 configurations) checks the
plumbing (files, columns, quantities, what is recomputed), not the numbers; the score
is checked on hand-made values with exact answers.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import pandas as pd
import pytest

from validation.cli import main
from validation.study import COLUMNS, SpecError, joint_score, load_spec, parse_spec
from validation.study import spec as spec_mod

TINY = """
[study]
name = "tiny"
phi = [0.58]
n_boot = 4
[study.analysis]
theta_min_count = 3
lsq_min_count = 2
nu_min_count = 2

[[source]]
name = "sim-a"
kind = "simulator"
n = 150
configs = 2
every = 1
warmup = 1
phi = [0.56, 0.58]
amplitude = { "0.56" = 0.18, "0.58" = 0.10 }

[[source]]
name = "sim-b"
kind = "simulator"
n = 150
configs = 2
every = 1
warmup = 1
amplitude = 0.10
[source.params]
mc_sweeps = 50

[[convention]]
name = "history"

[[convention]]
name = "lowest"
triplets = "infer"
rule = "lowest"
"""

PAPER_KEYS = (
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


def _write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def _base() -> dict:
    import tomllib

    return tomllib.loads(TINY)


@pytest.mark.parametrize(
    ("edit", "path", "allowed"),
    [
        (lambda d: d["study"].update(bootstrap=3), "bootstrap", "n_boot"),
        (lambda d: d["source"][0].update(confgs=3), "source[0].confgs", "configs"),
        (
            lambda d: d["source"][1]["params"].update(mc_sweep=3),
            "source[1].params.mc_sweep",
            "mc_sweeps",
        ),
        (lambda d: d["convention"][1].update(axis="x"), "convention[1].axis", "axis_rule"),
        (
            lambda d: d["convention"][1].update(analysis={"theta_min": 3}),
            "convention[1].analysis.theta_min",
            "theta_min_count",
        ),
        (lambda d: d["study"].update(tolerance={"q": 0.1}), "study.tolerance.q", "sigma_eq2"),
    ],
)
def test_unknown_key_is_named_with_allowed_keys(edit, path, allowed):
    d = _base()
    edit(d)
    with pytest.raises(SpecError) as ei:
        parse_spec(d)
    msg = str(ei.value)
    assert path in msg and "unknown key" in msg and allowed in msg


@pytest.mark.parametrize(
    ("edit", "path", "needle"),
    [
        (lambda d: d["convention"][1].update(rule="lowestt"), "convention[1].rule", "lowest"),
        (
            lambda d: d["convention"][1].update(axis_rule="voronoi"),
            "convention[1].axis_rule",
            "all_triplets",
        ),
        (
            lambda d: d["convention"][1].update(end_to_end="min"),
            "convention[1].end_to_end",
            "graph",
        ),
        (lambda d: d["source"][0].update(kind="md"), "source[0].kind", "simulator"),
        (lambda d: d["source"][0].update(n=-5), "source[0].n", "integer"),
        (lambda d: d["source"][0].update(amplitude={"0.56": 0.2}), "source[0].amplitude", "0.58"),
        (
            lambda d: d["source"][1]["params"].update(stability="wobbly"),
            "source[1].params",
            "stability",
        ),
        (lambda d: d["convention"][0].update(max_rise=0.5), "convention[0].max_rise", "infer"),
        (lambda d: d["source"][1].update(name="sim-a"), "source", "duplicate"),
        (lambda d: d["source"][1].update(name="a b"), "source[1].name", "letters"),
    ],
)
def test_bad_value_is_named(edit, path, needle):
    d = _base()
    edit(d)
    with pytest.raises(SpecError) as ei:
        parse_spec(d)
    assert str(ei.value).startswith(path) and needle in str(ei.value)


def test_rule_names_come_from_the_installed_triplet_rules():
    from sim.bridges.triplets import TRIPLET_RULES

    d = _base()
    d["convention"][1]["rule"] = "nope"
    with pytest.raises(SpecError) as ei:
        parse_spec(d)
    assert all(r in str(ei.value) for r in TRIPLET_RULES)
    for r in TRIPLET_RULES:  # every installed rule is accepted
        d["convention"][1]["rule"] = r
        assert parse_spec(d).convention("lowest").rule == r


def test_dem_source_without_lammps_refused_before_running(tmp_path, monkeypatch):
    monkeypatch.setattr(spec_mod, "dem_available", lambda: "LAMMPS not found (test)")
    text = TINY + textwrap.dedent(
        """
        [[source]]
        name = "dem-rain"
        kind = "dem"
        protocol = "rain"
        friction = 0.5
        n = 300
        """
    )
    spec = _write(tmp_path, text)
    out = tmp_path / "out"
    assert main(["study", str(spec), "--out", str(out), "--no-progress"]) == 2
    assert not out.exists()  # nothing ran, nothing was created
    with pytest.raises(SpecError, match=r"source\[2\].*needs LAMMPS.*LAMMPS not found"):
        load_spec(spec)


def test_not_applicable_cells_are_listed():
    d = _base()
    spec = parse_spec(d)
    dem = spec_mod.DemSource("dem", "rain", 0.5, 100, (1,))
    history = spec.convention("history")
    assert history.applies_to(dem) is not None
    assert spec_mod.Convention("f", triplets="infer", rule="force").applies_to(spec.sources[0])
    assert len(spec.cells()) == 6 and not spec.not_applicable()


def test_joint_score_exact_residuals():
    from validation.study import PAPER_TABLE

    paper = {t.key: (t.value, 0.0) for t in PAPER_TABLE}
    s = joint_score("s", "c", paper)
    assert s.chi2 == 0 and not s.missing and s.n_scored == len(PAPER_TABLE)
    vals = dict(paper)
    vals["p"] = (0.37 * 1.2, 0.0)  # 2 tolerances of 10 % above
    vals["Z"] = (4.6 - 0.2, 0.0)  # quoted error 0.1: -2
    vals["tau"] = (2.0 + 0.4, math.sqrt(0.2**2 * 3))  # sigma = sqrt(0.12 + 0.04) = 0.4: +1
    vals["fraction_in_bridges"] = (0.5, 0.01)  # below the one-sided bound: 0
    vals["a"] = (math.nan, math.nan)
    s = joint_score("s", "c", vals)
    r = dict(s.residuals)
    assert r["p"] == pytest.approx(2.0)
    assert r["Z"] == pytest.approx(-2.0)
    assert r["tau"] == pytest.approx(1.0)
    assert r["fraction_in_bridges"] == 0.0
    assert s.missing == ("a",)
    assert s.chi2 == pytest.approx(4 + 4 + 1)
    s2 = joint_score("s", "c", vals, {"p": 0.2})
    assert dict(s2.residuals)["p"] == pytest.approx(1.0)


def test_tiny_study_end_to_end_and_resume(tmp_path):
    spec = _write(tmp_path, TINY)
    out = tmp_path / "study"
    argv = ["study", str(spec), "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    table = pd.read_csv(out / "study.csv", dtype={"phi": str})
    assert tuple(table.columns) == COLUMNS
    assert set(table["phi"]) == {"0.56", "0.58", "pooled"}
    assert set(table.loc[table["source"] == "sim-b", "phi"]) == {"0.58", "pooled"}
    for (s, c, phi), g in table.groupby(["source", "convention", "phi"]):
        assert set(PAPER_KEYS) <= set(g["quantity"]), (s, c, phi)
    # the pooled configurations are those of both Phi
    n = table[table["quantity"] == "n_configs"].set_index(["source", "convention", "phi"])
    assert n.loc[("sim-a", "lowest", "pooled"), "value"] == 4
    assert n.loc[("sim-a", "lowest", "0.56"), "value"] == 2
    readings = set(zip(table["source"], table["convention"], strict=True))
    assert readings == {(s, c) for s in ("sim-a", "sim-b") for c in ("history", "lowest")}
    # measured, not placeholders: Z and the fraction in bridges are finite everywhere
    for q in ("Z", "fraction_in_bridges", "p"):
        assert table.loc[table["quantity"] == q, "value"].notna().all(), q
    md = (out / "study.md").read_text()
    assert "Best-matching reading:" in md and "| sim-b / lowest |" in md
    for stem in ("study_quantities", "study_vs_mc_sweeps"):
        for ext in ("png", "pdf"):
            assert (out / f"{stem}.{ext}").stat().st_size > 0
    assert (out / "runs" / "sim-a-phi0.58-seed1.h5").exists()
    cells = sorted((out / "cells").glob("*.json"))
    assert len(cells) == 10  # 6 cells + 4 readings
    stamp = {p.name: p.stat().st_mtime_ns for p in cells}

    # a finished study is refused without --resume / --force; nothing is touched
    assert main(argv) == 2
    assert {p.name: p.stat().st_mtime_ns for p in cells} == stamp

    # --resume: every cell complete, none recomputed
    from validation.study import run_study

    res = run_study(load_spec(spec), out, resume=True, progress=False)
    assert res.computed == [] and len(res.reused) == 10 and not res.failures
    assert {p.name: p.stat().st_mtime_ns for p in cells} == stamp

    # an interrupted study (one cell lost): only that cell and its reading are redone
    (out / "cells" / "sim-b__lowest__0.58.json").unlink()
    res = run_study(load_spec(spec), out, resume=True, progress=False)
    assert sorted(res.computed) == ["sim-b__lowest__0.58", "sim-b__lowest__pooled"]
    for p in cells:
        if not p.name.startswith("sim-b__lowest"):
            assert p.stat().st_mtime_ns == stamp[p.name], p.name

    # a changed definition of a complete cell is refused, not mixed in
    changed = _write(tmp_path, TINY.replace("mc_sweeps = 50", "mc_sweeps = 60"), "changed.toml")
    assert main(["study", str(changed), "--out", str(out), "--resume", "--no-progress"]) == 2


@pytest.mark.parametrize("name", ["screening", "finalists", "collectivity"])
def test_committed_specs_are_valid(name, monkeypatch):
    """The SPEC templates under paper/study/specs parse (DEM availability aside: their
    DEM sources are checked against LAMMPS only when run)."""
    from sim.bridges.triplets import TRIPLET_RULES

    needed = {"random", "force"} if name == "screening" else set()
    if not needed <= set(TRIPLET_RULES):
        pytest.skip(f"triplet rules {sorted(needed - set(TRIPLET_RULES))} not installed")
    monkeypatch.setattr(spec_mod, "dem_available", lambda: None)
    path = Path(__file__).parents[2] / "paper" / "study" / "specs" / f"{name}.toml"
    spec = load_spec(path)
    sims = [s for s in spec.sources if s.kind == "simulator"]
    if name == "screening":
        assert len(spec.cells()) >= 24
        assert all(s.n >= 1000 for s in spec.sources if hasattr(s, "n"))
    elif name == "collectivity":  # turns_per_round k from the collective rule upwards
        ks = sorted(dict(s.params).get("turns_per_round", 1) for s in sims)
        assert ks[0] == 1 and len(set(ks)) == len(ks) >= 4
    else:
        assert all(s.n == 2200 and s.configs == 100 for s in sims)
        assert set(spec.phis) == {0.56, 0.58}


@pytest.mark.slow
def test_dem_study_end_to_end(tmp_path):
    """A LAMMPS pour (N = 300, gentle, friction 1) through three inferring conventions:
    the DEM cells exist, history is not applicable, and Z, the fraction in bridges and
    the spheres without a triplet are measured (minutes; needs LAMMPS)."""
    from sim.bridges.triplets import TRIPLET_RULES

    if spec_mod.dem_available() is not None or "force" not in TRIPLET_RULES:
        pytest.skip("needs sim.dem with LAMMPS and the force rule")
    text = """
    [study]
    name = "dem"
    n_boot = 4
    [study.analysis]
    theta_min_count = 3
    lsq_min_count = 2
    nu_min_count = 2

    [[source]]
    name = "dem-gentle"
    kind = "dem"
    protocol = "gentle"
    friction = 1.0
    n = 300

    [[convention]]
    name = "history"
    [[convention]]
    name = "lowest"
    triplets = "infer"
    [[convention]]
    name = "force"
    triplets = "infer"
    rule = "force"
    """
    spec = _write(tmp_path, text)
    out = tmp_path / "study"
    assert main(["study", str(spec), "--out", str(out), "--no-progress"]) == 0
    assert (out / "pours" / "dem-gentle-seed1" / "pour.json").exists()
    table = pd.read_csv(out / "study.csv", dtype={"phi": str})
    assert set(table["phi"]) == {"measured", "pooled"}
    assert set(table["convention"]) == {"lowest", "force"}
    for q in ("Z", "fraction_in_bridges", "no_triplet_fraction", "phi"):
        assert table.loc[table["quantity"] == q, "value"].notna().all(), q
    assert (
        "dem-gentle x history (DEM pours have no deposition history)"
        in (out / "study.md").read_text()
    )


def _write_lammps(packing, folder: Path) -> None:
    """A packing as `bridgestat pour` writes it: particles.dump (base spheres type 2) and
    a local dump of contacts with a normal-force column."""
    import numpy as np

    import sim

    folder.mkdir(parents=True)
    lx, ly = float(packing.box[0]), float(packing.box[1])
    top = float(packing.points[:, 2].max()) + 2
    head = f"ITEM: BOX BOUNDS pp pp ff\n0 {lx:.17g}\n0 {ly:.17g}\n0 {top:.17g}\n"
    rows = [
        f"{i + 1} {2 if b else 1} {x:.17g} {y:.17g} {z:.17g} {d / 2:.17g}"
        for i, ((x, y, z), b, d) in enumerate(
            zip(packing.points, packing.is_base, packing.diameters, strict=True)
        )
    ]
    (folder / "particles.dump").write_text(
        f"ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n{packing.n}\n{head}"
        "ITEM: ATOMS id type x y z radius\n" + "\n".join(rows) + "\n"
    )
    pairs = sim.contacts(packing, tol=1e-6)
    fn = np.linspace(1.0, 2.0, len(pairs))
    rows = [f"{i + 1} {j + 1} {f:.17g}" for (i, j), f in zip(pairs, fn, strict=True)]
    (folder / "contacts.dump").write_text(
        f"ITEM: TIMESTEP\n0\nITEM: NUMBER OF ENTRIES\n{len(pairs)}\n{head}"
        "ITEM: ENTRIES id1 id2 fn\n" + "\n".join(rows) + "\n"
    )


def test_packing_files_source(tmp_path):
    """Packing files of another code (two deposits written as LAMMPS dumps): history is
    not applicable, the inferred convention gives a `measured` cell with Z, Phi and the
    fraction in bridges measured."""
    import sim

    for seed in (1, 2):
        pk = sim.deposit(300, lx=5.0, ly=5.0, seed=seed)
        _write_lammps(pk, tmp_path / f"pack{seed}")
    text = """
    [study]
    name = "files"
    n_boot = 4
    [study.analysis]
    theta_min_count = 3
    lsq_min_count = 2
    nu_min_count = 2
    [[source]]
    name = "files"
    kind = "packings"
    packings = ["pack1", { particles = "pack2/particles.dump", contacts = "pack2/contacts.dump" }]
    base_types = [2]
    [[convention]]
    name = "history"
    [[convention]]
    name = "lowest"
    triplets = "infer"
    """
    spec = _write(tmp_path, text)
    out = tmp_path / "study"
    assert main(["study", str(spec), "--out", str(out), "--no-progress"]) == 0
    table = pd.read_csv(out / "study.csv", dtype={"phi": str})
    assert set(table["phi"]) == {"measured", "pooled"}
    assert set(table["convention"]) == {"lowest"}
    cell = table[table["phi"] == "measured"].set_index("quantity")["value"]
    assert cell["n_configs"] == 2
    for q in ("Z", "phi", "fraction_in_bridges", "no_triplet_fraction"):
        assert pd.notna(cell[q]), q
    assert 0.3 < cell["phi"] < 0.7 and 3.0 < cell["Z"] < 7.0
    md = (out / "study.md").read_text()
    assert "files x history (packing files have no deposition history)" in md
    # a missing packing file is named before anything runs
    (tmp_path / "pack2" / "contacts.dump").unlink()
    with pytest.raises(SpecError, match=r"source\[0\]\.packings\[1\].*contacts.dump: no such file"):
        load_spec(spec)


def test_analysis_list_overrides_take_names_and_are_validated():
    d = _base()
    d["convention"][1]["analysis"] = {"theta_alternatives": ["raw", "central"]}
    conv = parse_spec(d).convention("lowest")
    assert dict(conv.analysis)["theta_alternatives"] == ("raw", "central")
    d["convention"][1]["analysis"] = {"theta_alternatives": ["bogus"]}
    with pytest.raises(SpecError, match=r"theta_alternatives.*raw_half"):
        parse_spec(d)


# TINY's [study] table (the reduced analysis minima) for both targets
CALIBRATED = (
    TINY[: TINY.index("[[source]]")]
    .replace('"tiny"', '"calibrated"')
    .replace("phi = [0.58]", "phi = [0.56, 0.58]")
    + """[[source]]
name = "sim-cal"
kind = "simulator"
n = 150
configs = 2
every = 1
warmup = 1
calibrate = { amplitudes = [0.5, 0.05], cycles = 40 }

[[convention]]
name = "history"
"""
)


@pytest.mark.parametrize(
    ("calibrate", "path", "needle"),
    [
        ("{ amplitudes = [0.1] }", "source[0].calibrate.amplitudes", "at least two"),
        ("{ amplitudes = [0.1, 0.1] }", "source[0].calibrate.amplitudes", "duplicate"),
        ("{ amplitudes = [0.1, 11.0] }", "source[0].calibrate.amplitudes[1]", "10"),
        ("{ amplitudes = [0.1, 0.2], cycles = 5 }", "source[0].calibrate.cycles", "[20"),
        ("{ amplitudes = [0.1, 0.2], sweeps = 5 }", "source[0].calibrate.sweeps", "cycles"),
        ("{ cycles = 50 }", "source[0].calibrate.amplitudes", "required"),
    ],
)
def test_calibration_plan_errors_are_named(tmp_path, calibrate, path, needle):
    text = CALIBRATED.replace("{ amplitudes = [0.5, 0.05], cycles = 40 }", calibrate)
    with pytest.raises(SpecError) as ei:
        load_spec(_write(tmp_path, text))
    assert path in str(ei.value) and needle in str(ei.value)
    both = CALIBRATED.replace("calibrate =", "amplitude = 0.1\ncalibrate =")
    with pytest.raises(SpecError, match="one of amplitude, calibration, calibrate"):
        load_spec(_write(tmp_path, both, "both.toml"))


def test_calibrated_reading_runs_at_its_own_interpolated_amplitude(tmp_path):
    """The study measures the reading's Phi(A) first (DIR/calibration/NAME.json), each
    chain runs at the amplitude interpolated for its target, study.md reports both, a
    resume reuses the table, and a changed plan is refused before any work."""
    import sim

    spec_path = _write(tmp_path, CALIBRATED)
    out = tmp_path / "study"
    assert main(["study", str(spec_path), "--out", str(out), "--no-progress"]) == 0
    cal = out / "calibration" / "sim-cal.json"
    table = sim.CalibrationTable.load(cal)
    assert sorted(table.amplitude) == [0.05, 0.5] and table.cycles == 40 and table.n == 150
    assert (out / "calibration" / "sim-cal.png").stat().st_size > 0
    md = (out / "study.md").read_text()
    assert "## Calibration of the simulator readings" in md
    for phi in (0.56, 0.58):
        a = sim.amplitude_for_phi(phi, table)
        run = sim.load_run(out / "runs" / f"sim-cal-phi{phi:.2f}-seed1.h5")
        assert run.spec.params.amplitude == a  # the interpolated amplitude, exactly
        assert f"Φ {phi:.2f}: A = {a:.4f}" in md
    stamp = cal.stat().st_mtime_ns
    from validation.study import run_study

    res = run_study(load_spec(spec_path), out, resume=True, progress=False)
    assert not res.failures and cal.stat().st_mtime_ns == stamp
    other = _write(tmp_path, CALIBRATED.replace("cycles = 40", "cycles = 41"), "other.toml")
    assert main(["study", str(other), "--out", str(out), "--resume", "--no-progress"]) == 2
    assert cal.stat().st_mtime_ns == stamp


def _table(amps, phis, steady=None):
    import sim

    k = len(amps)
    return sim.CalibrationTable(
        n=150,
        lx=5.0,
        ly=5.0,
        seed=0,
        cycles=40,
        params={},
        amplitude=tuple(amps),
        phi=tuple(phis),
        phi_se=(1e-4,) * k,
        Z=(4.5,) * k,
        Z_se=(0.01,) * k,
        tau_phi=(1.0,) * k,
        warmup=(5,) * k,
        steady=tuple(steady or [True] * k),
        unstable=(0.0,) * k,
    )


def test_plan_amplitude_interpolates_takes_the_nearest_or_refuses():
    """Inside the measured range: the interpolated A; outside but within REACH_TOL of
    the nearest measured Phi (or on a curve not monotone in A): that point's A; beyond:
    not reached (no amplitude), with the measured range in the note."""
    from validation.study.calibration import REACH_TOL, plan_amplitude

    t = _table([0.1, 0.2, 0.3], [0.59, 0.57, 0.55])
    p = plan_amplitude(0.56, t)
    assert p.how == "interpolated" and p.amplitude == pytest.approx(0.25)
    p = plan_amplitude(0.55 - REACH_TOL / 2, t)
    assert p.how == "nearest" and p.amplitude == 0.3 and "0.5500" in p.note
    p = plan_amplitude(0.54, t)
    assert p.how == "not reached" and p.amplitude is None and "0.5500-0.5900" in p.note
    flat = _table([0.1, 0.25, 0.45], [0.5856, 0.5810, 0.5815])  # one sphere at a time
    p = plan_amplitude(0.58, flat)
    assert p.how == "nearest" and p.amplitude == 0.25
    p = plan_amplitude(0.583, flat)  # inside the range, but Phi(A) is not monotone
    assert p.how == "nearest" and "not monotone" in p.note
    assert plan_amplitude(0.56, flat).how == "not reached"
    off = _table([0.1, 0.2, 0.3], [0.59, 0.57, 0.55], steady=[False, False, True])
    assert plan_amplitude(0.56, off).how == "not reached"  # one steady point, 0.01 away
    assert plan_amplitude(0.551, off).how == "nearest"


def test_unreached_target_has_no_cell_and_is_reported(tmp_path):
    """A target the reading does not reach gets no chain and no cell (reported in
    study.md, not a failure); the reading is pooled over its other Phi."""
    import sim
    from validation.study import run_study
    from validation.study.calibration import plan_amplitude

    text = CALIBRATED.replace("[0.5, 0.05]", "[0.5, 0.3]")
    spec = load_spec(_write(tmp_path, text))
    src = spec.sources[0]
    table = sim.calibrate(
        150,
        src.calibrate.amplitudes,
        seed=0,
        cycles=40,
        lx=src.lx or sim.default_cell(150)[0],
        ly=src.ly or sim.default_cell(150)[1],
        params=src.restructure_params(),
        progress=False,
    )
    plans = {phi: plan_amplitude(phi, table) for phi in (0.56, 0.58)}
    assert plans[0.58].amplitude is None  # Phi ~ 0.53-0.55 at these amplitudes
    out = tmp_path / "study"
    res = run_study(spec, out, progress=False)
    assert not res.failures
    assert not (out / "cells" / "sim-cal__history__0.58.json").exists()
    assert not (out / "runs" / "sim-cal-phi0.58-seed1.h5").exists()
    md = (out / "study.md").read_text()
    assert "Φ 0.58: **not reached**" in md
    table_csv = pd.read_csv(out / "study.csv", dtype={"phi": str})
    got = set(table_csv["phi"])
    if plans[0.56].amplitude is None:
        assert got <= {"pooled"}
    else:
        assert got == {"0.56", "pooled"}
