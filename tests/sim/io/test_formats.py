"""Readers and writers for packings from other codes."""

from __future__ import annotations

import numpy as np
import pytest

from sim import FormatError, Packing, find_bridges, read_contacts, read_frame, to_packing
from sim.io import detect_format, read_packing, write_extxyz, write_gsd
from tests.sim.bridge_builders import (
    as_packing,
    loop_bridge,
    rotation_y,
    write_lammps_dump,
    write_local_dump,
    zigzag_bridge,
)


@pytest.fixture
def bridge_packing():
    pts, sup, base = zigzag_bridge(6)
    pts = (pts - pts.mean(axis=0)) @ rotation_y(0.3).T + [0.0, 0.0, 3.0]
    pts[:, 2] -= pts[6:, 2].min() - 0.5  # lowest base sphere on the floor z = 0
    return as_packing(pts, sup, base, box=(12.0, 9.0, 8.0), shift=(-1.0, 0.5, 0.0))


def _props(p: Packing) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(5)
    lab = find_bridges(p).labels
    return {
        "bridge_id": lab,
        "flag": p.is_base.copy(),
        "w": rng.random(p.n),
        "v3": rng.random((p.n, 3)),
    }


@pytest.mark.parametrize("writer,ext", [(write_gsd, "gsd"), (write_extxyz, "xyz")])
def test_round_trip_is_exact(tmp_path, bridge_packing, writer, ext):
    p = bridge_packing
    path = tmp_path / f"p.{ext}"
    props = _props(p)
    writer(p, path, properties=props)
    fr = read_frame(path)
    q, report = to_packing(fr)
    assert report is None  # stored triplets used
    assert q.equals(p)
    for name, val in props.items():
        got = fr.properties[name]
        np.testing.assert_array_equal(got.astype(val.dtype), val)
    with pytest.raises(FileExistsError):
        writer(p, path)
    writer(p, path, overwrite=True)
    # re-inferred triplets from the written positions give the same bridges
    q2, rep = to_packing(read_frame(path), infer=True)
    assert rep.n_no_triplet == 0
    np.testing.assert_array_equal(np.sort(q2.supports, 1), np.sort(p.supports, 1))


def test_writer_rejects_bad_properties(tmp_path, bridge_packing):
    with pytest.raises(ValueError, match="shape"):
        write_gsd(bridge_packing, tmp_path / "a.gsd", properties={"x": np.zeros(3)})
    with pytest.raises(ValueError, match="reserved"):
        write_extxyz(bridge_packing, tmp_path / "a.xyz", properties={"pos": np.zeros(14)})
    with pytest.raises(ValueError, match="identifier"):
        write_extxyz(bridge_packing, tmp_path / "a.xyz", properties={"a b": np.zeros(14)})
    assert not (tmp_path / "a.gsd").exists() and not (tmp_path / "a.xyz").exists()


@pytest.mark.parametrize("scaled", [False, True])
def test_lammps_dump_with_contacts_gives_same_bridges(tmp_path, bridge_packing, scaled):
    p = bridge_packing
    ids = 101 + 3 * np.arange(p.n)
    dump = tmp_path / "packing.dump"
    write_lammps_dump(dump, p, ids=ids, scaled=scaled)
    import sim

    pairs = sim.contacts(p, tol=1e-9)
    cfile = tmp_path / "contacts.dump"
    write_local_dump(cfile, ids[pairs])
    fr = read_frame(dump)
    assert fr.info["frames"] == 2 and detect_format(dump) == "lammps-dump"
    np.testing.assert_array_equal(fr.ids, ids)
    np.testing.assert_allclose(fr.points, p.points, atol=1e-12)
    got = read_contacts(cfile, ids=fr.ids)  # detects columns 2, 3 (not the index, not the force)
    np.testing.assert_array_equal(got, pairs)
    q, rep = to_packing(fr, contact_pairs=got, base_types=[2])
    assert rep.n_no_triplet == 0 and rep.n_contacts == len(pairs)
    a, b = find_bridges(p), find_bridges(q)
    cols = ["n", "n_base", "linear", "path_like", "theta", "base_extension", "end_to_end"]
    np.testing.assert_allclose(
        a.table[cols].to_numpy(float), b.table[cols].to_numpy(float), atol=1e-9
    )
    np.testing.assert_array_equal(a.members(0), b.members(0))
    # explicit columns, by position and by name
    np.testing.assert_array_equal(read_contacts(cfile, ids=fr.ids, columns=[2, 3]), pairs)
    np.testing.assert_array_equal(
        read_contacts(cfile, ids=fr.ids, columns=["c_cont[1]", "c_cont[2]"]), pairs
    )


def test_plain_contact_table_and_csv(tmp_path, bridge_packing):
    p = bridge_packing
    csv = tmp_path / "p.csv"
    rows = ["# box: 12.0 9.0 8.0", "id,x,y,z,diameter,is_base"]
    for i in range(p.n):
        x, y, z = (float(v) for v in p.points[i] * 2.0)  # lengths in half diameters: d = 2
        rows.append(f"{i},{x!r},{y!r},{z!r},2.0,{int(p.is_base[i])}")
    csv.write_text("\n".join(rows) + "\n")
    fr = read_frame(csv)
    assert fr.length_unit == 2.0
    np.testing.assert_allclose(fr.points, p.points, atol=1e-12)
    np.testing.assert_allclose(fr.box[:2], np.array([12.0, 9.0]) / 2.0)
    table = tmp_path / "c.txt"
    import sim

    pairs = sim.contacts(p, tol=1e-9)
    table.write_text("patom1 patom2\n" + "\n".join(f"{a} {b}" for a, b in pairs) + "\n")
    got = read_contacts(table, ids=fr.ids)
    np.testing.assert_array_equal(got, pairs)


def test_nonperiodic_x_keeps_bridges(tmp_path):
    pts, sup, base = loop_bridge(4)
    p = as_packing(pts, sup, base, box=(10.0, 10.0, 5.0), shift=(5.0, 5.0, 0.0))
    dump = tmp_path / "a.dump"
    write_lammps_dump(dump, p, ids=np.arange(1, p.n + 1), frames=1, box_flags="ff ff ff")
    fr = read_frame(dump)
    assert fr.periodic == (False, False)
    span = fr.points[:, 0].max() - fr.points[:, 0].min()
    assert fr.box[0] >= 2 * span  # the minimum image never wraps
    q, rep = to_packing(fr)  # no base flag in a dump: the spheres on the floor
    assert np.array_equal(q.is_base, p.is_base)
    t = find_bridges(q).table
    assert len(t) == 1 and t.n[0] == 4 and not t.linear[0]


def test_errors_name_the_problem(tmp_path, bridge_packing):
    p = bridge_packing
    ids = np.arange(1, p.n + 1)
    good = tmp_path / "good.dump"
    write_lammps_dump(good, p, ids=ids, frames=1)
    lines = good.read_text().splitlines()
    # truncated: the last two atom lines are missing
    trunc = tmp_path / "trunc.dump"
    trunc.write_text("\n".join(lines[:-2]) + "\n")
    with pytest.raises(FormatError, match=r"trunc\.dump:\d+: truncated file.*says 14, found 12"):
        read_frame(trunc)
    # missing z column
    miss = tmp_path / "miss.dump"
    write_lammps_dump(miss, p, ids=ids, frames=1, drop_col="z")
    with pytest.raises(FormatError, match=r"miss\.dump:9: missing column 'z'"):
        read_frame(miss)
    # non-numeric value
    bad = list(lines)
    bad[11] = bad[11].replace(bad[11].split()[2], "1.2.3", 1)
    badf = tmp_path / "bad.dump"
    badf.write_text("\n".join(bad) + "\n")
    with pytest.raises(
        FormatError, match=r"bad\.dump:12: non-numeric value '1\.2\.3' in column 'x'"
    ):
        read_frame(badf)
    # overlapping spheres: move sphere id 3 onto sphere id 4
    pts = np.array(p.points)
    pts[2] = pts[3] + [0.3, 0.0, 0.0]
    ov = tmp_path / "ov.dump"
    write_lammps_dump(ov, p.replace(points=pts), ids=ids, frames=1)
    with pytest.raises(
        FormatError, match=r"particles 3 and 4 \(file ids, lines \d+ and \d+\) overlap by 0\.7"
    ):
        to_packing(read_frame(ov))
    to_packing(read_frame(ov), overlap_tol=0.8)  # tolerated when asked
    # a frame that does not exist
    with pytest.raises(FormatError, match="frame 5 requested, the file has 1"):
        read_frame(good, frame=5)
    # contacts naming an unknown atom
    cf = tmp_path / "c.dump"
    write_local_dump(cf, [(1, 2), (3, 999)])
    with pytest.raises(FormatError, match=r"c\.dump:11: contact \[3, 999\] names a particle id"):
        read_contacts(cf, ids=ids)
    # truncated extended XYZ and CSV problems
    xyz = tmp_path / "a.xyz"
    write_extxyz(p, xyz)
    xl = xyz.read_text().splitlines()
    (tmp_path / "t.xyz").write_text("\n".join(xl[:-3]) + "\n")
    with pytest.raises(
        FormatError, match=r"t\.xyz:\d+: truncated file.*declares 14 atoms, found 11"
    ):
        read_frame(tmp_path / "t.xyz")
    (tmp_path / "c.csv").write_text("x,y,radius\n1,2,0.5\n")
    with pytest.raises(FormatError, match=r"c\.csv:1: missing column 'z'"):
        read_frame(tmp_path / "c.csv")
    (tmp_path / "d.csv").write_text("x,y,z\n1,2,3\n1,2\n")
    with pytest.raises(FormatError, match=r"d\.csv:3: expected 3 values"):
        read_frame(tmp_path / "d.csv")
    with pytest.raises(FormatError, match="cannot tell the format"):
        read_frame(tmp_path / "x.unknown")
    with pytest.raises(FileNotFoundError):
        read_frame(tmp_path / "absent.dump")


def test_read_packing_convenience(tmp_path, bridge_packing):
    p = bridge_packing
    ids = np.arange(1, p.n + 1)
    dump = tmp_path / "a.dump"
    write_lammps_dump(dump, p, ids=ids, frames=1)
    q = read_packing(dump, base_types=[2])
    assert np.array_equal(np.sort(q.supports, 1), np.sort(p.supports, 1))


def test_foreign_gsd_and_extxyz(tmp_path):
    """Files from other codes: a HOOMD GSD (centred box, float32, a type named 'base')
    and an ASE-style extended XYZ (no radius column)."""
    import gsd.hoomd

    pts, sup, base = loop_bridge(4)
    p = as_packing(pts, sup, base, box=(10.0, 10.0, 5.0), shift=(5.0, 5.0, 0.0))
    f = gsd.hoomd.Frame()
    f.configuration.box = [10.0, 10.0, 20.0, 0, 0, 0]
    f.particles.N = p.n
    f.particles.types = ["grain", "base"]
    f.particles.typeid = p.is_base.astype(np.uint32)
    f.particles.position = (p.points - [5.0, 5.0, 0.0]).astype(np.float32)
    f.particles.diameter = np.ones(p.n, np.float32)
    with gsd.hoomd.open(tmp_path / "h.gsd", "w") as t:
        t.append(f)
    fr = read_frame(tmp_path / "h.gsd")
    np.testing.assert_allclose(fr.points, p.points, atol=1e-5)  # float32 positions
    assert np.array_equal(fr.is_base, p.is_base) and fr.supports is None
    q, rep = to_packing(fr, contact_tol=1e-5)
    assert rep.n_no_triplet == 0
    t = find_bridges(q).table
    assert len(t) == 1 and t.n[0] == 4 and t.n_mutual[0] == 4
    lines = [str(p.n), 'Lattice="10 0 0 0 10 0 0 0 5" Properties=species:S:1:pos:R:3 pbc="T T F"']
    for i in range(p.n):
        lines.append("Si " + " ".join(repr(float(v)) for v in p.points[i]))
    (tmp_path / "a.xyz").write_text("\n".join(lines) + "\n")
    fr2 = read_frame(tmp_path / "a.xyz")
    assert fr2.periodic == (True, True) and np.all(fr2.diameters == 1.0)
    q2, rep2 = to_packing(fr2)  # base: the spheres on the floor
    assert np.array_equal(q2.is_base, p.is_base) and rep2.n_no_triplet == 0
    assert find_bridges(q2).table.n.tolist() == [4]
