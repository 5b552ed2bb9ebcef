"""Pours with LAMMPS (skipped where no LAMMPS with GRANULAR is installed).

Two pours of N = 300 on 6 x 6 are shared by the tests: a rain at friction 0.5 run to
rest, and a frictionless rain stopped after 12 sqrt(d/g) (just landed, still moving; run
through the Python module of the PyPI wheel where it is installed).
In the frictionless one every contact force is normal, so each sphere's measured normal
forces plus its weight must equal the total force LAMMPS reports on it (``fx fy fz`` in
``particles.dump``): an identity, which checks the ids, the force column and its units
(m g) of ``contacts.dump`` at once. Error budget: float64 round-off of the overlap
1 - r from coordinates of size z_max, k_n eps z_max per contact, at most 12 contacts
(measured: 3e-11 m g, budget 2e-8 m g; a wrong column or unit is off by O(1)).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import sim
from sim.dem import LammpsNotFoundError, PourConfig, find_lammps, pour, read_pour, rough_base

try:
    ENGINE = find_lammps()
except LammpsNotFoundError:  # pragma: no cover - depends on the installation
    ENGINE = None
try:  # the PyPI wheel through its Python module (MPICH preloaded), where installed
    PYTHON_ENGINE = find_lammps("python")
except LammpsNotFoundError:  # pragma: no cover
    PYTHON_ENGINE = ENGINE

needs_lammps = pytest.mark.skipif(ENGINE is None, reason="LAMMPS not installed ([dem] extra)")


@pytest.fixture(scope="module")
def at_rest(tmp_path_factory):
    if ENGINE is None:
        pytest.skip("LAMMPS not installed ([dem] extra)")
    cfg = PourConfig(n=300, lx=6.0, ly=6.0, friction=0.5, protocol="rain", seed=3)
    out = tmp_path_factory.mktemp("pour") / "rest"
    return cfg, out, pour(cfg, out, engine=ENGINE)


@pytest.fixture(scope="module")
def frictionless(tmp_path_factory):
    if ENGINE is None:
        pytest.skip("LAMMPS not installed ([dem] extra)")
    cfg = PourConfig(n=300, lx=6.0, ly=6.0, friction=0.0, protocol="rain", seed=4, max_time=12.0)
    out = tmp_path_factory.mktemp("pour") / "moving"
    return cfg, out, pour(cfg, out, engine=PYTHON_ENGINE)


@needs_lammps
def test_pour_writes_what_it_reports(at_rest):
    cfg, out, res = at_rest
    info = json.loads((out / "pour.json").read_text())
    assert info["config"]["n"] == 300 and info["config"]["friction"] == 0.5
    keys = ("phi", "z", "kinetic_energy", "n_moving", "steps", "wall_time", "at_rest")
    for key in keys + ("lammps_version",):
        assert info[key] == res.to_dict()[key]
    assert res.at_rest and res.n_moving <= cfg.max_moving(cfg.n) == 1
    assert res.kinetic_energy < 0.1  # one rattler at most: well below a falling sphere
    assert res.steps < math.ceil(cfg.max_time / cfg.contact.dt)
    assert res.lammps_version and res.n_mobile == 300
    assert res.n_base == len(rough_base(cfg))
    # a frictional packing at rest: between random loose packing and the densest one,
    # and at least isostatic for frictional spheres (Z >= 4 up to rattlers)
    assert 0.5 < res.phi < math.pi / math.sqrt(18)
    assert 3.5 < res.z < 6.5
    with pytest.raises(FileExistsError, match="already holds"):
        pour(cfg, out, engine=ENGINE)


@needs_lammps
def test_frictionless_forces_add_up(frictionless):
    cfg, out, res = frictionless
    assert not res.at_rest and res.simulated_time == pytest.approx(12.0)
    pk, pairs, fn = read_pour(out)
    frame = sim.read_frame(out / "particles.dump")
    total = np.column_stack([frame.properties[k] for k in ("fx", "fy", "fz")])
    assert len(pairs) == res.n_contacts > 0
    d = pk.points[pairs[:, 1]] - pk.points[pairs[:, 0]]
    d[:, 0] -= pk.lx * np.round(d[:, 0] / pk.lx)
    d[:, 1] -= pk.ly * np.round(d[:, 1] / pk.ly)
    r = np.linalg.norm(d, axis=1)
    assert np.all(r < 1.0)  # touching pairs only (centre distance below the sum of radii)
    unit = d / r[:, None]
    net = np.zeros((pk.n, 3))
    np.add.at(net, pairs[:, 0], -fn[:, None] * unit)  # repulsion pushes 0 away from 1
    np.add.at(net, pairs[:, 1], fn[:, None] * unit)
    net[:, 2] -= 1.0  # weight m g
    check = ~pk.is_base & (pk.points[:, 2] > 0.5)  # the floor's force is not a contact
    budget = 12 * cfg.contact.kn * np.finfo(float).eps * pk.points[:, 2].max()
    np.testing.assert_allclose(net[check], total[check], rtol=0, atol=budget)
    assert check.sum() >= 0.9 * cfg.n  # few spheres reach the floor through the base


@needs_lammps
def test_readers_and_force_rule_on_a_pour(at_rest):
    cfg, out, res = at_rest
    pk = sim.read_packing(
        out / "particles.dump", contacts_path=out / "contacts.dump", base_types=[2]
    )
    assert pk.n == res.n_mobile + res.n_base and int(pk.is_base.sum()) == res.n_base
    base, pairs, fn = read_pour(out)
    q, rep = sim.infer_supports(
        base, contact_pairs=pairs, contact_forces=fn, rule="force", floor_z=0.0
    )
    assert rep.n_mobile == cfg.n and rep.n_with_triplet + rep.n_on_floor + rep.n_no_triplet == cfg.n
    # every chosen triplet is a set of contacts that carry load
    have = q.supports[:, 0] >= 0
    key = {tuple(p): f for p, f in zip(map(tuple, pairs), fn, strict=True)}
    for i in np.flatnonzero(have)[:50]:
        for j in q.supports[i]:
            assert key[(min(i, j), max(i, j))] > 0
