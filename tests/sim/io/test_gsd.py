"""GSD files written by bridgestat: the standard fields and the float64 copy must agree."""

from __future__ import annotations

import numpy as np
import pytest

import sim
from sim.io import FormatError, read_frame, to_packing

gsd_hoomd = pytest.importorskip("gsd.hoomd")


@pytest.fixture(scope="module")
def packing():
    return sim.deposit(60, lx=5.0, ly=5.0, seed=3)


def _edited(tmp_path, source, edit):
    with gsd_hoomd.open(source, "r") as t:
        f = t[0]
    edit(f)
    out = tmp_path / "edited.gsd"
    with gsd_hoomd.open(out, "w") as t:
        t.append(f)
    return out


def _set(field, i, k, value):
    def edit(f):
        arr = np.array(getattr(f.particles, field))
        if arr.ndim == 1:
            arr[i] = value
        else:
            arr[i, k] = value if np.isnan(value) else arr[i, k] + value
        setattr(f.particles, field, arr)

    return edit


@pytest.mark.parametrize(
    "field,i,k,value,what",
    [
        ("position", 7, 2, np.nan, "position of particle 7"),
        ("position", 30, 2, -0.3, "position of particle 30"),
        ("position", 3, 0, 1e-4, "position of particle 3"),
        ("diameter", 5, 0, 1.3, "diameter of particle 5"),
        ("typeid", 40, 0, 1, "typeid of particle 40"),
    ],
)
def test_edited_standard_field_is_refused(tmp_path, packing, field, i, k, value, what):
    src = tmp_path / "a.gsd"
    sim.write_gsd(packing, src)
    bad = _edited(tmp_path, src, _set(field, i, k, value))
    with pytest.raises(FormatError, match=rf"edited\.gsd: frame 0: particles/{what} \(GSD"):
        read_frame(bad)


def test_intact_file_reads_back_exactly(tmp_path, packing):
    src = tmp_path / "a.gsd"
    sim.write_gsd(packing, src)
    q, _ = to_packing(read_frame(src))
    assert q.equals(packing)
    same = _edited(tmp_path, src, lambda f: None)  # re-saved unchanged (e.g. by OVITO)
    assert to_packing(read_frame(same))[0].equals(packing)
