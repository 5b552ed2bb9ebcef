"""benchmarks/bench_versions.py: one revision's cycle against another's, alternated."""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_versions.py"
_spec = importlib.util.spec_from_file_location("bench_versions", _PATH)
bench_versions = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench_versions)

needs_git = pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(_PATH), *args], capture_output=True, text=True)


def test_schedule_alternates_which_code_runs_first():
    assert bench_versions.schedule(3) == [("old", "new"), ("new", "old"), ("old", "new")]


def test_speedups_are_ratios_of_the_pairs_medians():
    old = [[2.0, 4.0, 3.0], [1.0, 5.0, 6.0]]  # medians 3, 5
    new = [[1.0, 1.0, 2.0], [2.0, 2.0, 3.0]]  # medians 1, 2
    s = bench_versions.speedups(old, new)
    assert s["per_pair"] == [3.0, 2.5]
    assert s["median"] == 2.75 and s["min"] == 2.5 and s["max"] == 3.0
    assert s["old"] == 3.5 and s["new"] == 2.0  # medians over all cycles of a side
    with pytest.raises(ValueError, match="one list of ratios per pair"):
        bench_versions.speedups(old, new[:1])


def test_child_times_cycles_against_its_own_baselines(monkeypatch):
    """A process's ratios are its cycles' seconds over the baseline pass before each."""
    passes = iter([0.5, 0.25])
    monkeypatch.setattr(bench_versions, "baseline", lambda repeats: (next(passes), 0.0))
    r = bench_versions.child(_PATH.parents[1], 250, 2)
    assert Path(r["sim"]).is_relative_to(_PATH.parents[1].resolve())
    assert r["baselines"] == [0.5, 0.25]
    assert r["ratios"] == [r["seconds"][0] / 0.5, r["seconds"][1] / 0.25]
    assert all(t > 0 for t in r["seconds"])


def _repo(tmp_path: Path, with_sim: bool) -> tuple[Path, str]:
    repo = tmp_path / "repo"
    (repo / ("sim" if with_sim else "other")).mkdir(parents=True)
    (repo / ("sim" if with_sim else "other") / "__init__.py").write_text("X = 1\n")
    git = ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t"]
    subprocess.run([*git[:3], "init", "-q"], check=True)
    subprocess.run([*git, "add", "."], check=True)
    subprocess.run([*git, "commit", "-q", "-m", "one"], check=True)
    rev = subprocess.run([*git, "rev-parse", "HEAD"], check=True, capture_output=True, text=True)
    return repo, rev.stdout.strip()


@needs_git
def test_export_writes_the_revisions_sim_only(tmp_path):
    repo, rev = _repo(tmp_path, with_sim=True)
    (repo / "sim" / "__init__.py").write_text("X = 2\n")  # uncommitted: not exported
    root = bench_versions.export_sim(rev, tmp_path / "out", repo=repo)
    assert (root / "sim" / "__init__.py").read_text() == "X = 1\n"
    assert sorted(p.name for p in root.iterdir()) == ["sim"]


@needs_git
def test_export_refuses_an_unknown_revision_and_one_without_sim(tmp_path):
    repo, _rev = _repo(tmp_path, with_sim=True)
    with pytest.raises(bench_versions.RevisionError, match="an option"):
        bench_versions.export_sim("--output=x", tmp_path / "a", repo=repo)
    assert not (repo / "x").exists()
    with pytest.raises(bench_versions.RevisionError, match="'no-such-rev'"):
        bench_versions.export_sim("no-such-rev", tmp_path / "a", repo=repo)
    other, rev = _repo(tmp_path / "b", with_sim=False)
    with pytest.raises(bench_versions.RevisionError, match=rev):
        bench_versions.export_sim(rev, tmp_path / "c", repo=other)


def test_cli_refuses_bad_counts_a_missing_revision_and_an_existing_output(tmp_path):
    out = _cli("--rev", "HEAD", "--pairs", "0")
    assert out.returncode == 2 and "--pairs: must be >= 1, got 0" in out.stderr
    out = _cli("--rev", "HEAD", "--n", "ten")
    assert out.returncode == 2 and "--n: must be an integer, got 'ten'" in out.stderr
    out = _cli()
    assert out.returncode == 2 and "--rev is required" in out.stderr
    kept = tmp_path / "kept.json"
    kept.write_text("{}")
    out = _cli("--rev", "HEAD", "--json", str(kept))
    assert out.returncode == 2 and "exists; it is not overwritten" in out.stderr
    assert kept.read_text() == "{}"
    out = _cli("--rev", "HEAD", "--json", str(tmp_path / "no" / "r.json"))
    assert out.returncode == 2 and "does not exist" in out.stderr
    out = _cli("--rev", "no-such-rev-0123")
    assert out.returncode == 2 and "'no-such-rev-0123'" in out.stderr


@pytest.mark.slow
@needs_git
def test_a_revision_against_the_working_tree(tmp_path):
    """HEAD's sim (exported, compiled afresh) against the working tree's: each side's
    processes import their own package and report a ratio per cycle."""
    repo = _PATH.parents[1]
    if subprocess.run(
        ["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True
    ).returncode:
        pytest.skip("the checkout is not a git repository")
    dest = tmp_path / "r.json"
    out = _cli("--rev", "HEAD", "--n", "250", "--pairs", "2", "--cycles", "1", "--json", str(dest))
    assert out.returncode == 0, out.stderr
    r = json.loads(dest.read_text())
    sides = [(run["side"], Path(run["sim"])) for run in r["runs"]]
    assert [s for s, _ in sides] == ["old", "new", "new", "old"]
    for side, where in sides:
        assert where.is_relative_to(repo.resolve()) == (side == "new")
    assert len(r["ratio"]["per_pair"]) == 2 and r["seconds"]["median"] > 0
    assert "speed-up" in out.stdout
