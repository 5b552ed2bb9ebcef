"""Closed forms of the paper's linear theory (Mehta, Barker & Luck 2004, section 5).

Every function here evaluates a formula that `theory.symbolic` derives from the model
equations with sympy (and the tests check the two against each other):

- `link_angle_correlation`  -- eq. `thcor`, two-point function of the OU link angle (`ou`);
- `link_angle_variance`     -- the equal-point case of `thcor`;
- `mean_angle_variance`     -- eq. `Thvar`, variance of the mean angle Theta(s) (`Thdef`);
- `mean_angle_variance_stationary` -- the first (stationary) term of `Thvar`, which is what
  the paper fits in its figure `figvar` (sigma_eq^2 = 0.093, a = 0.55);
- `mean_angle_variance_asymptote`  -- eq. `thas`;
- `vertical_extension_variance`    -- eq. `zed`, <Z^2>(s) = s^2 <Theta^2>(s);
- `length_distribution`, `length_mean` -- eq. `fexp`;
- `survival`, `length_density`, `alpha_from_p` -- the continuum analogue of `fexp`.

Arrays in, arrays out.  The functions work on numpy arrays and, unchanged, on JAX arrays
(also under `jax.jit` / `jax.grad`): the array namespace is chosen from the inputs.  With
numpy inputs the parameters are validated and bad values raise `ValueError` naming the
parameter; inside a JAX trace the values are not concrete and are not checked.

Noise normalisation (eq. `white`): <eta(s) eta(s')> = 2 delta(s - s'), so that
sigma_eq^2 = Delta_1^2 / a.
"""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np

from .params import ModelParams, check_parameter, resolve_params

__all__ = [
    "alpha_from_p",
    "length_density",
    "length_distribution",
    "length_mean",
    "link_angle_correlation",
    "link_angle_variance",
    "mean_angle_variance",
    "mean_angle_variance_asymptote",
    "mean_angle_variance_stationary",
    "survival",
    "vertical_extension_variance",
]

ArrayLike = Any

# Below this value of x = a s the ratios in `Thvar` are evaluated from their Taylor
# series (cancellation in x - 1 + e^{-x} costs ~eps/x relative accuracy in the direct form).
_SERIES_X = 0.2
# g1(x) = (x - 1 + e^{-x}) / x^2 = sum_k (-x)^k / (k+2)!; 13 terms: truncation
# 0.2^13 / 15! < 1e-21, far below float64 round-off at x <= 0.2.
_G1_COEFFS = tuple((-1.0) ** k / math.factorial(k + 2) for k in range(13))
# g2(x) = (1 - e^{-x}) / x = sum_k (-x)^k / (k+1)!
_G2_COEFFS = tuple((-1.0) ** k / math.factorial(k + 1) for k in range(13))
# h(x) = 2 g1(x) - g2(x)^2 = (2x - 3 + 4 e^{-x} - e^{-2x}) / x^2, the variance of the
# integrated angle from a fixed start (no sigma_0 term); it vanishes like 2x/3, so
# 2 g1 - g2^2 evaluated as a difference loses ~eps/x.  Series
# h(x) = sum_{j>=1} (-1)^{j+1} (2^{j+2} - 4) x^j / (j+2)!  for x < _H_SERIES_X (30 terms:
# 2^32 1.2^30 / 32! < 1e-23), direct 2 (x - u - u^2/2) / x^2 with u = -expm1(-x) above.
_H_SERIES_X = 1.2
_H_COEFFS = tuple(
    0.0 if j == 0 else (-1.0) ** (j + 1) * (2.0 ** (j + 2) - 4.0) / math.factorial(j + 2)
    for j in range(31)
)


# ----------------------------------------------------------------------------- helpers
def _is_jax(x: Any) -> bool:
    jax = sys.modules.get("jax")
    return jax is not None and isinstance(x, jax.Array)


def _namespace(*args: Any):
    """numpy, or jax.numpy when any argument is a JAX array (or tracer)."""
    if any(_is_jax(x) for x in args):
        import jax.numpy as jnp

        return jnp
    return np


def _concrete(x: Any) -> np.ndarray | None:
    """`x` as a numpy array, or None for a JAX tracer (value unknown at trace time)."""
    if _is_jax(x):
        try:
            return np.asarray(x)
        except Exception:  # TracerArrayConversionError / ConcretizationTypeError
            return None
    return np.asarray(x, dtype=float)


def _check(name: str, value: Any, *, positive: bool = False, nonneg: bool = False) -> None:
    v = _concrete(value)
    if v is None:
        return
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and not np.all(v > 0):
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if nonneg and not np.all(v >= 0):
        raise ValueError(f"{name} must be >= 0, got {value!r}")


def _ou_params(
    where: str, params: Any, a: Any, sigma_eq2: Any, sigma0_2: Any, *, with_sigma0: bool = True
) -> tuple[Any, Any, Any]:
    """(a, sigma_eq^2, sigma_0^2) from a `ModelParams` or from the keywords, validated by
    the one validator `check_parameter` (arrays allowed; JAX tracers pass unchecked)."""
    names = ("a", "sigma_eq2", "sigma0_2") if with_sigma0 else ("a", "sigma_eq2")
    given = dict(zip(names, (a, sigma_eq2, sigma0_2), strict=False))
    p = resolve_params(where, params, given, names)
    if p is not None:
        return p.a, p.sigma_eq2, p.sigma0_2
    for name in names:
        check_parameter(name, given[name], scalar=False)
    return a, sigma_eq2, sigma0_2


def _check_s(name: str, s: Any) -> None:
    v = _concrete(s)
    if v is None:
        return
    if np.any(np.isnan(v)):
        raise ValueError(f"{name} must not contain NaN")
    if np.any(v < 0):
        raise ValueError(f"{name} (arc length) must be >= 0, got min {np.min(v)!r}")


def _poly(xp, coeffs: tuple[float, ...], x):
    acc = xp.zeros_like(x) + coeffs[-1]
    for c in coeffs[-2::-1]:
        acc = acc * x + c
    return acc


def _g1(xp, x):
    """(x - 1 + e^{-x}) / x^2, stable for all x >= 0 (limit 1/2 at x = 0, 0 at x = inf)."""
    small = x < _SERIES_X
    big = xp.isinf(x)
    xs = xp.where(small | big, 2.0, x)  # double-where: no 0/0 in either branch (JAX grads)
    direct = (xs + xp.expm1(-xs)) / (xs * xs)
    series = _poly(xp, _G1_COEFFS, xp.where(small, x, 0.0))
    return xp.where(small, series, xp.where(big, 0.0, direct))


def _g2(xp, x):
    """(1 - e^{-x}) / x, stable for all x >= 0 (limit 1 at x = 0, 0 at x = inf)."""
    small = x < _SERIES_X
    xs = xp.where(small, 1.0, x)
    direct = -xp.expm1(-xs) / xs
    series = _poly(xp, _G2_COEFFS, xp.where(small, x, 0.0))
    return xp.where(small, series, direct)


def _h(xp, x):
    """2 g1(x) - g2(x)^2 = (2x - 3 + 4 e^{-x} - e^{-2x}) / x^2 without cancellation."""
    small = x < _H_SERIES_X
    big = xp.isinf(x)
    xs = xp.where(small | big, 2.0, x)
    u = -xp.expm1(-xs)
    direct = 2.0 * (xs - u - 0.5 * u * u) / (xs * xs)
    series = _poly(xp, _H_COEFFS, xp.where(small, x, 0.0))
    return xp.where(small, series, xp.where(big, 0.0, direct))


def _float(xp, x):
    return xp.asarray(x, dtype=xp.float64) if xp is np else xp.asarray(x, dtype=float)


# ----------------------------------------------------------------------------- OU theory
def link_angle_correlation(
    s: ArrayLike,
    s2: ArrayLike,
    params: ModelParams | None = None,
    *,
    a: ArrayLike = None,
    sigma_eq2: ArrayLike = None,
    sigma0_2: ArrayLike = None,
) -> ArrayLike:
    """Two-point function of the link angle, eq. `thcor`.

    <theta(s) theta(s')> = sigma_eq^2 e^{-a|s - s'|} + (sigma_0^2 - sigma_eq^2) e^{-a(s + s')}

    for the Ornstein-Uhlenbeck link angle (`ou`) started from a Gaussian theta_0 of
    variance sigma_0^2 (zero mean).

    **Arguments:**
    - `s`, `s2`: arc lengths s, s' >= 0 (broadcast against each other).
    - `params`: a `ModelParams` (uses its a, sigma_eq2 = Delta_1^2/a, sigma0_2), or else
      the three keywords below (numbers or arrays; not both forms at once).
    - `a`: relaxation rate (> 0); the correlation length is xi = 1/a.
    - `sigma_eq2`: equilibrium variance sigma_eq^2 = Delta_1^2 / a (>= 0).
    - `sigma0_2`: variance of the initial angle sigma_0^2 (>= 0).
    """
    a, sigma_eq2, sigma0_2 = _ou_params("link_angle_correlation", params, a, sigma_eq2, sigma0_2)
    xp = _namespace(s, s2, a, sigma_eq2, sigma0_2)
    _check_s("s", s)
    _check_s("s2", s2)
    s = _float(xp, s)
    s2 = _float(xp, s2)
    decay = xp.exp(-a * xp.abs(s - s2))
    both = xp.exp(-a * (s + s2))
    # sigma_0^2 >= sigma_eq^2: a sum of non-negative terms, evaluated as printed.  Below,
    # the printed form cancels (sigma_eq^2 (e^{-a|s-s'|} - e^{-a(s+s')}) at small a s); it
    # equals sigma_eq^2 e^{-a|s-s'|} (1 - e^{-2a min(s,s')}) + sigma_0^2 e^{-a(s+s')}.
    printed = sigma_eq2 * decay + (sigma0_2 - sigma_eq2) * both
    positive = sigma_eq2 * decay * -xp.expm1(-2.0 * a * xp.minimum(s, s2)) + sigma0_2 * both
    return xp.where(sigma0_2 >= sigma_eq2, printed, positive)


def link_angle_variance(
    s: ArrayLike,
    params: ModelParams | None = None,
    *,
    a: ArrayLike = None,
    sigma_eq2: ArrayLike = None,
    sigma0_2: ArrayLike = None,
) -> ArrayLike:
    """Variance of the link angle, `thcor` at s = s':

    <theta^2>(s) = sigma_eq^2 + (sigma_0^2 - sigma_eq^2) e^{-2 a s}.

    **Arguments:** as `link_angle_correlation`.
    """
    a, sigma_eq2, sigma0_2 = _ou_params("link_angle_variance", params, a, sigma_eq2, sigma0_2)
    xp = _namespace(s, a, sigma_eq2, sigma0_2)
    _check_s("s", s)
    s = _float(xp, s)
    # as in `link_angle_correlation`: the printed form where it adds non-negative terms,
    # sigma_eq^2 (1 - e^{-2as}) + sigma_0^2 e^{-2as} (expm1, no cancellation) otherwise.
    printed = sigma_eq2 + (sigma0_2 - sigma_eq2) * xp.exp(-2.0 * a * s)
    positive = sigma_eq2 * -xp.expm1(-2.0 * a * s) + sigma0_2 * xp.exp(-2.0 * a * s)
    return xp.where(sigma0_2 >= sigma_eq2, printed, positive)


def mean_angle_variance(
    s: ArrayLike,
    params: ModelParams | None = None,
    *,
    a: ArrayLike = None,
    sigma_eq2: ArrayLike = None,
    sigma0_2: ArrayLike = None,
) -> ArrayLike:
    """Variance of the mean angle Theta(s) = (1/s) int_0^s theta (`Thdef`), eq. `Thvar`:

    <Theta^2>(s) = 2 sigma_eq^2 (a s - 1 + e^{-a s}) / (a s)^2
                   + (sigma_0^2 - sigma_eq^2) (1 - e^{-a s})^2 / (a s)^2.

    At s = 0 this returns the limit sigma_0^2 (Theta(0) = theta_0), at s = inf the limit
    0.  The ratios are evaluated from their Taylor series at small a s, and for
    sigma_0^2 < sigma_eq^2 the formula is regrouped into non-negative terms
    (sigma_0^2 g2^2 + sigma_eq^2 (2 g1 - g2^2), the bracket from its own series), so the
    result keeps float64 relative accuracy (a few ulp) for every a s in [0, inf] and
    every sigma_0^2 >= 0 (the printed form loses ~eps/(a s) when sigma_0^2 << sigma_eq^2).

    **Arguments:** as `link_angle_correlation`.
    """
    a, sigma_eq2, sigma0_2 = _ou_params("mean_angle_variance", params, a, sigma_eq2, sigma0_2)
    xp = _namespace(s, a, sigma_eq2, sigma0_2)
    _check_s("s", s)
    x = a * _float(xp, s)
    g2 = _g2(xp, x)
    # sigma_0^2 >= sigma_eq^2: the printed form adds non-negative terms.  Otherwise it
    # cancels (2 g1 - g2^2 -> 0 like 2 a s / 3); the same quantity is then
    # sigma_0^2 g2^2 + sigma_eq^2 h with h = 2 g1 - g2^2 evaluated without cancellation.
    printed = 2.0 * sigma_eq2 * _g1(xp, x) + (sigma0_2 - sigma_eq2) * g2 * g2
    positive = sigma0_2 * g2 * g2 + sigma_eq2 * _h(xp, x)
    return xp.where(sigma0_2 >= sigma_eq2, printed, positive)


def mean_angle_variance_stationary(
    s: ArrayLike,
    params: ModelParams | None = None,
    *,
    a: ArrayLike = None,
    sigma_eq2: ArrayLike = None,
) -> ArrayLike:
    """First (stationary) term of `Thvar`: 2 sigma_eq^2 (a s - 1 + e^{-a s}) / (a s)^2.

    This is the curve the paper fits to <Theta^2>(n) in figure `figvar` (it equals `Thvar`
    when sigma_0^2 = sigma_eq^2, i.e. a stationary initial angle).  Limit sigma_eq^2 at
    s = 0; stable for small a s as in `mean_angle_variance`.

    **Arguments:** `s` (>= 0), and `params` (a `ModelParams`) or `a` (> 0), `sigma_eq2` (>= 0).
    """
    a, sigma_eq2, _ = _ou_params(
        "mean_angle_variance_stationary", params, a, sigma_eq2, None, with_sigma0=False
    )
    xp = _namespace(s, a, sigma_eq2)
    _check_s("s", s)
    x = a * _float(xp, s)
    return 2.0 * sigma_eq2 * _g1(xp, x)


def mean_angle_variance_asymptote(
    s: ArrayLike,
    params: ModelParams | None = None,
    *,
    a: ArrayLike = None,
    sigma_eq2: ArrayLike = None,
) -> ArrayLike:
    """Large-s asymptote of `Thvar`, eq. `thas`: <Theta^2>(s) ~ 2 sigma_eq^2 / (a s).

    Diverges at s = 0 (returns inf there); meaningful for a s >> 1.
    """
    a, sigma_eq2, _ = _ou_params(
        "mean_angle_variance_asymptote", params, a, sigma_eq2, None, with_sigma0=False
    )
    xp = _namespace(s, a, sigma_eq2)
    _check_s("s", s)
    s = _float(xp, s)
    with np.errstate(divide="ignore"):
        return 2.0 * sigma_eq2 / (a * s)


def vertical_extension_variance(
    s: ArrayLike,
    params: ModelParams | None = None,
    *,
    a: ArrayLike = None,
    sigma_eq2: ArrayLike = None,
    sigma0_2: ArrayLike = None,
) -> ArrayLike:
    """<Z^2>(s) = s^2 <Theta^2>(s) for the vertical extension Z ~ s Theta(s), eq. `zed`.

    Exact within the small-angle model (`Thvar` times s^2); its large-s asymptote is
    2 sigma_eq^2 s / a = 2 (Delta_1 / a)^2 s (random-walk growth, Z_n ~ n^{1/2}).
    """
    a, sigma_eq2, sigma0_2 = _ou_params(
        "vertical_extension_variance", params, a, sigma_eq2, sigma0_2
    )
    xp = _namespace(s)
    v = mean_angle_variance(s, a=a, sigma_eq2=sigma_eq2, sigma0_2=sigma0_2)
    s = _float(xp, s)
    # s -> inf: s^2 <Theta^2> grows like 2 sigma_eq^2 s / a (inf, not inf * 0 = nan)
    at_inf = xp.isinf(s)
    s_fin = xp.where(at_inf, 1.0, s)
    out = xp.where(at_inf, xp.inf, s_fin * s_fin * v)
    return out


# ----------------------------------------------------------------------------- lengths
def _check_p(p: Any) -> None:
    v = _concrete(p)
    if v is None:
        return
    if not np.all((v > 0) & (v < 1)):
        raise ValueError(f"p must lie in the open interval (0, 1), got {p!r}")


def length_distribution(n: ArrayLike, p: float, *, n_min: int = 0) -> ArrayLike:
    """Length distribution of linear bridges, eq. `fexp`: f_n = (1 - p) p^(n - n_min).

    With the default `n_min = 0` this is exactly the paper's f_n = (1 - p) p^n, normalised
    over n = 0, 1, 2, ... (sum 1, mean p / (1 - p)).  The paper prints it without stating
    the support; since a real bridge has at least two spheres, `n_min` shifts the law so it
    is normalised over n >= n_min (f_n = 0 below).  The ratio f_{n+1}/f_n = p, the only
    thing the paper's fit (figure `figflin`) uses, does not depend on `n_min`.

    **Arguments:**
    - `n`: integer sizes (array); non-integer values raise ValueError.
    - `p`: probability that a bridge stays linear when a sphere is added, 0 < p < 1.
    - `n_min`: smallest size in the support (integer, default 0).
    """
    xp = _namespace(n, p)
    _check_p(p)
    if int(n_min) != n_min:
        raise ValueError(f"n_min must be an integer, got {n_min!r}")
    nv = _concrete(n)
    if nv is not None and np.any(nv != np.round(nv)):
        raise ValueError("n must be integer-valued")
    n = _float(xp, n)
    k = n - n_min
    inside = k >= 0
    # p^k = exp(k log p); k clipped to 0 outside the support so nothing overflows
    return xp.where(inside, (1.0 - p) * xp.exp(xp.where(inside, k, 0.0) * xp.log(p)), 0.0)


def length_mean(p: float, *, n_min: int = 0) -> float:
    """Mean of `fexp`: <n> = n_min + p / (1 - p)."""
    _check_p(p)
    return n_min + p / (1.0 - p)


def alpha_from_p(p: ArrayLike) -> ArrayLike:
    """Decay rate of the continuum survival law matching `fexp`: alpha = -ln p.

    (The tail sum of `fexp`, P(N >= n) = p^n, equals S(n) = e^{-alpha n}.)
    """
    xp = _namespace(p)
    _check_p(p)
    return -xp.log(p)


def survival(s: ArrayLike, alpha: float) -> ArrayLike:
    """Survival probability of a linear bridge to length s: S(s) = exp(-alpha s).

    Solution of dS/ds = -alpha S, S(0) = 1 (continuum analogue of `fexp`).

    **Arguments:** `s` (>= 0), `alpha` (> 0): disappearance rate per unit length.
    """
    xp = _namespace(s, alpha)
    _check_s("s", s)
    _check("alpha", alpha, positive=True)
    return xp.exp(-alpha * _float(xp, s))


def length_density(s: ArrayLike, alpha: float) -> ArrayLike:
    """Density of the length of linear bridges, f(s) = -dS/ds = alpha exp(-alpha s)."""
    xp = _namespace(s, alpha)
    _check_s("s", s)
    _check("alpha", alpha, positive=True)
    return alpha * xp.exp(-alpha * _float(xp, s))
