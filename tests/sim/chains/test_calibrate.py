"""Volume-fraction calibration: Phi(A) measured on a tiny system, and its inversion."""

import json

import pytest

import sim
from sim.chains.calibrate import CalibrationTable, amplitude_for_phi, calibrate
from validation.cli import main

needs_sim = pytest.mark.skipif(
    not all(hasattr(sim, k) for k in ("deposit", "restructure", "RestructureParams")),
    reason="simulator core not available",
)


def _table(amps, phis, steady=None):
    k = len(amps)
    return CalibrationTable(
        n=250,
        lx=5.0,
        ly=5.0,
        seed=0,
        cycles=100,
        params={"mc_sweeps": 300, "mc_temperature": 0.02},
        amplitude=tuple(amps),
        phi=tuple(phis),
        phi_se=(0.001,) * k,
        Z=(4.5,) * k,
        Z_se=(0.01,) * k,
        tau_phi=(2.0,) * k,
        warmup=(10,) * k,
        steady=tuple(steady) if steady else (True,) * k,
        unstable=(0.0,) * k,
    )


def test_inversion_interpolates_and_refuses_what_it_cannot_reach():
    t = _table([0.1, 0.3, 0.5], [0.575, 0.55, 0.54])
    assert amplitude_for_phi(0.575, t) == pytest.approx(0.1)
    assert amplitude_for_phi(0.545, t) == pytest.approx(0.4)
    with pytest.raises(ValueError, match=r"outside the calibrated range \[0.5400, 0.5750\]"):
        amplitude_for_phi(0.60, t)
    with pytest.raises(ValueError, match="mc_sweeps, mc_temperature"):
        amplitude_for_phi(0.60, t)
    with pytest.raises(ValueError, match="phi"):
        amplitude_for_phi(0.9, t)
    with pytest.raises(ValueError, match="not monotone"):
        amplitude_for_phi(0.56, _table([0.1, 0.3, 0.5], [0.575, 0.55, 0.56]))
    # amplitudes without a detected steady state are not used
    t2 = _table([0.1, 0.3, 0.5], [0.575, 0.55, 0.54], steady=[False, True, True])
    with pytest.raises(ValueError, match="outside"):
        amplitude_for_phi(0.57, t2)


def test_table_round_trip_and_bad_files(tmp_path):
    t = _table([0.1, 0.3], [0.575, 0.55])
    t.save(tmp_path / "c.json")
    assert CalibrationTable.load(tmp_path / "c.json") == t
    with pytest.raises(FileExistsError):
        t.save(tmp_path / "c.json")
    (tmp_path / "x.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(ValueError, match="not a bridgestat calibration"):
        CalibrationTable.load(tmp_path / "x.json")
    (tmp_path / "y.json").write_text("{")
    with pytest.raises(ValueError, match="not JSON"):
        CalibrationTable.load(tmp_path / "y.json")


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"amplitudes": [0.1, -0.2]}, "amplitude"),
        ({"amplitudes": [0.1, 0.1]}, "duplicates"),
        ({"amplitudes": []}, "at least one"),
        ({"n": 0}, "n (number of spheres)"),
        ({"cycles": 5}, "cycles"),
    ],
)
def test_bad_calibration_input(kwargs, word):
    base = {"n": 250, "amplitudes": [0.1], "seed": 0, "cycles": 30, "lx": 5.0, "ly": 5.0}
    base.update(kwargs)
    n = base.pop("n")
    amps = base.pop("amplitudes")
    with pytest.raises(ValueError, match=word.replace("(", r"\(").replace(")", r"\)")):
        calibrate(n, amps, progress=False, **base)


@needs_sim
def test_phi_falls_with_the_amplitude(tmp_path, capsys):
    """Small A leaves the packing denser than large A (ALGORITHMS.md section 5: 0.575 at
    A = 0.1 against 0.539 at 0.5). Asserted as a difference of more than 3 combined
    block standard errors; the CLI writes table, CSV and plots."""
    out = tmp_path / "cal"
    rc = main(
        [
            "calibrate",
            "--n",
            "250",
            "--lx",
            "5",
            "--ly",
            "5",
            "--amplitudes",
            "0.1,0.5",
            "--cycles",
            "80",
            "--window",
            "5",
            "--out",
            str(out),
            "--target",
            "0.7",
            "--no-progress",
        ]
    )
    assert rc == 1  # the 0.7 target is outside the measured range; the table is written
    assert "outside the calibrated range" in capsys.readouterr().err
    t = CalibrationTable.load(out / "calibration.json")
    for ext in ("csv", "png", "pdf"):
        assert (out / f"calibration.{ext}").stat().st_size > 0
    assert t.amplitude == (0.1, 0.5) and all(t.steady), t.warmup
    diff = t.phi[0] - t.phi[1]
    assert diff > 3 * (t.phi_se[0] ** 2 + t.phi_se[1] ** 2) ** 0.5, (t.phi, t.phi_se)
    mid = 0.5 * (t.phi[0] + t.phi[1])
    a = amplitude_for_phi(mid, t)
    assert 0.1 < a < 0.5
    assert (
        main(
            [
                "calibrate",
                "--n",
                "250",
                "--lx",
                "5",
                "--ly",
                "5",
                "--amplitudes",
                "0.1",
                "--cycles",
                "30",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 2
    )
    assert "exists" in capsys.readouterr().err


def test_calibration_for_measures_once_with_its_seed_and_leaves_no_partial_file(tmp_path):
    """`calibration_for` measures with the seed it is given, writes the table under a
    temporary name and renames it (nothing else is left in the folder), and reuses it on
    the next call instead of measuring again."""
    from sim.chains.calibrate import calibration_for

    path = tmp_path / "cal.json"
    kw = dict(n=150, amplitudes=[0.1, 0.4], cycles=20)
    t = calibration_for(path, seed=3, progress=False, **kw)
    assert t.seed == 3 and sorted(p.name for p in tmp_path.iterdir()) == ["cal.json"]
    stamp = path.stat().st_mtime_ns
    again = calibration_for(path, seed=3, progress=False, **kw)
    assert again == t and path.stat().st_mtime_ns == stamp


def test_table_older_than_a_params_field_matches_that_fields_default(tmp_path):
    """A table stored before a `RestructureParams` field existed (here `mc_block`) is
    read as measured with that field's default: it matches default parameters and is
    refused, naming the field, for another value."""

    from sim.chains.calibrate import calibration_for
    from sim.chains.calibration_table import matching_calibration

    path = tmp_path / "cal.json"
    t = calibration_for(path, n=150, amplitudes=[0.1, 0.4], cycles=20, progress=False)
    d = json.loads(path.read_text())
    del d["params"]["mc_block"]
    old = tmp_path / "old.json"
    old.write_text(json.dumps(d))
    kw = dict(n=150, lx=t.lx, ly=t.ly)
    assert matching_calibration(old, params=sim.RestructureParams(), **kw).phi == t.phi
    with pytest.raises(ValueError, match="params.mc_block"):
        matching_calibration(old, params=sim.RestructureParams(mc_block=100), **kw)
