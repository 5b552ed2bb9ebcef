"""How high supporting spheres sit (`sim.support_heights`)."""

from __future__ import annotations

import numpy as np
import pytest

import sim
from sim import FLOOR, NO_SUPPORT, Packing
from tests.sim.bridge_builders import as_packing, zigzag_bridge


def test_counts_by_hand():
    # sphere 0 held by 1 (0.6 above), 2 (0.2 above), 3 (0.5 below); sphere 4 on the
    # floor (not counted); 1, 2, 3 base spheres
    pts = np.array(
        [[2.0, 2.0, 1.0], [2.0, 3.0, 1.6], [3.0, 2.0, 1.2], [1.0, 1.0, 0.5], [5, 5, 0.5]]
    )
    sup = np.full((5, 3), NO_SUPPORT, dtype=np.int64)
    sup[0] = [1, 2, 3]
    sup[4] = [FLOOR, NO_SUPPORT, NO_SUPPORT]
    base = np.array([False, True, True, True, False])
    p = Packing(
        points=pts,
        box=[8, 8, 4, 0, 0, 0],
        supports=sup,
        is_base=base,
        stable=np.ones(5, bool),
        diameters=np.ones(5),
    )
    h = sim.support_heights(p)
    assert h.n_triplet_contacts == 3
    assert h.fraction_above_centre == pytest.approx(2 / 3, abs=1e-15)
    assert h.fraction_above_half_d == pytest.approx(1 / 3, abs=1e-15)
    assert h.max_rise == pytest.approx(0.6, abs=1e-12)
    assert set(h.to_dict()) == {
        "n_triplet_contacts",
        "fraction_above_centre",
        "fraction_above_half_d",
        "max_rise",
    }


def test_a_flat_bridge_has_no_support_above():
    pts, sup, base = zigzag_bridge(5)
    p = as_packing(pts, sup, base, box=(12.0, 9.0, 8.0), shift=(1.0, 4.0, 0.0))
    h = sim.support_heights(p)
    assert h.n_triplet_contacts == 15  # 5 spheres, 3 sphere supports each
    assert h.fraction_above_centre == 0.0 and h.fraction_above_half_d == 0.0
    empty = p.replace(supports=np.full((p.n, 3), NO_SUPPORT, dtype=np.int64))
    assert np.isnan(sim.support_heights(empty).fraction_above_centre)
