"""benchmarks/bench_sim.py: the cycles paired with a baseline pass (``--interleave``)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import sim

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_sim.py"
_spec = importlib.util.spec_from_file_location("bench_sim", _PATH)
bench_sim = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench_sim)


def test_interleave_gives_a_ratio_per_pair(monkeypatch):
    """Each of the K extra cycles is timed right after its own baseline pass, and its
    ratios (wall and CPU) are those of that cycle to that pass. A baseline stubbed to
    known times makes the check exact: the ratios must be the cycles' own times over
    those, cycle by cycle, and one pass per cycle must have been asked for."""
    calls = []
    fake = iter([(0.5, 0.25), (2.0, 4.0), (1.0, 1.0)])

    def baseline(n: int = 2200, repeats: int = 5) -> tuple[float, float]:
        calls.append(repeats)
        return next(fake)

    times = []
    real = sim.restructure

    def timed(*a, **k):
        t = bench_sim.time.perf_counter()
        out = real(*a, **k)
        times.append(bench_sim.time.perf_counter() - t)
        return out

    monkeypatch.setattr(bench_sim, "baseline", baseline)
    monkeypatch.setattr(bench_sim.sim, "restructure", timed)
    r = bench_sim.bench(500, 1, sim.RestructureParams(mc_sweeps=20), interleave=2)
    assert calls == [5, 3, 3]  # the table's baseline, then one pass per pair
    pairs = r["interleaved"]
    assert len(pairs) == 2
    # the cycles: warm-up, the measured one, then the two of the pairs
    assert len(times) == 4
    for (wall, cpu), tb, t in zip(pairs, [(2.0, 4.0), (1.0, 1.0)], times[2:], strict=True):
        assert abs(wall * tb[0] - t) < 1e-3  # the pair's cycle over the pair's pass
        assert 0.0 < cpu * tb[1] <= 2 * t + 1e-2  # its CPU time: on at most two cores
    assert r["baseline"] == 0.5 and r["baseline_cpu"] == 0.25


def test_interleave_refuses_a_negative_count():
    out = subprocess.run(
        [sys.executable, str(_PATH), "--interleave", "-1"], capture_output=True, text=True
    )
    assert out.returncode == 2
    assert "--interleave must be >= 0, got -1" in out.stderr
