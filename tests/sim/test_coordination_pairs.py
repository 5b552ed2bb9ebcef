"""`sim.coordination` on a given contact list and a given selection of spheres."""

from __future__ import annotations

import numpy as np
import pytest

import sim


def test_pairs_and_mask_agree_with_distances():
    p = sim.deposit(400, lx=6.0, ly=6.0, seed=11)
    pairs = sim.contacts(p, tol=1e-6)
    assert sim.coordination(p, pairs=pairs) == sim.coordination(p, tol=1e-6)
    mob = ~p.is_base
    cnt = np.bincount(pairs.ravel(), minlength=p.n)
    assert sim.coordination(p, pairs=pairs, mask=mob) == pytest.approx(cnt[mob].mean(), rel=1e-15)
    # a contact list with one pair fewer: one less contact for each of its two spheres
    a, b = pairs[0]
    sel = np.zeros(p.n, bool)
    sel[[a, b]] = True
    assert sim.coordination(p, pairs=pairs[1:], mask=sel) == cnt[[a, b]].mean() - 1
    with pytest.raises(ValueError, match="mask must have shape"):
        sim.coordination(p, mask=mob[:-1])
