"""`bridgestat analyze` on packings from other codes and on stored runs."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

import sim
from tests.sim.bridge_builders import (
    as_packing,
    loop_bridge,
    write_lammps_dump,
    write_local_dump,
    zigzag_bridge,
)
from validation.cli import main


def _two_bridges():
    """A linear bridge (n = 4) and a loop (n = 3) side by side, base spheres on the floor."""
    p1, s1, b1 = zigzag_bridge(4)
    p2, s2, b2 = loop_bridge(3)
    off = len(p1)
    s2 = np.where(s2 >= 0, s2 + off, s2)
    pts = np.vstack([p1, p2 + [8.0, 0.0, 0.0]])
    return as_packing(
        pts, np.vstack([s1, s2]), np.concatenate([b1, b2]), box=(16.0, 8.0, 6.0), shift=(2, 3, 0)
    )


def test_analyze_lammps_dump_with_contacts(tmp_path, capsys):
    p = _two_bridges()
    ids = 1 + np.arange(p.n)
    dump = tmp_path / "pour.dump"
    write_lammps_dump(dump, p, ids=ids, frames=2)
    cfile = tmp_path / "contacts.local"
    write_local_dump(cfile, ids[sim.contacts(p, tol=1e-9)])
    out = tmp_path / "res"
    argv = ["analyze", str(dump), "--contacts", str(cfile), "--out", str(out)]
    assert main(argv) == 0
    t = pd.read_csv(out / "bridges.csv")
    summ = json.loads((out / "summary.json").read_text())
    assert sorted(t.n.tolist()) == [3, 4]
    assert t.set_index("n").loc[4, "linear"] and not t.set_index("n").loc[3, "linear"]
    for key in ("n_spheres", "n_bridges", "fraction_in_bridges", "linear_fraction", "Z"):
        assert key in summ
    assert summ["n_spheres"] == p.n and summ["n_bridges"] == 2
    assert summ["fraction_in_bridges"] == 1.0 and summ["linear_fraction"] == 0.5
    assert summ["n_without_triplet"] == 0 and summ["triplets"] == "inferred"
    # Z over all mobile spheres (no bulk slab): contacts per bridge sphere, 3 each
    assert summ["Z"] == pytest.approx(3.0)
    before = (out / "summary.json").read_text()
    assert main(argv) == 2
    assert "--force" in capsys.readouterr().err
    assert (out / "summary.json").read_text() == before
    assert main([*argv, "--force", "--contact-columns", "2,3", "--format", "lammps-dump"]) == 0


def test_analyze_csv_and_errors(tmp_path, capsys):
    p = _two_bridges()
    csv = tmp_path / "p.csv"
    rows = ["# box: 16 8 6", "x,y,z,radius"]
    rows += [",".join(repr(float(v)) for v in (*p.points[i], 0.5)) for i in range(p.n)]
    csv.write_text("\n".join(rows) + "\n")
    assert main(["analyze", str(csv), "--contact-tol", "1e-9", "--out", str(tmp_path / "o")]) == 0
    summ = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summ["n_bridges"] == 2 and summ["source"]["format"] == "csv"
    trunc = tmp_path / "t.dump"
    write_lammps_dump(trunc, p, ids=1 + np.arange(p.n), frames=1)
    trunc.write_text("\n".join(trunc.read_text().splitlines()[:-1]) + "\n")
    assert main(["analyze", str(trunc), "--out", str(tmp_path / "o2")]) == 2
    assert "truncated" in capsys.readouterr().err
    assert not (tmp_path / "o2").exists()


def test_analyze_stored_run(tmp_path):
    from sim.chains.store import RunWriter

    p = _two_bridges()
    q = p.replace(stable=np.where(np.arange(p.n) == 1, False, p.stable))  # breaks the chain
    path = tmp_path / "run.h5"
    obs = {"phi": 0.57, "Z": 4.6, "n_unstable": 0, "wall_s": 0.1}
    w = RunWriter.create(
        path, settings={"seed": 3, "n": p.n}, params={}, initial=p, observables=obs, commit={}
    )
    w.append_cycle(1, p, obs, store=True, commit={})
    w.append_cycle(2, q, obs, store=True, commit={})
    w.close()
    out = tmp_path / "res"
    assert main(["analyze", str(path), "--out", str(out)]) == 0
    t = pd.read_csv(out / "bridges.csv")
    summ = json.loads((out / "summary.json").read_text())
    assert summ["n_configs"] == 2 and len(summ["per_config"]) == 2
    assert t.groupby("config").size().to_dict() == {0: 2, 1: 2}
    assert sorted(t[t.config == 1].n.tolist()) == [2, 3]  # sphere 1 of the chain unstable
    assert summ["per_config"][1]["n_unstable"] == 1
    assert summ["n_bridges"] == 4 and summ["per_config"][0]["phi_stored"] == 0.57
    # --infer re-derives the triplets from the stored positions
    out2 = tmp_path / "res2"
    assert main(["analyze", str(path), "--infer", "--out", str(out2)]) == 0
    s2 = json.loads((out2 / "summary.json").read_text())
    assert s2["per_config"][0]["triplets"] == "inferred"
    assert s2["per_config"][0]["n_bridges"] == 2


def test_analyze_reads_contact_forces_and_rule_seed(tmp_path, monkeypatch):
    """--force-column (or a detectable header) reads the contact forces and hands them to
    the triplet inference; --rule-seed reaches it only for the random rule."""
    import sim.io.convert as convert

    real = convert.infer_supports
    seen: dict = {}

    def spy(pk, **kw):
        seen.clear()
        seen.update(kw)
        kw.pop("contact_forces", None)
        kw.pop("seed", None)
        return real(pk, **kw)

    monkeypatch.setattr(convert, "infer_supports", spy)
    p = _two_bridges()
    ids = 1 + np.arange(p.n)
    dump = tmp_path / "pour.dump"
    write_lammps_dump(dump, p, ids=ids, frames=1)
    pairs = sim.contacts(p, tol=1e-9)
    cfile = tmp_path / "contacts.local"
    write_local_dump(cfile, ids[pairs])  # forces 0.5 + k in column c_cont[3]
    out = tmp_path / "res"
    argv = ["analyze", str(dump), "--contacts", str(cfile), "--out", str(out)]
    assert main(argv) == 0
    assert "contact_forces" not in seen  # no force column detectable in this header
    assert main([*argv, "--force", "--force-column", "c_cont[3]"]) == 0
    np.testing.assert_array_equal(seen["contact_forces"], 0.5 + np.arange(len(pairs)))
    summ = json.loads((out / "summary.json").read_text())
    assert summ["source"]["contact_forces"] is True and summ["n_bridges"] == 2
    table = tmp_path / "c.csv"
    rows = [f"{ids[a]},{ids[b]},{2.0 + k}" for k, (a, b) in enumerate(pairs)]
    table.write_text("id1,id2,fn\n" + "\n".join(rows) + "\n")
    argv2 = ["analyze", str(dump), "--contacts", str(table), "--out", str(out), "--force"]
    assert main(argv2) == 0
    np.testing.assert_array_equal(seen["contact_forces"], 2.0 + np.arange(len(pairs)))
    assert "seed" not in seen
    from sim.bridges.triplets import TRIPLET_RULES

    if "random" in TRIPLET_RULES:
        assert main([*argv, "--force", "--rule", "random", "--rule-seed", "5"]) == 0
        assert seen["seed"] == 5 and seen["rule"] == "random"
    assert main([*argv, "--force", "--force-column", "nope"]) == 2
    assert main(["analyze", str(dump), "--force-column", "fn", "--out", str(out)]) == 2


def _yade_files(tmp_path, p, *, contacts_box=None):
    """Yade-style CSV (metres, `fixed` = 1 for the base) and a contact table with forces."""
    ids = 500 + np.arange(p.n)
    pts = p.wrapped_points() * 1e-3  # d = 1 mm
    rows = ["id,x,y,z,radius,fixed"] + [
        f"{ids[i]},{float(pts[i, 0])!r},{float(pts[i, 1])!r},{float(pts[i, 2])!r},0.0005,"
        f"{int(p.is_base[i])}"
        for i in range(p.n)
    ]
    spheres = tmp_path / "spheres.csv"
    spheres.write_text("\n".join(rows) + "\n")
    pairs = sim.contacts(p, tol=1e-6)
    head = [] if contacts_box is None else [contacts_box]
    crow = [f"{ids[a]},{ids[b]},{0.1 + 0.001 * k:.4f}" for k, (a, b) in enumerate(pairs)]
    contacts = tmp_path / "contacts.csv"
    contacts.write_text("\n".join([*head, "id1,id2,force_x", *crow]) + "\n")
    return spheres, contacts


@pytest.fixture(scope="module")
def restructured():
    p = sim.deposit(200, lx=6.0, ly=6.0, seed=21)
    return sim.restructure(p, seed=22)


def test_analyze_yade_csv(tmp_path, capsys, restructured):
    p = restructured
    truth = sim.find_bridges(p).summary()["fraction_in_bridges"]
    spheres, contacts = _yade_files(tmp_path, p)
    out = tmp_path / "res"
    argv = ["analyze", str(spheres), "--contacts", str(contacts), "--out", str(out)]
    assert main(argv) == 2  # periodic contacts, but no box: refused, not 363 spheres lost
    err = capsys.readouterr().err
    assert "pass its box (--box" in err and "Lx ~ 0.006" in err and "Traceback" not in err
    assert not out.exists()
    assert main([*argv, "--box", "0.006,0.006"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["base_rule"] == "flag column" and s["base_detail"] == "column 'fixed'"
    assert s["n_base"] == int(p.is_base.sum()) and s["source"]["box_from"] == "option"
    assert s["contacts_from"] == str(contacts) and s["n_without_triplet"] <= 2
    assert abs(s["fraction_in_bridges"] - truth) < 0.05  # inferred against recorded
    heights = s["support_heights"]
    assert 0 < heights["fraction_above_half_d"] < heights["fraction_above_centre"] < 0.5
    # the box from a comment of the contact file
    spheres, contacts = _yade_files(tmp_path, p, contacts_box="# Lx=0.006 Ly=0.006")
    assert main([*argv, "--force"]) == 0
    s2 = json.loads((out / "summary.json").read_text())
    assert s2["source"]["box_from"] == f"{contacts}:1"
    assert s2["fraction_in_bridges"] == s["fraction_in_bridges"]
    # distances instead of a contact file
    assert (
        main(
            [
                "analyze",
                str(spheres),
                "--box",
                "0.006,0.006",
                "--out",
                str(out),
                "--force",
                "--contact-tol",
                "1e-5",
            ]
        )
        == 0
    )
    s3 = json.loads((out / "summary.json").read_text())
    assert s3["contacts_from"] == "distances (tol=1e-05)"


def test_analyze_dump_with_base_type(tmp_path):
    p = sim.deposit(120, lx=5.0, ly=5.0, seed=5)
    assert ((~p.is_base) & (p.points[:, 2] < 0.6)).sum() == 2  # mobile spheres in gaps
    dump = tmp_path / "pour.dump"
    write_lammps_dump(dump, p, ids=1 + np.arange(p.n), frames=1)
    out = tmp_path / "res"
    assert main(["analyze", str(dump), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["base_rule"] == "types" and s["n_base"] == 16 and s["n_mobile"] == 120
    assert main(["analyze", str(dump), "--out", str(out), "--force", "--base", "floor"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["base_rule"] == "floor" and s["n_base"] == 18


@pytest.mark.parametrize(
    "extra,message",
    [
        (["--base-tol", "-1"], "base_tol must be a finite"),
        (["--base-types", "99"], r"base type(s) [99] absent from the file (types present: 1, 2)"),
        (["--base-types", "1,2"], "are every sphere"),
        (["--base-column", "fixed"], "no base column 'fixed'"),
        (["--contact-tol", "nan"], "contact_tol must be a finite number"),
        (["--base-types", "2", "--base-column", "x"], "exclusive"),
    ],
)
def test_analyze_refuses_bad_base_options(tmp_path, capsys, extra, message):
    p = _two_bridges()
    dump = tmp_path / "pour.dump"
    write_lammps_dump(dump, p, ids=1 + np.arange(p.n), frames=1)
    out = tmp_path / "res"
    assert main(["analyze", str(dump), "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not out.exists()


def test_analyze_checks_outputs_before_work(tmp_path, capsys, monkeypatch):
    import sim.io

    real = sim.io.analyze_file
    p = _two_bridges()
    dump = tmp_path / "pour.dump"
    write_lammps_dump(dump, p, ids=1 + np.arange(p.n), frames=1)
    afile = tmp_path / "a_file"
    afile.write_text("x")

    def never(*a, **k):  # the analysis must not start
        raise AssertionError("analysis ran before the output check")

    monkeypatch.setattr(sim.io, "analyze_file", never)
    (tmp_path / "res").mkdir()
    (tmp_path / "res" / "summary.json").mkdir()
    cases = [
        ("/proc/x", "cannot write in /proc"),
        (str(afile), "is a file, not a folder"),
        (str(afile / "res"), "is a file, not a folder"),
        (str(tmp_path / "res"), "summary.json is a folder, not a file"),
    ]
    for out, message in cases:
        assert main(["analyze", str(dump), "--out", out]) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err, (out, err)
    # missing folders are created, but only once the work is done
    monkeypatch.setattr(sim.io, "analyze_file", real)
    nested = tmp_path / "new" / "deeper"
    trunc = tmp_path / "t.dump"
    trunc.write_text("\n".join(dump.read_text().splitlines()[:-1]) + "\n")
    assert main(["analyze", str(trunc), "--out", str(nested)]) == 2
    assert "truncated" in capsys.readouterr().err
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a_file", "pour.dump", "res", "t.dump"]
    assert main(["analyze", str(dump), "--out", str(nested)]) == 0
    assert (nested / "summary.json").exists()


def test_analyze_frame_takes_the_contacts_of_the_same_timestep(tmp_path, capsys):
    """`--frame K` of a multi-frame particle dump reads the contact frame of the same
    TIMESTEP from a multi-frame local dump (not its last frame), and a multi-frame
    contact file without that timestep is a named error."""
    p = _two_bridges()
    ids = 1 + np.arange(p.n)
    dump = tmp_path / "pour.dump"
    write_lammps_dump(dump, p, ids=ids, frames=2)  # timesteps 0 and 1000
    pairs = ids[sim.contacts(p, tol=1e-9)]
    one = tmp_path / "one.local"
    write_local_dump(one, pairs)
    frame0 = one.read_text().replace("ITEM: TIMESTEP\n1000\n", "ITEM: TIMESTEP\n0\n", 1)
    # timestep 0: the true contacts; timestep 1000: the first six pairs missing
    late = tmp_path / "late.local"
    write_local_dump(late, pairs[6:])
    both = tmp_path / "both.local"
    both.write_text(frame0 + late.read_text())
    out0 = tmp_path / "r0"
    argv = ["analyze", str(dump), "--contacts", str(both), "--frame", "0", "--out", str(out0)]
    assert main(argv) == 0
    assert json.loads((out0 / "summary.json").read_text())["n_bridges"] == 2
    out1 = tmp_path / "r1"
    assert main([*argv[:4], "--frame", "1", "--out", str(out1)]) == 0
    assert json.loads((out1 / "summary.json").read_text())["n_bridges"] != 2
    other = tmp_path / "other.local"
    other.write_text(
        frame0.replace("ITEM: TIMESTEP\n0\n", "ITEM: TIMESTEP\n7\n")
        + frame0.replace("ITEM: TIMESTEP\n0\n", "ITEM: TIMESTEP\n8\n")
    )
    out2 = tmp_path / "r2"
    assert (
        main(["analyze", str(dump), "--contacts", str(other), "--frame", "0", "--out", str(out2)])
        == 2
    )
    assert "no frame at timestep 0" in capsys.readouterr().err and not out2.exists()
