"""Contact lists with normal forces (`read_contact_forces`, `read_contact_list`)."""

from __future__ import annotations

import numpy as np
import pytest

import sim
from sim import FormatError, read_contact_forces, read_contacts
from sim.io import FORCE_NAMES, read_contact_list


def _local_dump(path, rows, names):
    out = ["ITEM: TIMESTEP", "0", "ITEM: NUMBER OF ENTRIES", str(len(rows))]
    out += ["ITEM: BOX BOUNDS pp pp ff", "0 1", "0 1", "0 1"]
    out += ["ITEM: ENTRIES " + " ".join(names)]
    out += [" ".join(str(v) for v in r) for r in rows]
    path.write_text("\n".join(out) + "\n")


IDS = np.array([10, 20, 30, 40])


def test_force_column_by_name_position_and_detection(tmp_path):
    rows = [(1, 30, 10, 2.5, 0.1), (2, 10, 20, 1.0, 0.2), (3, 40, 30, 0.25, 0.3)]
    f = tmp_path / "pl.dump"
    _local_dump(f, rows, ["index", "c_pl[1]", "c_pl[2]", "c_pl[3]", "c_pl[4]"])
    pairs, forces = read_contact_forces(f, ids=IDS, force_column="c_pl[3]")
    np.testing.assert_array_equal(pairs, [[0, 1], [0, 2], [2, 3]])
    np.testing.assert_array_equal(forces, [1.0, 2.5, 0.25])  # each force with its pair
    np.testing.assert_array_equal(pairs, read_contacts(f, ids=IDS))
    p2, f2 = read_contact_forces(f, ids=IDS, force_column=5)  # 1-based position
    np.testing.assert_array_equal(p2, pairs)
    np.testing.assert_array_equal(f2, [0.2, 0.1, 0.3])
    with pytest.raises(FormatError, match=r"pl\.dump: no force column among index c_pl\[1\]"):
        read_contact_forces(f, ids=IDS)
    with pytest.raises(FormatError, match="no force column 'fx'"):
        read_contact_forces(f, ids=IDS, force_column="fx")
    with pytest.raises(FormatError, match="force column 9 out of range 1..5"):
        read_contact_forces(f, ids=IDS, force_column=9)
    with pytest.raises(FormatError, match="is one of the id columns"):
        read_contact_forces(f, ids=IDS, force_column=2)
    assert read_contact_list(f, ids=IDS)[1] is None  # nothing detectable: no forces
    for name in FORCE_NAMES:
        g = tmp_path / f"{name}.csv"
        g.write_text(f"id1,id2,{name.upper()}\n10,20,3.0\n30,20,4.0\n")
        pairs, forces = read_contact_forces(g, ids=IDS)
        np.testing.assert_array_equal(pairs, [[0, 1], [1, 2]])
        np.testing.assert_array_equal(forces, [3.0, 4.0])
        np.testing.assert_array_equal(read_contact_list(g, ids=IDS)[1], [3.0, 4.0])


def test_duplicates_and_bad_forces_name_the_line(tmp_path):
    g = tmp_path / "c.csv"
    g.write_text("# yade contacts\nid1,id2,fn\n10,20,3.0\n\n20,10,3.0\n30,40,nan\n")
    with pytest.raises(FormatError, match=r"c\.csv:6: force nan in column 'fn' is not finite"):
        read_contact_forces(g, ids=IDS)
    g.write_text("id1,id2,fn\n10,20,3.0\n20,10,3.0\n30,40,1.0\n")
    pairs, forces = read_contact_forces(g, ids=IDS)  # the same contact twice, same force
    np.testing.assert_array_equal(pairs, [[0, 1], [2, 3]])
    np.testing.assert_array_equal(forces, [3.0, 1.0])
    g.write_text("id1,id2,fn\n10,20,3.0\n# comment\n20,10,3.5\n")
    with pytest.raises(FormatError, match=r"c\.csv:4: contact \[10, 20\] \(file ids\).*line 2"):
        read_contact_forces(g, ids=IDS)
    g.write_text("id1,id2,fn\n10,20,3.0\n\n# comment\n10,99,1.0\n")
    with pytest.raises(FormatError, match=r"c\.csv:5: contact \[10, 99\] names a particle id"):
        read_contact_forces(g, ids=IDS)


def test_forces_reach_infer_supports(monkeypatch):
    """`to_packing` passes contact_forces (and the random rule's seed) on, and only
    when given, so a triplet rule that does not use them sees the same call as before."""
    import sim.io.convert as convert

    seen = {}

    def spy(pk, **kw):
        seen.clear()
        seen.update(kw)
        return pk, None

    monkeypatch.setattr(convert, "infer_supports", spy)
    pts = np.array([[1.0, 1.0, 0.5], [2.0, 1.0, 0.5], [1.5, 1.5, 1.2]])
    fr = sim.ExternalFrame(
        path="mem",
        points=pts,
        box=np.array([5.0, 5.0, 5.0, 0, 0, 0]),
        diameters=np.ones(3),
        ids=np.arange(3),
    )
    pairs = np.array([[0, 2], [1, 2]])
    convert.to_packing(fr, contact_pairs=pairs)
    assert "contact_forces" not in seen and "seed" not in seen
    convert.to_packing(fr, contact_pairs=pairs, contact_forces=[1.0, 2.0])
    np.testing.assert_array_equal(seen["contact_forces"], [1.0, 2.0])
    convert.to_packing(fr, rule="random", seed=7)
    assert seen["seed"] == 7 and seen["rule"] == "random"
    with pytest.raises(ValueError, match=r"contact_forces must have shape \(2,\)"):
        convert.to_packing(fr, contact_pairs=pairs, contact_forces=[1.0])
    with pytest.raises(ValueError, match="contact_forces needs contact_pairs"):
        convert.to_packing(fr, contact_forces=[1.0])


def test_read_packing_reads_forces(tmp_path, monkeypatch):
    import sim.io.convert as convert

    seen = {}

    def spy(pk, **kw):
        seen.clear()
        seen.update(kw)
        return pk, None

    monkeypatch.setattr(convert, "infer_supports", spy)
    csv = tmp_path / "p.csv"
    csv.write_text("id,x,y,z\n10,1,1,0.5\n20,2,1,0.5\n30,1.5,1.5,1.2\n")
    c = tmp_path / "c.csv"
    c.write_text("id1,id2,fn,w\n10,30,2.0,7\n20,30,3.0,8\n")
    convert.read_packing(csv, contacts_path=c, box=[5, 5])  # fn detected
    np.testing.assert_array_equal(seen["contact_forces"], [2.0, 3.0])
    convert.read_packing(csv, contacts_path=c, box=[5, 5], force_column="w")
    np.testing.assert_array_equal(seen["contact_forces"], [7.0, 8.0])
    with pytest.raises(ValueError, match="force_column needs contacts_path"):
        convert.read_packing(csv, force_column="fn")


def test_former_module_path_still_works():
    import sim.io.formats as formats

    for name in (
        "detect_format",
        "read_frame",
        "read_gsd",
        "read_extxyz",
        "read_csv",
        "read_lammps_dump",
        "read_contacts",
        "read_contact_forces",
        "to_packing",
        "read_packing",
        "write_gsd",
        "write_extxyz",
        "FormatError",
        "ExternalFrame",
    ):
        assert getattr(formats, name) is getattr(sim.io, name)
