"""Predicted distributions of the mean angle Theta(s) and the 3D comparison law (`figgauss`).

- b = 0 (`ou`): Theta(s) is Gaussian with mean 0 and variance `Thvar`
  (`theory.mean_angle_variance`), for every s.
- b != 0 (`cou1`/`cou2`, beyond the paper): the law is skewed and not known in closed form;
  it is represented by a smooth density estimate of an SDE ensemble (`theory.simulate_paths`)
  together with its exact mean, variance and third central moment
  (`theory.nonlinear_moments`).
- The law compared with 3D simulations (`figgauss`): the 3D angle Theta between the main
  bridge axis and the vertical is positive, and the paper compares the data with the
  positive half of a Gaussian after dividing out the sin(Theta) Jacobian, i.e.

      p(Theta) = sin(Theta) exp(-Theta^2 / (2 sigma^2)) / Z(sigma),   0 < Theta <= upper.

  Choice (the paper is silent): the support is (0, pi/2] by default, because the angle
  between an undirected axis and a direction cannot exceed pi/2; `upper` can be set to pi.
  Z(sigma) = int_0^upper sin(t) exp(-t^2/(2 sigma^2)) dt is evaluated by `scipy.integrate.quad`.
- Length law of linear bridges (`fexp`) and survival S(s): re-exported from
  `theory.closed_forms` (`length_distribution`, `survival`, `length_density`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .closed_forms import length_density as length_density
from .closed_forms import length_distribution as length_distribution
from .closed_forms import mean_angle_variance
from .closed_forms import survival as survival
from .params import ModelParams

__all__ = [
    "ThetaDistribution",
    "gaussian_theta_pdf",
    "predicted_theta_distributions",
    "sin_half_gaussian_norm",
    "sin_half_gaussian_pdf",
    "sin_half_gaussian_cdf",
    "sample_sin_half_gaussian",
    "SinHalfGaussianFit",
    "fit_sin_half_gaussian_mle",
    "fit_sin_half_gaussian_histogram",
    "length_distribution",
    "survival",
    "length_density",
]

HALF_PI = 0.5 * math.pi


# ---------------------------------------------------------------------------------------------
# Theta(s) in the 1D model
# ---------------------------------------------------------------------------------------------


def gaussian_theta_pdf(x: np.ndarray | float, s: float, *, params: ModelParams) -> np.ndarray:
    """Exact pdf of Theta(s) for b = 0: N(0, <Theta^2>(s)) with the variance `Thvar`.

    Raises ValueError if `params.b != 0` (the law is then not Gaussian).
    """
    if params.b != 0.0:
        raise ValueError(
            "gaussian_theta_pdf: params.b must be 0 (the law is Gaussian only for b=0)"
        )
    var = float(
        mean_angle_variance(
            float(s), a=params.a, sigma_eq2=params.sigma_eq2, sigma0_2=params.sigma0_2
        )
    )
    x = np.asarray(x, dtype=np.float64)
    if var == 0.0:
        raise ValueError(f"gaussian_theta_pdf: <Theta^2>({s}) = 0, the law is a point mass")
    return np.exp(-0.5 * x * x / var) / math.sqrt(2 * math.pi * var)


@dataclass(frozen=True)
class ThetaDistribution:
    """Predicted law of Theta(s) at one length s.

    `mean`, `var`, `m3` are exact (`Thvar` for b = 0, `nonlinear_moments` otherwise).
    `gaussian` is True for b = 0, where `pdf` is the exact Gaussian; for b != 0 `pdf` is a
    Gaussian kernel density estimate (`scipy.stats.gaussian_kde`, Scott's bandwidth unless
    `bw_method` was given) of the ensemble `samples`.
    """

    s: float
    mean: float
    var: float
    m3: float
    gaussian: bool
    samples: np.ndarray | None = field(default=None, repr=False, compare=False)
    bw_method: str | float | None = None
    _kde: Any = field(default=None, repr=False, compare=False)

    @property
    def skewness(self) -> float:
        return self.m3 / self.var**1.5 if self.var > 0 else 0.0

    def pdf(self, x: np.ndarray | float) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        if self.gaussian:
            return np.exp(-0.5 * (x - self.mean) ** 2 / self.var) / math.sqrt(
                2 * math.pi * self.var
            )
        if self.samples is None:
            raise ValueError("ThetaDistribution.pdf: no ensemble samples for b != 0")
        if self._kde is None:  # built once, on first use (frozen: set via object.__setattr__)
            from scipy import stats

            object.__setattr__(self, "_kde", stats.gaussian_kde(self.samples, self.bw_method))
        return self._kde(x.ravel()).reshape(x.shape)


def predicted_theta_distributions(
    params: ModelParams,
    s: Sequence[float] | np.ndarray,
    *,
    samples: np.ndarray | None = None,
    n_paths: int = 20000,
    seed: int = 0,
    method: str = "fast",
    dt: float = 0.01,
    max_kde_samples: int = 20000,
    bw_method: str | float | None = None,
) -> list[ThetaDistribution]:
    """Predicted laws of Theta(s) at each s: exact Gaussian (b = 0) or KDE + exact moments.

    **Arguments:**

    - `params`, `s`: model and lengths.
    - `samples`: optional ensemble Theta of shape (n, len(s)) (e.g. `simulate_paths(...).Theta`);
      for b != 0 and `samples=None` an ensemble of `n_paths` paths is simulated with
      (`seed`, `method`, `dt`).
    - `max_kde_samples`: the KDE uses at most this many samples (the first ones), since
      evaluating a KDE costs O(samples) per point.
    - `bw_method`: passed to `scipy.stats.gaussian_kde`.

    Reference: `Thvar` (b = 0); for b != 0 the exact moments of `theory.nonlinear_moments`.
    """
    s_arr = np.atleast_1d(np.asarray(s, dtype=np.float64))
    if params.b == 0.0:
        var = np.asarray(
            mean_angle_variance(
                s_arr, a=params.a, sigma_eq2=params.sigma_eq2, sigma0_2=params.sigma0_2
            ),
            dtype=np.float64,
        )
        return [
            ThetaDistribution(float(sk), 0.0, float(v), 0.0, True)
            for sk, v in zip(s_arr, var, strict=True)
        ]
    from .moments import nonlinear_moments

    mom = nonlinear_moments(s_arr, **params.moment_kwargs())
    if samples is None:
        from .sde import simulate_paths

        samples = simulate_paths(
            params, s_arr, n_paths, seed=seed, method=method, dt=dt, progress=False
        ).Theta
    samples = np.asarray(samples, dtype=np.float64)
    if samples.ndim != 2 or samples.shape[1] != s_arr.size:
        raise ValueError(
            f"predicted_theta_distributions: samples must have shape (n, {s_arr.size}), "
            f"got {samples.shape}"
        )
    out = []
    for k, sk in enumerate(s_arr):
        col = np.ascontiguousarray(samples[:max_kde_samples, k])
        out.append(
            ThetaDistribution(
                float(sk),
                float(mom.Theta_mean[k]),
                float(mom.Theta_var[k]),
                float(mom.Theta_m3[k]),
                False,
                col,
                bw_method,
            )
        )
    return out


# ---------------------------------------------------------------------------------------------
# the 3D comparison law (figgauss): p(Theta) ~ sin(Theta) exp(-Theta^2 / (2 sigma^2))
# ---------------------------------------------------------------------------------------------


def _check_sigma(sigma: float) -> float:
    sigma = float(sigma)
    if not (math.isfinite(sigma) and sigma > 0):
        raise ValueError(f"sigma must be a finite number > 0, got {sigma!r}")
    return sigma


def _check_upper(upper: float) -> float:
    upper = float(upper)
    if not (0 < upper <= math.pi):
        raise ValueError(f"upper must lie in (0, pi], got {upper!r}")
    return upper


def sin_half_gaussian_norm(sigma: float, *, upper: float = HALF_PI) -> float:
    """Z(sigma) = int_0^upper sin(t) exp(-t^2 / (2 sigma^2)) dt (`figgauss`), by quad."""
    sigma = _check_sigma(sigma)
    upper = _check_upper(upper)
    from scipy import integrate

    val, _ = integrate.quad(
        lambda t: math.sin(t) * math.exp(-0.5 * t * t / sigma**2),
        0.0,
        upper,
        epsabs=0.0,
        epsrel=1e-12,
        limit=200,
    )
    return val


def sin_half_gaussian_pdf(
    theta: np.ndarray | float, sigma: float, *, upper: float = HALF_PI
) -> np.ndarray:
    """Normalised pdf sin(Theta) exp(-Theta^2/(2 sigma^2)) / Z(sigma) on (0, upper] (`figgauss`).

    Zero outside the support.  See the module docstring for the choice of `upper`.
    """
    z = sin_half_gaussian_norm(sigma, upper=upper)
    t = np.asarray(theta, dtype=np.float64)
    inside = (t > 0) & (t <= upper)
    return np.where(inside, np.sin(t) * np.exp(-0.5 * t * t / sigma**2) / z, 0.0)


def sin_half_gaussian_cdf(
    theta: np.ndarray | float, sigma: float, *, upper: float = HALF_PI
) -> np.ndarray:
    """CDF of `sin_half_gaussian_pdf` (quad per point; for tests and KS statistics)."""
    z = sin_half_gaussian_norm(sigma, upper=upper)
    t = np.clip(np.asarray(theta, dtype=np.float64), 0.0, upper)
    from scipy import integrate

    f = np.vectorize(
        lambda x: integrate.quad(
            lambda u: math.sin(u) * math.exp(-0.5 * u * u / sigma**2), 0.0, x, epsrel=1e-12
        )[0]
    )
    return f(t) / z


def sample_sin_half_gaussian(
    n: int, sigma: float, *, seed: int, upper: float = HALF_PI
) -> np.ndarray:
    """Exact samples of `sin_half_gaussian_pdf` by rejection.

    Proposal: the Rayleigh law t exp(-t^2/(2 sigma^2)) truncated to (0, upper] (sampled by
    inverse transform), accepted with probability sin(t)/t <= 1.  Seeded numpy Generator.
    """
    sigma = _check_sigma(sigma)
    upper = _check_upper(upper)
    if int(n) != n or n < 0:
        raise ValueError(f"n must be a non-negative integer, got {n!r}")
    rng = np.random.default_rng(seed)
    q_max = -math.expm1(-0.5 * upper**2 / sigma**2)  # Rayleigh CDF at upper
    out = np.empty(int(n))
    filled = 0
    while filled < n:
        m = max(int(1.3 * (n - filled)) + 16, 64)
        u = rng.random(m) * q_max
        t = sigma * np.sqrt(-2.0 * np.log1p(-u))
        t = t[t > 0]
        keep = t[rng.random(t.size) * t <= np.sin(t)]
        take = min(keep.size, int(n) - filled)
        out[filled : filled + take] = keep[:take]
        filled += take
    return out


@dataclass(frozen=True)
class SinHalfGaussianFit:
    """Fitted sigma of the `figgauss` law with its standard error.

    `method` is "mle" (SE from the observed information) or "histogram" (the paper's
    procedure; SE from the weighted least-squares covariance).  `sigma2` = sigma^2 is the
    quantity comparable with <Theta^2> of the 1D model (`Thvar`).
    """

    sigma: float
    stderr: float
    method: str
    n: int
    upper: float

    @property
    def sigma2(self) -> float:
        return self.sigma**2


def _check_angles(theta: np.ndarray, upper: float) -> np.ndarray:
    t = np.asarray(theta, dtype=np.float64).ravel()
    if t.size < 2:
        raise ValueError("need at least 2 angles to fit")
    if not np.all(np.isfinite(t)) or np.any(t <= 0) or np.any(t > upper):
        raise ValueError(f"angles must be finite and in (0, {upper}]")
    return t


def fit_sin_half_gaussian_mle(theta: np.ndarray, *, upper: float = HALF_PI) -> SinHalfGaussianFit:
    """Maximum-likelihood sigma of `sin_half_gaussian_pdf` for positive angles (`figgauss`).

    log L(sigma) = -sum t_i^2 / (2 sigma^2) - n log Z(sigma) + const; maximised by bounded
    scalar minimisation; standard error 1/sqrt(-d^2 log L / d sigma^2) (observed
    information, central finite difference with step 1e-4 sigma).
    """
    upper = _check_upper(upper)
    t = _check_angles(theta, upper)
    n = t.size
    sum_t2 = float(np.sum(t * t))

    def nll(sig: float) -> float:
        return sum_t2 / (2 * sig * sig) + n * math.log(sin_half_gaussian_norm(sig, upper=upper))

    rms = math.sqrt(sum_t2 / n)
    from scipy import optimize

    res = optimize.minimize_scalar(
        nll, bounds=(0.05 * rms, 20 * rms + 1.0), method="bounded", options={"xatol": 1e-10 * rms}
    )
    sig = float(res.x)
    h = 1e-4 * sig
    d2 = (nll(sig + h) - 2 * nll(sig) + nll(sig - h)) / (h * h)
    se = 1.0 / math.sqrt(d2) if d2 > 0 else math.inf
    return SinHalfGaussianFit(sig, se, "mle", n, upper)


def fit_sin_half_gaussian_histogram(
    theta: np.ndarray, *, bins: int | np.ndarray = 18, upper: float = HALF_PI
) -> SinHalfGaussianFit:
    """The paper's procedure (`figgauss`): histogram / sin(Theta), least squares on the log.

    The normalised histogram h_j of the angles is divided by sin(t_j) at the bin centres;
    log(h_j / sin t_j) = log A - t_j^2 / (2 sigma^2) is fitted by weighted linear least
    squares in t_j^2 with weights count_j (var of log h_j ~ 1/count_j, Poisson); empty
    bins are skipped.  Choice: 18 equal bins on (0, upper] (5 degrees for upper = pi/2,
    the paper's azimuthal bin size).  SE of sigma by propagating the slope's LS error.
    Note the bin-centre rule biases sigma by O(bin width^2); the MLE has no such bias.
    """
    upper = _check_upper(upper)
    t = _check_angles(theta, upper)
    counts, edges = np.histogram(t, bins=bins, range=(0.0, upper))
    centres = 0.5 * (edges[1:] + edges[:-1])
    widths = np.diff(edges)
    ok = counts > 0
    if ok.sum() < 3:
        raise ValueError("fit_sin_half_gaussian_histogram: fewer than 3 non-empty bins")
    dens = counts[ok] / (t.size * widths[ok])
    y = np.log(dens / np.sin(centres[ok]))
    x = centres[ok] ** 2
    w = counts[ok].astype(np.float64)
    X = np.column_stack([np.ones_like(x), x])
    WX = X * w[:, None]
    cov = np.linalg.inv(X.T @ WX)
    beta = cov @ (WX.T @ y)
    slope = beta[1]
    if slope >= 0:
        raise ValueError("fit_sin_half_gaussian_histogram: non-negative slope, no Gaussian decay")
    sig = math.sqrt(-1.0 / (2 * slope))
    # residual-scaled covariance (chi^2 / dof) if the Poisson weights under-estimate scatter
    dof = max(int(ok.sum()) - 2, 1)
    chi2 = float(np.sum(w * (y - X @ beta) ** 2))
    scale = max(chi2 / dof, 1.0)
    se_slope = math.sqrt(cov[1, 1] * scale)
    se = se_slope * sig**3  # |d sigma / d slope| = sigma^3
    return SinHalfGaussianFit(sig, se, "histogram", int(t.size), upper)
