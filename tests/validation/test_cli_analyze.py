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
    assert main([*argv, "--force", "--force-column", "nope"]) == 2
    assert main(["analyze", str(dump), "--force-column", "fn", "--out", str(out)]) == 2
