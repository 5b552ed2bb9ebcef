"""Exact moments of the nonlinear model (b != 0): beyond the paper.

The coupled equations `cou1`, `cou2` with white noises normalised as in `white`
(<eta_i(s) eta_j(s')> = 2 delta_ij delta(s - s')), together with dI = theta ds
(so that the mean angle of `Thdef` is Theta(s) = I(s)/s), form the Ito system

    dtheta = (-a theta - b phi^2) ds + sqrt(2) Delta_1 dW_1
    dphi   = -c phi ds               + sqrt(2) Delta_2 dW_2
    dI     = theta ds

with generator  L = (-a theta - b phi^2) d_theta - c phi d_phi + theta d_I
                    + Delta_1^2 d_theta^2 + Delta_2^2 d_phi^2.

Applied to a monomial theta^i phi^j I^k of weight w = 2i + j + 2k (theta and I weigh 2,
phi weighs 1), L gives monomials of weight w (drift) and w - 2, w - 4 (diffusion), so the
moment equations dm/ds = A m close order by order.  Within one weight the couplings
theta^i -> theta^{i-1} phi^2 and I^k -> theta I^{k-1} strictly lower q = i + 2k, so A is
triangular (eigenvalues -(a i + c j)): the linear ODE has the exact solution
m(s) = exp(A s) m(0), which is what `nonlinear_moments` evaluates (there is no need for a
generic closed form, which would be singular at resonances such as a = 2c).

Numerics.  Given phi, theta and I are linear in (theta_0, W_1): theta = e^{-as} theta_0 +
(OU noise) + F with the forcing F = -b int_0^s e^{-a(s-u)} phi(u)^2 du, independent of
the Gaussian part (likewise I).  So the variances are the linear ones (`thcor` at s = s',
`Thvar`, from `theory.closed_forms`) plus Var F, and the mean and third cumulant are
those of F; the hierarchy is propagated for F alone (Delta_1 = 0, theta_0 = 0), which
keeps the third moments accurate at small s (m3 ~ s^3 would otherwise be formed from
E[theta^3] ~ 3 sigma_0^2 E[F] ~ s).  Central moments of F are formed from raw moments
of theta' = theta - mu and I' = I - mu s (the same kind of closed system, with an extra
constant drift -a mu), for mu = 0 and for the stationary mean mu = -b Delta_2^2/(a c),
taking per s the shift nearer to the mean: this keeps the cancellation in
m3 - 3 m1 m2 + 2 m1^3 small both for short bridges (mean ~ 0) and long ones (mean -> mu;
without the shift the raw moments of I grow like (mu s)^3).  The
matrix is balanced (`scipy.linalg.matrix_balance`) and exp(A s) m(0) is evaluated as
exp(A r) [Taylor series on vectors, relative accuracy even for s -> 0] followed by the
binary powers exp(A 2^k h) for the integer part s = n h + r: a few matrix-matrix products
for a whole array of s values.  Accuracy is float64 round-off (tests: against `Thvar` at
b = 0 to 1e-12, and against `scipy.integrate.solve_ivp` of the same ODE).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .closed_forms import link_angle_variance, mean_angle_variance
from .params import ModelParams, resolve_params

__all__ = [
    "NonlinearMoments",
    "NonlinearStationary",
    "moment_equations",
    "nonlinear_moments",
    "nonlinear_stationary",
    "stationary_moments_symbolic",
]


# The symbolic hierarchy lives in `theory.hierarchy` (sympy, imported on first use).  Its
# symbols and helpers stay reachable as attributes of this module.
_HIERARCHY_NAMES = frozenset(
    ("a", "b", "c", "delta1", "delta2", "mu", "theta", "phi", "I", "TARGETS")
    + ("generator", "weight")
)


def __getattr__(name: str) -> Any:
    if name in _HIERARCHY_NAMES:
        from . import hierarchy

        return getattr(hierarchy, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def moment_equations(targets: tuple[tuple[int, int, int], ...] | None = None):
    """The closed moment hierarchy d m/ds = A m (derived with sympy from the generator).

    Returns `(monomials, A)`: the exponents (i, j, k) of E[theta'^i phi^j I'^k] -- the
    closure of `targets` (default: the first three powers of theta' and I') under the
    generator, ordered so that A is lower triangular -- and the sympy matrix A in the
    symbols a, b, c, Delta_1, Delta_2, mu.  See `theory.hierarchy`.
    """
    from . import hierarchy

    return hierarchy.moment_equations() if targets is None else hierarchy.moment_equations(targets)


def stationary_moments_symbolic() -> dict[str, Any]:
    """Stationary mean, variance and third central moment of theta, and the rate of
    Var Theta(s) ~ rate / s, as sympy closed forms (see `theory.hierarchy`)."""
    from . import hierarchy

    return hierarchy.stationary_moments_symbolic()


def _gaussian_raw_moments(mean: float, var: float, order: int) -> np.ndarray:
    """E[X^n], n = 0..order, for X ~ N(mean, var).

    Recursion m_n = mean m_{n-1} + (n - 1) var m_{n-2}.
    """
    m = np.zeros(order + 1)
    m[0] = 1.0
    if order >= 1:
        m[1] = mean
    for n in range(2, order + 1):
        m[n] = mean * m[n - 1] + (n - 1) * var * m[n - 2]
    return m


def _propagate(A: np.ndarray, x0: np.ndarray, s: np.ndarray, *, taylor_terms: int = 30):
    """exp(A s_l) x0 for every s_l (shape (n, len(s))), exactly up to round-off.

    exp(A s) = exp(A r) exp(A h)^q with s = q h + r, 0 <= r < h, h ||A|| <= 1/2: the
    first factor is a Taylor polynomial in r acting on precomputed A^n x0 (keeps relative
    accuracy of components that vanish like s^n as s -> 0), the second the binary powers
    of exp(A h) selected bit by bit (one batched product per bit).
    """
    import scipy.linalg as sla

    _, (scale, _) = sla.matrix_balance(A, permute=False, separate=True)
    B = (A * scale[None, :]) / scale[:, None]  # D^-1 A D
    y0 = x0 / scale
    norm = float(np.max(np.sum(np.abs(B), axis=1)))
    h = 0.5 / norm if norm > 0 else 1.0
    q = np.floor(s / h)
    r = s - q * h
    # Taylor part: sum_n r^n / n! B^n y0  (terms: (1/2)^31 / 31! < 1e-43, negligible)
    v = y0.copy()
    coef = np.ones_like(r)
    y = np.outer(v, coef)
    for n in range(1, taylor_terms + 1):
        v = B @ v
        coef = coef * r / n
        y += np.outer(v, coef)
    # integer part: bits of q
    qi = q.astype(np.int64)
    nbits = int(qi.max()).bit_length() if qi.size else 0
    if nbits:
        P = sla.expm(B * h)
        for bit in range(nbits):
            sel = ((qi >> bit) & 1).astype(bool)
            if sel.any():
                y[:, sel] = P @ y[:, sel]
            if bit + 1 < nbits:
                P = P @ P
    return y * scale[:, None]


@dataclass(frozen=True)
class NonlinearMoments:
    """Exact mean, variance and third central moment of theta(s) and Theta(s) = I(s)/s.

    Arrays over the requested arc lengths `s`.  At s = 0, Theta takes its limit theta_0.
    """

    s: np.ndarray
    theta_mean: np.ndarray
    theta_var: np.ndarray
    theta_m3: np.ndarray
    Theta_mean: np.ndarray
    Theta_var: np.ndarray
    Theta_m3: np.ndarray

    @property
    def theta_skewness(self) -> np.ndarray:
        return self.theta_m3 / self.theta_var**1.5

    @property
    def Theta_skewness(self) -> np.ndarray:
        return self.Theta_m3 / self.Theta_var**1.5


@dataclass(frozen=True)
class NonlinearStationary:
    """Stationary (s -> infinity) statistics of the nonlinear model.

    `theta_mean`, `theta_var`, `theta_m3`: of the link angle; `Theta_var_rate` = 2 D:
    Var Theta(s) ~ 2 D / s with D = int_0^inf Cov(theta(0), theta(tau)) dtau
    = (Delta_1^2 + b^2 Delta_2^4 / c^3) / a^2 (reduces to `thas` at b = 0); Theta_mean
    tends to theta_mean.
    """

    theta_mean: float
    theta_var: float
    theta_m3: float
    Theta_var_rate: float


def _model(
    where: str, params: ModelParams | None, kw: dict[str, Any], defaults: dict[str, Any]
) -> ModelParams:
    """The `ModelParams` given, or one built from the keywords (validated once, there)."""
    p = resolve_params(where, params, kw, tuple(k for k in kw if k not in defaults))
    if p is not None:
        return p
    return ModelParams(**{**kw, **{k: v for k, v in defaults.items() if kw[k] is None}})


def nonlinear_moments(
    s: Any,
    params: ModelParams | None = None,
    *,
    a: float | None = None,
    b: float | None = None,
    c: float | None = None,
    delta1: float | None = None,
    delta2: float | None = None,
    sigma0_2: float | None = None,
    phi0_var: float | None = None,
) -> NonlinearMoments:
    """Exact moments of the nonlinear model `cou1`, `cou2` (beyond the paper).

    Mean, variance and third central moment of the link angle theta(s) and of the mean
    angle Theta(s) = (1/s) int_0^s theta (`Thdef`), from the exact solution of the closed
    moment hierarchy (see the module docstring).  At b = 0 `Theta_var` is `Thvar` with
    sigma_eq^2 = Delta_1^2 / a.

    Initial conditions (the paper's, extended): theta_0 ~ N(0, sigma0_2) independent of
    phi_0 ~ N(0, phi0_var); I(0) = 0.

    **Arguments:**
    - `s`: arc lengths >= 0 (any shape; the result arrays have the same shape).
    - `params`: a `ModelParams`, or else the keywords below (not both).
    - `a` (> 0), `b` (any sign), `c` (> 0): rates and coupling of `cou1`, `cou2`.
    - `delta1`, `delta2` (>= 0): noise amplitudes Delta_1, Delta_2 (`white`).
    - `sigma0_2` (>= 0): variance of theta_0.
    - `phi0_var` (>= 0): variance of phi_0; default Delta_2^2 / c (phi stationary).
    """
    kw = dict(a=a, b=b, c=c, delta1=delta1, delta2=delta2, sigma0_2=sigma0_2, phi0_var=phi0_var)
    p = _model("nonlinear_moments", params, kw, {"phi0_var": None})
    a_, b_, c_, d1, d2 = p.a, p.b, p.c, p.delta1, p.delta2
    sigma0_2, phi0_var = p.sigma0_2, p.phi0_var
    s_arr = np.asarray(s, dtype=float)
    if np.any(np.isnan(s_arr)):
        raise ValueError("s must not contain NaN")
    if np.any(s_arr < 0):
        raise ValueError(f"s (arc length) must be >= 0, got min {np.min(s_arr)!r}")
    if not np.all(np.isfinite(s_arr)):
        raise ValueError("s must be finite (use nonlinear_stationary for s -> infinity)")
    shape = s_arr.shape
    sf = s_arr.ravel()

    mu_st = -b_ * d2**2 / (a_ * c_)
    from .hierarchy import numeric_system

    monomials, A_fn = numeric_system()
    idx = {m: n for n, m in enumerate(monomials)}
    max_i = max(m[0] for m in monomials)
    max_j = max(m[1] for m in monomials)
    ph0 = _gaussian_raw_moments(0.0, phi0_var, max_j)
    pos = sf > 0
    sp_ = np.where(pos, sf, 1.0)

    def central(mu_: float):
        """Mean, variance, third central moment of the forcing parts F, F_I / s, shift mu_."""
        # delta1 = 0 and theta_0 = 0: the hierarchy of the forcing part alone
        A = np.asarray(A_fn(a_, b_, c_, 0.0, d2, mu_), dtype=float)
        th0 = _gaussian_raw_moments(-mu_, 0.0, max_i)  # theta'_0 = 0 - mu
        x0 = np.array([th0[i] * ph0[j] if k == 0 else 0.0 for i, j, k in monomials])
        X = _propagate(A, x0, sf)
        t1, t2, t3 = (X[idx[(n, 0, 0)]] for n in (1, 2, 3))
        J1, J2, J3 = (X[idx[(0, 0, n)]] / sp_**n for n in (1, 2, 3))  # of Theta - mu
        return (
            (t1 + mu_, t2 - t1**2, t3 - 3 * t1 * t2 + 2 * t1**3),
            (J1 + mu_, J2 - J1**2, J3 - 3 * J1 * J2 + 2 * J1**3),
        )

    # theta is linear in (theta_0, W_1) given phi: theta = e^{-as} theta_0 + (OU noise) + F
    # with the forcing F = -b int e^{-a(s-u)} phi(u)^2 du independent of the Gaussian part
    # (likewise I).  Mean and third cumulant are those of F, the variance is the linear
    # one (`thcor` at s = s', `Thvar`) plus Var F.  Forming the central moments of F alone
    # avoids the cancellation of E[theta^3] ~ 3 sigma_0^2 E[F] ~ s against m3 ~ s^3.
    # Central moments from raw ones cancel like |mean - shift|^3 / m3: take, per s and per
    # variable, the shift (0 or the stationary mean) nearer to the mean at that s -- 0 for
    # short bridges (theta_0 has mean 0), mu_st for long ones.
    theta_stats, Theta_stats = central(0.0)
    if mu_st != 0.0:
        theta_st, Theta_st = central(mu_st)
        use = np.abs(theta_st[0] - mu_st) < np.abs(theta_stats[0])
        theta_stats = tuple(np.where(use, x, y) for x, y in zip(theta_st, theta_stats, strict=True))
        use = np.abs(Theta_st[0] - mu_st) < np.abs(Theta_stats[0])
        Theta_stats = tuple(np.where(use, x, y) for x, y in zip(Theta_st, Theta_stats, strict=True))
    lin = {"a": a_, "sigma_eq2": d1 * d1 / a_, "sigma0_2": sigma0_2}
    theta_mean, theta_var, theta_m3 = theta_stats
    theta_var = link_angle_variance(sf, **lin) + theta_var
    # s = 0: theta(0) = Theta(0) = theta_0 ~ N(0, sigma0_2), exactly
    Theta_mean = np.where(pos, Theta_stats[0], 0.0)
    Theta_var = np.where(pos, mean_angle_variance(sf, **lin) + Theta_stats[1], sigma0_2)
    Theta_m3 = np.where(pos, Theta_stats[2], 0.0)
    theta_mean = np.where(pos, theta_mean, 0.0)
    theta_var = np.where(pos, theta_var, sigma0_2)
    theta_m3 = np.where(pos, theta_m3, 0.0)

    def r(x):
        return np.reshape(x, shape)

    return NonlinearMoments(
        s=s_arr,
        theta_mean=r(theta_mean),
        theta_var=r(theta_var),
        theta_m3=r(theta_m3),
        Theta_mean=r(Theta_mean),
        Theta_var=r(Theta_var),
        Theta_m3=r(Theta_m3),
    )


def nonlinear_stationary(
    params: ModelParams | None = None,
    *,
    a: float | None = None,
    b: float | None = None,
    c: float | None = None,
    delta1: float | None = None,
    delta2: float | None = None,
) -> NonlinearStationary:
    """Stationary statistics of `cou1`, `cou2` (s -> infinity), from the exact hierarchy.

    E.g. <theta> = -b Delta_2^2 / (a c) and
    Var theta = Delta_1^2 / a + 2 b^2 Delta_2^4 / (a c^2 (a + 2 c)).
    See `NonlinearStationary` for the fields.
    """
    kw = dict(a=a, b=b, c=c, delta1=delta1, delta2=delta2, sigma0_2=None)
    p = _model("nonlinear_stationary", params, kw, {"sigma0_2": 0.0})  # sigma0_2: unused
    a_, b_, c_, d1, d2 = p.a, p.b, p.c, p.delta1, p.delta2
    from .hierarchy import stationary_fn

    keys, fn = stationary_fn()
    vals = fn(a_, b_, c_, d1, d2)
    return NonlinearStationary(**{k: float(v) for k, v in zip(keys, vals, strict=True)})
