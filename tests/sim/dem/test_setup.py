"""Pour configuration, rough base, cloud and deck (no LAMMPS needed)."""

from __future__ import annotations

import numpy as np
import pytest

import sim
from sim.dem import PROTOCOLS, ContactModel, PourConfig, cloud, deck_text, rough_base, write_data


def _config(**kw):
    base = dict(n=300, lx=6.0, ly=6.0, friction=0.5, protocol="rain", seed=1)
    base.update(kw)
    return PourConfig(**base)


@pytest.mark.parametrize(
    "kw, name",
    [
        ({"n": 0}, "n"),
        ({"n": 2.5}, "n"),
        ({"lx": 2.0}, "lx"),
        ({"ly": float("nan")}, "ly"),
        ({"friction": -0.1}, "friction"),
        ({"protocol": "drizzle"}, "protocol"),
        ({"seed": -1}, "seed"),
        ({"base_coverage": 0.6}, "base_coverage"),
        ({"ke_tol": 0.0}, "ke_tol"),
        ({"moving_fraction": 1.0}, "moving_fraction"),
        ({"max_time": float("inf")}, "max_time"),
    ],
)
def test_config_rejects_bad_values(kw, name):
    with pytest.raises(ValueError, match=name):
        _config(**kw)


def test_contact_model_resolves_collisions():
    c = ContactModel()
    assert c.kt == pytest.approx(2e5 * 2 / 7) and c.gamma_t == 25.0
    with pytest.raises(ValueError, match="dt"):
        ContactModel(dt=2e-3)


@pytest.mark.parametrize("protocol", sorted(PROTOCOLS))
@pytest.mark.parametrize("n", [1, 37, 300])
def test_cloud_fits_without_overlaps(protocol, n):
    cfg = _config(n=n, protocol=protocol, lx=5.3, ly=7.1)
    pts = cloud(cfg)
    base = rough_base(cfg)
    assert pts.shape == (n, 3)
    assert np.all((pts[:, 0] >= 0) & (pts[:, 0] < cfg.lx) & (pts[:, 1] >= 0) & (pts[:, 1] < cfg.ly))
    prot = PROTOCOLS[protocol]
    assert pts[:, 2].min() >= 1.5 + prot.gap - 1e-12  # gap above the base tops (z = 1)
    allp = np.vstack([base, pts])
    pk = sim.Packing(
        points=allp,
        box=[cfg.lx, cfg.ly, 100.0, 0, 0, 0],
        supports=np.full((len(allp), 3), -1),
        is_base=np.arange(len(allp)) < len(base),
        stable=np.ones(len(allp), bool),
    )
    pairs = sim.contacts(pk, tol=0.0)
    # no two spheres touch: every pair found is between two base spheres that RSA
    # placed at exactly one diameter (none expected)
    assert len(pairs) == 0
    if n == 300:
        # the cloud's volume fraction is the protocol's, within a lattice layer
        h = pts[:, 2].max() - pts[:, 2].min() + (np.pi / (6 * prot.cloud_fraction)) ** (1 / 3)
        phi = n * np.pi / 6 / (cfg.lx * cfg.ly * h)
        assert 0.6 * prot.cloud_fraction < phi <= 1.0001 * prot.cloud_fraction


def test_base_is_the_simulators_and_reproducible():
    cfg = _config()
    a, b = rough_base(cfg), rough_base(cfg)
    assert np.array_equal(a, b) and np.all(a[:, 2] == 0.5)
    cov = len(a) * np.pi / 4 / (cfg.lx * cfg.ly)
    assert abs(cov - cfg.base_coverage) < np.pi / 4 / (cfg.lx * cfg.ly)  # one sphere
    assert not np.array_equal(rough_base(_config(seed=2)), a)
    assert np.array_equal(cloud(cfg), cloud(cfg))


def test_data_file_and_deck(tmp_path):
    cfg = _config(protocol="gentle", friction=1.0)
    base, pts = rough_base(cfg), cloud(cfg)
    ztop = write_data(str(tmp_path / "initial.data"), cfg, base, pts)
    lines = (tmp_path / "initial.data").read_text().splitlines()
    assert f"{len(base) + cfg.n} atoms" in lines and ztop > pts[:, 2].max()
    atoms = np.array([ln.split() for ln in lines[lines.index("Atoms # sphere") + 2 :]], float)
    assert np.array_equal(atoms[:, 1], np.r_[np.full(len(base), 2), np.ones(cfg.n)])
    assert np.array_equal(atoms[:, 4:7], np.vstack([base, pts]))  # full precision
    assert np.allclose(atoms[:, 3] * np.pi / 6, 1.0)  # unit mass
    deck = deck_text(cfg, n_mobile=cfg.n)
    c = cfg.contact
    assert f"gran/hooke/history {c.kn!r} {c.kt!r} 50.0 25.0 1.0 1" in deck
    assert "fix drag mobile viscous" in deck and deck.count("run 2000000 upto") == 2
    assert "colname 1 id1 colname 2 id2 colname 3 fn" in deck
    assert "(c_nmoving<=1)" in deck  # 300 spheres: one rattler allowed
    assert "(c_nmoving<=2)" in deck_text(cfg, n_mobile=2000)
    rain = deck_text(_config(), n_mobile=300)
    assert "viscous" not in rain and rain.count("upto") == 1


def test_find_lammps_without_any_names_the_install(monkeypatch, tmp_path):
    from sim.dem import LammpsNotFoundError, find_lammps, runner

    monkeypatch.setenv("PATH", str(tmp_path))  # no lmp executable
    monkeypatch.setattr(runner, "_probe_python", lambda: None)  # no usable wheel
    find_lammps.cache_clear()
    try:
        with pytest.raises(LammpsNotFoundError, match=r"pip install 'bridgestat\[dem\]'"):
            find_lammps()
        with pytest.raises(ValueError, match="prefer"):
            find_lammps("mpi")
    finally:
        find_lammps.cache_clear()
