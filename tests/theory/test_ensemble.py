"""Chunk-by-chunk ensemble statistics (theory.ensemble).

- The merged moments equal the central moments of all samples at once, evaluated in
  extended precision (np.longdouble two-pass): float64 round-off only.  Each deviation
  carries ~(|mean|/sd) eps relative error and the p-th power sum ~p times that, over ~40
  merges; with |mean|/sd <= 100 the budget is 1e-11 of the absolute moment E|x - mean|^p
  (the size of the terms summed).
- Histograms of fixed edges are sums over samples: chunked counts equal np.histogram of
  all samples exactly.
- Memory: the peak traced allocation (tracemalloc, which numpy reports to) of
  `ensemble_statistics` does not grow with the number of paths (10x more paths, same
  chunk size: the peak stays within 1.5x), deterministic.
"""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from theory import (
    FastEngine,
    HistogramAccumulator,
    ModelParams,
    MomentAccumulator,
    ensemble_statistics,
    mean_angle_variance,
    simulate_paths,
)
from theory.ensemble import MAX_PATH_STEPS, MAX_PATHS


def test_merged_moments_equal_two_pass(rng):
    x = 10.0 + rng.gamma(2.0, 1.0, size=(20_011, 3)) * np.array([1.0, 0.1, 3.0])
    acc = MomentAccumulator(3)
    cuts = np.sort(rng.choice(np.arange(1, len(x)), size=40, replace=False))
    for part in np.split(x, cuts):
        acc.add(part)
    assert acc.n == len(x)
    xl = x.astype(np.longdouble)
    dl = xl - xl.mean(0)
    np.testing.assert_allclose(acc.mean, xl.mean(0).astype(float), rtol=1e-15)
    d = x - x.mean(0)
    sd = d.std(0)
    scale = {p: (np.abs(dl) ** p).mean(0).astype(float) for p in range(2, 7)}
    for p in range(2, 7):
        ref = (dl**p).mean(0).astype(float)
        assert np.all(np.abs(acc.central(p) - ref) <= 1e-11 * scale[p]), p
    # merging two accumulators is the same as adding in sequence
    a, b = MomentAccumulator(3), MomentAccumulator(3)
    a.add(x[:7000])
    b.add(x[7000:])
    a.merge(b)
    for p in range(2, 7):
        assert np.all(np.abs(a.central(p) - acc.central(p)) <= 1e-11 * scale[p])
    summ = acc.summary()
    np.testing.assert_allclose(summ.var_se, np.sqrt(((d**4).mean(0) - sd**4) / len(x)), rtol=1e-9)


def test_chunked_histogram_equals_one_histogram(rng):
    x = rng.standard_normal((5000, 2))
    h = HistogramAccumulator(np.array([-2.0, -1.0]), np.array([2.0, 3.0]), 17)
    for part in np.array_split(x, 7):
        h.add(part)
    for k, rng_k in enumerate(((-2.0, 2.0), (-1.0, 3.0))):
        c, e = np.histogram(x[:, k], bins=17, range=rng_k)
        assert np.array_equal(h.counts[k], c) and np.array_equal(h.edges[k], e)
        assert h.outside[k] == 5000 - c.sum()


def test_ensemble_statistics_matches_simulate_paths():
    p = ModelParams(a=0.55, b=0.7, c=1.0, delta1=0.2262, delta2=0.3, sigma0_2=0.05)
    eng = FastEngine(dt=0.05, chunk_size=1000, workers=2)
    s = [1.0, 4.0]
    res = ensemble_statistics(p, s, 4500, seed=3, engine=eng, bins=30, keep_samples=100_000)
    ref = simulate_paths(p, s, 4500, seed=3, engine=eng).Theta
    assert np.array_equal(res.samples, ref)  # the same paths
    np.testing.assert_allclose(res.moments.mean, ref.mean(0), rtol=1e-12)
    np.testing.assert_allclose(res.moments.var, ref.var(0), rtol=1e-12)
    assert np.all(res.hist_counts.sum(1) + res.hist_outside == 4500)
    assert res.exact.source == "theory.nonlinear_moments"
    assert res.diagnostics.n_chunks == 5 and res.diagnostics.seed == 3


def test_ensemble_memory_independent_of_paths():
    p = ModelParams(a=0.55, b=0.0, c=1.0, delta1=0.2262, delta2=0.3, sigma0_2=0.0)
    eng = FastEngine(chunk_size=4096, workers=1)
    s = [1.0, 2.0, 4.0, 8.0]
    ensemble_statistics(p, s, 5000, seed=0, engine=eng, keep_samples=0)  # compile, warm up

    def peak(n):
        tracemalloc.start()
        res = ensemble_statistics(p, s, n, seed=0, engine=eng, keep_samples=0)
        _, top = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        return top, res

    small, _ = peak(40_000)
    big, res = peak(400_000)
    assert big < 1.5 * small, (small, big)
    assert big < 400_000 * len(s) * 8 / 4  # far below holding every path
    ex = mean_angle_variance(np.array(s), p)
    assert np.all(np.abs(res.moments.var - ex) < 4 * res.moments.var_se)  # z-test, 4 SE


@pytest.mark.parametrize(
    ("n", "b", "match"),
    [(MAX_PATHS + 1, 0.0, "limit"), (MAX_PATH_STEPS // 100, 1.0, "path-steps")],
)
def test_absurd_sizes_refused_before_work(n, b, match):
    p = ModelParams(a=0.55, b=b, c=1.0, delta1=0.2262, delta2=0.3, sigma0_2=0.0)
    with pytest.raises(ValueError, match=match):
        ensemble_statistics(p, [1.0, 8.0], n, seed=0, engine=FastEngine(dt=0.01))
