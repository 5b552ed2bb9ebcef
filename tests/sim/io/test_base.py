"""Which spheres form the base of a packing from another code (`choose_base`)."""

from __future__ import annotations

import numpy as np
import pytest

import sim
from sim.io import FormatError, choose_base, read_frame, to_packing
from tests.sim.bridge_builders import write_lammps_dump


@pytest.fixture(scope="module")
def deposit_with_floor_spheres():
    """A sequential deposit on a rough base (base spheres type 2 in the dump) in which
    two mobile spheres fell through gaps of the base onto the floor."""
    p = sim.deposit(120, lx=5.0, ly=5.0, seed=5)
    on_floor = (~p.is_base) & (p.points[:, 2] - 0.5 <= 0.1)
    assert on_floor.sum() == 2  # the case the floor rule gets wrong
    return p, on_floor


def test_bottom_type_is_the_base(tmp_path, deposit_with_floor_spheres):
    p, on_floor = deposit_with_floor_spheres
    dump = tmp_path / "pour.dump"
    write_lammps_dump(dump, p, ids=np.arange(1, p.n + 1), frames=1)
    fr = read_frame(dump)
    choice = choose_base(fr)
    assert choice.rule == "types" and "type 2" in choice.detail
    assert np.array_equal(choice.mask, p.is_base) and choice.n_base == 16
    # the floor rule takes the two mobile spheres on the floor as base
    floor = choose_base(fr, base="floor")
    assert floor.rule == "floor" and floor.n_base == 18
    assert np.array_equal(floor.mask, p.is_base | on_floor)
    q, rep = to_packing(fr)  # the default is the type rule
    assert np.array_equal(q.is_base, p.is_base) and rep.n_mobile == 120
    opt = choose_base(fr, base_types=["2"])
    assert opt.rule == "option" and np.array_equal(opt.mask, p.is_base)
    assert choose_base(fr, base="none").rule == "none"


def test_no_bottom_type_falls_back_to_the_floor(tmp_path, deposit_with_floor_spheres):
    p, on_floor = deposit_with_floor_spheres
    dump = tmp_path / "pour.dump"
    write_lammps_dump(dump, p, ids=np.arange(1, p.n + 1), frames=1)
    text = dump.read_text().splitlines()
    head = next(k for k, ln in enumerate(text) if ln.startswith("ITEM: ATOMS"))
    # type 2 for the base and for the highest mobile sphere: no type lies at the bottom
    zcol = text[head].split().index("z") - 2
    top = max(range(head + 1, len(text)), key=lambda k: float(text[k].split()[zcol]))
    tok = text[top].split()
    tok[1] = "2"
    text[top] = " ".join(tok)
    dump.write_text("\n".join(text) + "\n")
    choice = choose_base(read_frame(dump))
    assert choice.rule == "floor" and choice.n_base == 18


def test_bad_base_options_are_refused(tmp_path, deposit_with_floor_spheres):
    p, _ = deposit_with_floor_spheres
    dump = tmp_path / "pour.dump"
    write_lammps_dump(dump, p, ids=np.arange(1, p.n + 1), frames=1)
    fr = read_frame(dump)
    with pytest.raises(ValueError, match="base_tol must be a finite length >= 0"):
        choose_base(fr, base_tol=-1)
    with pytest.raises(ValueError, match=r"base type\(s\) \[99\] absent from the file \(types "):
        choose_base(fr, base_types=[99])
    with pytest.raises(ValueError, match="are every sphere"):
        choose_base(fr, base_types=[1, 2])
    with pytest.raises(FormatError, match="no base column 'fixed'"):
        choose_base(fr, base_column="fixed")


def test_flag_columns(tmp_path):
    rows = ["id,x,y,z,radius,fixed"]
    pts = [(1.0, 1.0, 0.5, 1), (2.0, 1.0, 0.5, 1), (1.5, 1.9, 0.5, 1), (1.5, 1.3, 1.3, 0)]
    rows += [f"{10 + k},{x},{y},{z},0.5,{f}" for k, (x, y, z, f) in enumerate(pts)]
    csv = tmp_path / "yade.csv"
    csv.write_text("\n".join(rows) + "\n")
    fr = read_frame(csv)
    assert fr.info["base_column"] == "fixed"
    choice = choose_base(fr)
    assert choice.rule == "flag column" and choice.detail == "column 'fixed'"
    assert choice.mask.tolist() == [True, True, True, False]
    for name in ("is_base", "base", "frozen", "is_fixed", "FIXED"):
        csv.write_text("\n".join([rows[0].replace("fixed", name), *rows[1:]]) + "\n")
        assert choose_base(read_frame(csv)).mask.tolist() == [True, True, True, False]
    csv.write_text("\n".join([rows[0].replace("fixed", "wall"), *rows[1:]]) + "\n")
    assert choose_base(read_frame(csv)).rule == "floor"  # unknown name: a property
    got = choose_base(read_frame(csv, base_column="wall"))
    assert got.rule == "flag column" and got.mask.tolist() == [True, True, True, False]
    assert choose_base(read_frame(csv), base_column="Wall").mask.sum() == 3
    csv.write_text("\n".join([*rows[:3], rows[3].replace(",1", ",2"), rows[4]]) + "\n")
    with pytest.raises(FormatError, match=r"yade\.csv:4: base flag 'fixed' must be 0 or 1"):
        read_frame(csv)


def test_lammps_flag_property(tmp_path):
    """A dump with a per-atom flag (``i_fixed`` from ``fix property/atom``)."""
    lines = ["ITEM: TIMESTEP", "0", "ITEM: NUMBER OF ATOMS", "3", "ITEM: BOX BOUNDS pp pp ff"]
    lines += ["0 5", "0 5", "0 5", "ITEM: ATOMS id type x y z radius i_fixed"]
    lines += ["1 1 1 1 0.5 0.5 1", "2 1 2 1 0.5 0.5 0", "3 1 1.5 1.8 0.5 0.5 1"]
    dump = tmp_path / "f.dump"
    dump.write_text("\n".join(lines) + "\n")
    choice = choose_base(read_frame(dump))
    assert choice.rule == "flag column" and choice.mask.tolist() == [True, False, True]
