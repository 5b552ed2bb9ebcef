"""Contact lists must belong to the frame: crossings of an unstated periodic boundary."""

from __future__ import annotations

import numpy as np
import pytest

import sim
from sim.io import FormatError, read_contacts, read_frame, to_packing


@pytest.fixture(scope="module")
def periodic_packing():
    p = sim.deposit(150, lx=6.0, ly=5.0, seed=7)
    return sim.restructure(p, seed=8)


def _write(tmp_path, p, *, box_comment=None):
    ids = 100 + np.arange(p.n)
    pts = p.wrapped_points()
    rows = [] if box_comment is None else [box_comment]
    rows += ["id,x,y,z,radius,fixed"]
    rows += [
        f"{ids[i]},{float(pts[i, 0])!r},{float(pts[i, 1])!r},{float(pts[i, 2])!r},0.5,"
        f"{int(p.is_base[i])}"
        for i in range(p.n)
    ]
    csv = tmp_path / "spheres.csv"
    csv.write_text("\n".join(rows) + "\n")
    pairs = sim.contacts(p, tol=1e-6)
    ctab = tmp_path / "contacts.csv"
    ctab.write_text("id1,id2\n" + "\n".join(f"{ids[a]},{ids[b]}" for a, b in pairs) + "\n")
    return csv, ctab


def test_contacts_across_an_unstated_boundary_are_refused(tmp_path, periodic_packing):
    p = periodic_packing
    csv, ctab = _write(tmp_path, p)
    fr = read_frame(csv, rescale=False)
    assert fr.periodic == (False, False)
    pairs = read_contacts(ctab, ids=fr.ids)
    with pytest.raises(FormatError, match=r"span more than half the packing along x") as err:
        to_packing(fr, contact_pairs=pairs)
    msg = str(err.value)
    assert "--box" in msg and "particle id" in msg
    est = float(msg.split("Lx ~ ")[1].split()[0])
    assert est == pytest.approx(6.0, abs=1e-6)  # touching contacts give the box exactly
    # with the box, the same contacts give the recorded bridges
    fr2 = read_frame(csv, rescale=False, box=[6.0, 5.0])
    q, rep = to_packing(fr2, contact_pairs=read_contacts(ctab, ids=fr2.ids))
    assert rep.n_no_triplet < 0.05 * rep.n_mobile


def test_contacts_of_another_frame_are_refused(tmp_path, periodic_packing):
    p = periodic_packing
    csv, _ = _write(tmp_path, p, box_comment="# box 6 5")
    fr = read_frame(csv, rescale=False)
    far = np.array([[0, int(np.argmax(fr.points[:, 2]))]])
    with pytest.raises(FormatError, match=r"contact between particle id 100 \(line 3\) and"):
        to_packing(fr, contact_pairs=far)
