"""`bridgestat sde`: files written (h5 / npz, PNG, PDF), contents, refusal to overwrite,
clear errors for bad parameters."""

from __future__ import annotations

import math

import h5py
import numpy as np
import pytest

from validation.cli import main


def _run(tmp_path, name, *extra):
    out = tmp_path / name
    rc = main(
        [
            "sde",
            "--paths",
            "4000",
            "--s",
            "0.5,2,1",
            "--seed",
            "3",
            "--no-progress",
            "--out",
            str(out),
            *extra,
        ]
    )
    return rc, out


def test_sde_h5_b0_writes_samples_histograms_and_plots(tmp_path, capsys):
    rc, out = _run(tmp_path, "ens.h5", "--bins", "40", "--max-samples", "1000")
    assert rc == 0
    assert out.exists() and out.with_suffix(".png").stat().st_size > 0
    assert out.with_suffix(".pdf").stat().st_size > 0
    with h5py.File(out, "r") as f:
        s = f["s"][:]
        assert np.array_equal(s, [0.5, 1.0, 2.0])  # sorted
        assert f["Theta"].shape == (1000, 3)  # --max-samples rows kept
        counts = f["hist_counts"][:]
        assert counts.shape == (3, 40) and f["hist_edges"].shape == (3, 41)
        # the histograms use every path: counts + out-of-range = n_paths
        assert np.all(counts.sum(1) + f["hist_outside"][:] == 4000)
        a, sig_eq2 = f.attrs["a"], f.attrs["sigma_eq2"]
        assert a == 0.55 and sig_eq2 == pytest.approx(0.093, rel=1e-12)
        from theory import mean_angle_variance

        ex = mean_angle_variance(s, a=a, sigma_eq2=sig_eq2, sigma0_2=f.attrs["sigma0_2"])
        assert np.allclose(f["exact_var"][:], ex, rtol=1e-14)
        # 4000 paths: the ensemble variance within 4 SE of Thvar (3 statistics, ~level 1e-4)
        z = (f["ensemble_var"][:] - ex) / f["ensemble_var_se"][:]
        assert np.all(np.abs(z) < 4)
    assert "wrote" in capsys.readouterr().out


def test_sde_npz_b_nonzero_and_refuses_overwrite(tmp_path, capsys):
    rc, out = _run(tmp_path, "ens.npz", "--b", "1.0", "--dt", "0.05", "--no-plot")
    assert rc == 0
    with np.load(out) as z:
        assert z["Theta"].shape == (4000, 3)
        assert str(z["attr_exact_source"]) == "theory.nonlinear_moments"
        assert np.all(z["exact_mean"] < 0)  # b > 0 lowers the mean angle
    mtime = out.stat().st_mtime_ns
    rc2, _ = _run(tmp_path, "ens.npz", "--b", "1.0", "--no-plot")
    assert rc2 == 2 and out.stat().st_mtime_ns == mtime
    assert "refusing to overwrite" in capsys.readouterr().err
    rc3, _ = _run(tmp_path, "ens.npz", "--b", "1.0", "--no-plot", "--force")
    assert rc3 == 0


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--a", "-1"], "a must be > 0"),
        (["--c", "0"], "c must be > 0"),
        (["--delta2", "-0.1"], "delta2"),
        (["--sigma0-2", "nan"], "sigma0_2"),
        (["--paths", "0"], "--paths"),
        (["--dt", "0"], "dt"),
    ],
)
def test_sde_bad_parameters_clear_errors(tmp_path, capsys, args, match):
    out = tmp_path / "x.h5"
    rc = main(["sde", "--out", str(out), "--no-progress", *args])
    assert rc == 2
    assert match in capsys.readouterr().err
    assert not out.exists()


def test_sde_bad_suffix(tmp_path, capsys):
    rc = main(["sde", "--out", str(tmp_path / "x.csv")])
    assert rc == 2 and "suffix" in capsys.readouterr().err


def test_sde_default_delta1_is_paper_value():
    from validation.cli import build_parser

    args = build_parser().parse_args(["sde", "--out", "x.h5"])
    assert args.delta1**2 / args.a == pytest.approx(0.093, rel=1e-12)
    assert math.isclose(args.a, 0.55)


# --------------------------------------------------------------- sizes and output paths


def test_sde_absurd_paths_refused_before_work(tmp_path, capsys):
    out = tmp_path / "big.h5"
    rc = main(["sde", "--paths", "1e12", "--no-progress", "--out", str(out)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "--paths" in err and "limit" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []  # nothing created


@pytest.mark.parametrize(
    ("where", "match"),
    [
        ("/proc/x.h5", "cannot write"),
        ("{tmp}/missing/x.h5", "does not exist"),
        ("{tmp}/file.txt/x.h5", "is a file, not a folder"),
        ("{tmp}/adir.h5", "is a folder, not a file"),
    ],
)
def test_sde_bad_output_path_named_before_work(tmp_path, capsys, where, match):
    (tmp_path / "file.txt").write_text("x")
    (tmp_path / "adir.h5").mkdir()
    before = sorted(p.name for p in tmp_path.iterdir())
    out = where.format(tmp=tmp_path)
    rc = main(["sde", "--paths", "3000000", "--no-progress", "--out", out])
    assert rc == 2
    assert match in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing created


def test_sde_existing_plot_refused_without_force(tmp_path, capsys):
    out = tmp_path / "ens.h5"
    out.with_suffix(".png").write_bytes(b"keep")
    rc = main(["sde", "--paths", "100", "--no-progress", "--out", str(out)])
    assert rc == 2 and "refusing to overwrite" in capsys.readouterr().err
    assert not out.exists() and out.with_suffix(".png").read_bytes() == b"keep"


def test_sde_many_chunks_histograms_and_moments_over_all_paths(tmp_path):
    """Several chunks: the histograms count every path, the stored moments are those of
    all paths (here all rows are stored: compared with numpy on them, round-off)."""
    out = tmp_path / "ens.npz"
    rc = main(
        [
            "sde",
            "--paths",
            "5e3",
            "--chunk-size",
            "700",
            "--b",
            "0.7",
            "--dt",
            "0.1",
            "--s",
            "1,3",
            "--seed",
            "2",
            "--no-progress",
            "--no-plot",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    with np.load(out) as z:
        Th = z["Theta"]
        assert Th.shape == (5000, 2) and int(z["n_paths"]) == 5000
        assert np.all(z["hist_counts"].sum(1) + z["hist_outside"] == 5000)
        np.testing.assert_allclose(z["ensemble_mean"], Th.mean(0), rtol=1e-12)
        np.testing.assert_allclose(z["ensemble_var"], Th.var(0), rtol=1e-12)
        d = Th - Th.mean(0)
        np.testing.assert_allclose(z["ensemble_m3"], (d**3).mean(0), rtol=1e-10)
        assert int(z["attr_chunk_size"]) == 700
