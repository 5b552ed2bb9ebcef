"""Statistics of an SDE ensemble of Theta(s) (`Thdef`), accumulated chunk by chunk.

An ensemble of any size is summarised in memory independent of its number of paths: the
engines hand out the paths in chunks (`FastEngine.chunks`, `DiffraxEngine.chunks`) and
two accumulators consume them.

- `MomentAccumulator`: per s, the count, the mean and the central power sums
  M_p = sum (x - mean)^p, p = 2..6.  A chunk's own sums are formed in two passes (mean
  first, then powers of the deviations: no cancellation), and merged into the running
  sums with the exact pairwise formula of Pebay (2008), eq. 3.1 (Chan, Golub & LeVeque's
  update generalised to order p), with delta = mean_B - mean_A and n = n_A + n_B:

      M_p = M_p,A + M_p,B + sum_{k=1}^{p-2} C(p,k) delta^k [(-n_B/n)^k M_{p-k},A
            + (n_A/n)^k M_{p-k},B] + (n_A n_B delta / n)^p [1/n_B^{p-1} - (-1/n_A)^{p-1}]

  From the central moments m_p = M_p / n: the mean, variance and third central moment
  with their Monte Carlo standard errors (delta method, large n):
  SE(mean) = sqrt(m2 / n), SE(var) = sqrt((m4 - m2^2) / n),
  SE(m3) = sqrt((m6 - m3^2 - 6 m4 m2 + 9 m2^3) / n).
- `HistogramAccumulator`: fixed bins per s; counts of each chunk are added (a histogram
  of fixed edges is a sum over paths, so this equals one histogram of all paths), and the
  paths outside the range are counted.

`ensemble_statistics` runs an engine and returns an `EnsembleSummary` (the ensemble
moments, the exact ones -- `Thvar` for b = 0, `theory.nonlinear_moments` otherwise --,
the histograms over all paths and the first rows as samples).  It refuses, before any
work, an ensemble larger than `MAX_PATHS` paths or `MAX_PATH_STEPS` path-steps.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .closed_forms import mean_angle_variance
from .params import ModelParams
from .sde import DiffraxEngine, EngineDiagnostics, FastEngine
from .sde._checks import check_n_paths

__all__ = [
    "MAX_PATHS",
    "MAX_PATH_STEPS",
    "EnsembleSummary",
    "ExactMoments",
    "HistogramAccumulator",
    "MomentAccumulator",
    "MomentSummary",
    "check_ensemble_size",
    "ensemble_statistics",
    "exact_theta_moments",
]

#: Largest ensemble `ensemble_statistics` accepts.  The fast engine runs ~1e6 paths/s at
#: b = 0 on one core and ~1e8 path-steps/s at b != 0, so these are about a day of CPU
#: time -- larger requests are typing errors, not ensembles.
MAX_PATHS = 10**11
MAX_PATH_STEPS = 10**13

_ORDER = 6  # central sums up to M_6 (the standard error of m3 needs m6)


@dataclass(frozen=True)
class MomentSummary:
    """Ensemble mean, variance, third central moment of Theta per s, with their SEs."""

    n: int
    mean: np.ndarray
    mean_se: np.ndarray
    var: np.ndarray
    var_se: np.ndarray
    m3: np.ndarray
    m3_se: np.ndarray

    def as_dict(self) -> dict[str, np.ndarray]:
        """{mean, mean_se, var, var_se, m3, m3_se} (the file keys after `ensemble_`)."""
        return {k: getattr(self, k) for k in ("mean", "mean_se", "var", "var_se", "m3", "m3_se")}


class MomentAccumulator:
    """Running count, mean and central power sums M_2..M_6 per column (see module doc)."""

    def __init__(self, n_columns: int) -> None:
        self.n = 0
        self.mean = np.zeros(n_columns)
        self._M = np.zeros((_ORDER + 1, n_columns))  # rows 2..6 used

    def add(self, x: np.ndarray) -> None:
        """Add a chunk of samples, shape (m, n_columns)."""
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.mean.shape[0]:
            raise ValueError(f"MomentAccumulator.add: expected (m, {self.mean.shape[0]}) samples")
        m = x.shape[0]
        if m == 0:
            return
        mu = x.mean(0)
        d = x - mu
        M = np.zeros_like(self._M)
        dp = d * d
        M[2] = dp.sum(0)
        for p in range(3, _ORDER + 1):
            dp = dp * d
            M[p] = dp.sum(0)
        self._merge(m, mu, M)

    def merge(self, other: MomentAccumulator) -> None:
        """Add the samples summarised by `other` (same number of columns)."""
        self._merge(other.n, other.mean, other._M)

    def _merge(self, nb: int, mub: np.ndarray, Mb: np.ndarray) -> None:
        na = self.n
        if nb == 0:
            return
        if na == 0:
            self.n, self.mean, self._M = nb, mub.copy(), Mb.copy()
            return
        n = na + nb
        delta = mub - self.mean
        Ma = self._M
        out = np.zeros_like(Ma)
        for p in range(2, _ORDER + 1):
            acc = Ma[p] + Mb[p]
            for k in range(1, p - 1):
                acc = acc + math.comb(p, k) * delta**k * (
                    (-nb / n) ** k * Ma[p - k] + (na / n) ** k * Mb[p - k]
                )
            acc = acc + (na * nb * delta / n) ** p * (1.0 / nb ** (p - 1) - (-1.0 / na) ** (p - 1))
            out[p] = acc
        self.n = n
        self.mean = self.mean + delta * (nb / n)
        self._M = out

    def central(self, p: int) -> np.ndarray:
        """Central moment m_p = M_p / n (biased, 1/n), p = 2..6."""
        return self._M[p] / self.n

    def summary(self) -> MomentSummary:
        n = self.n
        if n == 0:
            raise ValueError("MomentAccumulator.summary: no samples")
        v, m3, m4, m6 = (self.central(p) for p in (2, 3, 4, 6))
        return MomentSummary(
            n=n,
            mean=self.mean.copy(),
            mean_se=np.sqrt(v / n),
            var=v,
            var_se=np.sqrt(np.maximum(m4 - v**2, 0) / n),
            m3=m3,
            m3_se=np.sqrt(np.maximum(m6 - m3**2 - 6 * m4 * v + 9 * v**3, 0) / n),
        )


class HistogramAccumulator:
    """Counts of samples in fixed bins per column, plus the number outside the range."""

    def __init__(self, lo: np.ndarray, hi: np.ndarray, bins: int) -> None:
        lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
        if not (isinstance(bins, int) and bins >= 1):
            raise ValueError(f"HistogramAccumulator: bins must be an integer >= 1, got {bins!r}")
        self.bins = bins
        self.ranges = list(zip(lo.tolist(), hi.tolist(), strict=True))
        self.counts = np.zeros((len(self.ranges), bins), dtype=np.int64)
        self.outside = np.zeros(len(self.ranges), dtype=np.int64)
        self.edges = np.empty((len(self.ranges), bins + 1))
        for k, (a, b) in enumerate(self.ranges):
            self.edges[k] = np.histogram_bin_edges([], bins=bins, range=(a, b))

    def add(self, x: np.ndarray) -> None:
        x = np.asarray(x, dtype=np.float64)
        for k, rng in enumerate(self.ranges):
            c, _ = np.histogram(x[:, k], bins=self.bins, range=rng)
            self.counts[k] += c
            self.outside[k] += x.shape[0] - int(c.sum())


@dataclass(frozen=True)
class ExactMoments:
    """Exact mean, variance and third central moment of Theta(s), and where they come from."""

    mean: np.ndarray
    var: np.ndarray
    m3: np.ndarray
    source: str

    def as_dict(self) -> dict[str, np.ndarray]:
        return {"mean": self.mean, "var": self.var, "m3": self.m3}


def exact_theta_moments(params: ModelParams, s: Sequence[float] | np.ndarray) -> ExactMoments:
    """`Thvar` (b = 0: mean 0, m3 0) or `theory.nonlinear_moments` (b != 0) at lengths s."""
    s = np.asarray(s, dtype=np.float64)
    if params.b == 0.0:
        var = np.asarray(mean_angle_variance(s, params), dtype=np.float64)
        z = np.zeros_like(s)
        return ExactMoments(z, var, z.copy(), "Thvar (theory.mean_angle_variance)")
    from .moments import nonlinear_moments

    nm = nonlinear_moments(s, params)
    return ExactMoments(nm.Theta_mean, nm.Theta_var, nm.Theta_m3, "theory.nonlinear_moments")


@dataclass(frozen=True)
class EnsembleSummary:
    """What `ensemble_statistics` returns (arrays over the requested s)."""

    s: np.ndarray
    n_paths: int
    moments: MomentSummary
    exact: ExactMoments
    hist_edges: np.ndarray  # (len(s), bins + 1)
    hist_counts: np.ndarray  # (len(s), bins), int64, over all paths
    hist_outside: np.ndarray  # (len(s),), int64: paths outside the histogram range
    samples: np.ndarray  # the first rows of Theta, (min(kept, n_paths), len(s))
    diagnostics: EngineDiagnostics

    @property
    def z_var(self) -> np.ndarray:
        """(ensemble var - exact var) / SE, 0 where the SE is 0."""
        se = self.moments.var_se
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(se > 0, (self.moments.var - self.exact.var) / se, 0.0)


def check_ensemble_size(
    engine: FastEngine | DiffraxEngine,
    params: ModelParams,
    s: Sequence[float] | np.ndarray,
    n_paths: int,
    *,
    seed: int = 0,
) -> EngineDiagnostics:
    """Refuse (`ValueError` naming n_paths) an ensemble beyond `MAX_PATHS` paths or
    `MAX_PATH_STEPS` path-steps; else return the engine's diagnostics for it (grid,
    chunks).  Cheap: nothing is simulated.
    """
    n = check_n_paths(n_paths)
    if n > MAX_PATHS:
        raise ValueError(
            f"n_paths={n:.3g} exceeds the limit {MAX_PATHS:.0e} paths "
            "(about a day of CPU time at ~1e6 paths/s; memory is not the limit)"
        )
    diag = engine.diagnostics(params, s, n, seed=seed)
    work = n * max(diag.total_steps, 1)
    if work > MAX_PATH_STEPS:
        raise ValueError(
            f"n_paths={n:.3g} x {diag.total_steps} steps per path = {work:.3g} path-steps "
            f"exceeds the limit {MAX_PATH_STEPS:.0e} (about a day of CPU time at ~1e8 "
            "path-steps/s): use fewer paths or a larger dt"
        )
    return diag


def ensemble_statistics(
    params: ModelParams,
    s: Sequence[float] | np.ndarray,
    n_paths: int,
    *,
    seed: int,
    engine: FastEngine | DiffraxEngine | None = None,
    bins: int = 80,
    keep_samples: int = 1_000_000,
    range_sd: float = 6.0,
    progress: bool | None = None,
) -> EnsembleSummary:
    """Simulate an ensemble and summarise Theta(s) chunk by chunk (memory independent of
    `n_paths`: a few engine chunks plus `keep_samples` rows).

    **Arguments:**

    - `params`, `s` (sorted lengths), `n_paths`, `seed`: as `simulate_paths`.
    - `engine`: a `FastEngine` (default `FastEngine()`) or `DiffraxEngine`.
    - `bins`: histogram bins per s, over exact mean +- `range_sd` exact sd (where the exact
      variance is 0: the first chunk's sd, else 1).
    - `keep_samples`: rows of Theta kept as samples (the first ones).

    Reference: `Thdef`; exact moments from `Thvar` (b = 0) or `theory.nonlinear_moments`.
    """
    engine = FastEngine() if engine is None else engine
    if not isinstance(keep_samples, int | np.integer) or keep_samples < 0:
        raise ValueError(f"keep_samples must be an integer >= 0, got {keep_samples!r}")
    diag = check_ensemble_size(engine, params, s, n_paths, seed=seed)
    s_arr = np.asarray(s, dtype=np.float64)
    exact = exact_theta_moments(params, s_arr)
    n_s = len(s_arr)
    mom = MomentAccumulator(n_s)
    hist: HistogramAccumulator | None = None
    kept: list[np.ndarray] = []
    n_kept = 0
    for chunk in engine.chunks(params, s_arr, n_paths, seed=seed, progress=progress):
        x = chunk.Theta
        if hist is None:
            sd = np.sqrt(np.maximum(exact.var, 0.0))
            sd = np.where(sd > 0, sd, np.std(x, axis=0))
            sd = np.where(sd > 0, sd, 1.0)
            hist = HistogramAccumulator(
                exact.mean - range_sd * sd, exact.mean + range_sd * sd, bins
            )
        mom.add(x)
        hist.add(x)
        if n_kept < keep_samples:
            take = x[: keep_samples - n_kept].copy()
            kept.append(take)
            n_kept += take.shape[0]
    assert hist is not None
    samples = np.concatenate(kept) if kept else np.empty((0, n_s))
    return EnsembleSummary(
        s=s_arr,
        n_paths=mom.n,
        moments=mom.summary(),
        exact=exact,
        hist_edges=hist.edges,
        hist_counts=hist.counts,
        hist_outside=hist.outside,
        samples=samples,
        diagnostics=diag,
    )
