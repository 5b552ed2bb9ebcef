"""Exact transition coefficients of the fast engine (`ou`, `thcor`, `cou2`).

Per interval k between requested lengths, with step h_k:

- the exact linear propagator theta <- e^{-a h} theta, I <- I + (1 - e^{-a h})/a theta;
- the exact OU step of phi: phi <- e^{-c h} phi + sd_phi z;
- the weights of the forcing -b int k(u) phi(u)^2 du against the kernels of theta and I,
  with phi^2 replaced by its conditional mean given the step's end points (OU bridge);
- the exact Gaussian noise of (theta, I) over the whole interval (two normals).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..params import ModelParams

__all__ = ["StepCoefficients", "forcing_weights", "ou_integrated_cov", "step_coefficients"]

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(32)
# Below this c h the OU-bridge weights use sinh ratios as printed (and keep their bits);
# above, an exponential form that cannot overflow.
_SINH_SAFE = 20.0


def ou_integrated_cov(a: float, d1: float, L: float) -> tuple[float, float, float]:
    """Covariance of the noise part of (theta, I) after a length L (exact, `ou`).

    X = sqrt(2) D1 int_0^L e^{-a(L-u)} dW, Y = sqrt(2) D1 int_0^L (1 - e^{-a(L-u)})/a dW:
    Var X = D1^2 (1 - e^{-2aL}) / a, Cov = D1^2 (1 - e^{-aL})^2 / a^2,
    Var Y = 2 D1^2 / a^3 (aL - 2(1 - e^{-aL}) + (1 - e^{-2aL})/2)   (series for small aL).
    """
    x = a * L
    e1 = -math.expm1(-x)
    e2 = -math.expm1(-2 * x)
    vx = d1 * d1 * e2 / a
    cxy = d1 * d1 * e1 * e1 / (a * a)
    if x < 1e-2:
        bracket = x**3 / 3 - x**4 / 4 + 7 * x**5 / 60 - x**6 / 24 + 31 * x**7 / 2520
    else:
        bracket = x - 2 * e1 + e2 / 2
    vy = 2 * d1 * d1 * bracket / a**3
    return vx, cxy, vy


def forcing_weights(a: float, c: float, d2: float, h: float) -> np.ndarray:
    """Weights of int_0^h k(u) E[phi(u)^2 | phi(0)=p0, phi(h)=p1] du for the two kernels.

    Returns w[2, 4]: row 0 for k = e^{-a(h-u)} (theta), row 1 for k = (1-e^{-a(h-u)})/a (I);
    the integral is w0 p0^2 + w1 p0 p1 + w2 p1^2 + w3.  OU bridge: mean
    A(u) p0 + B(u) p1 with A = sinh(c(h-u))/sinh(ch), B = sinh(cu)/sinh(ch), variance
    v(u) = (D2^2/c)(1 - e^{-2cu})(1 - e^{-2c(h-u)})/(1 - e^{-2ch}).  32-point
    Gauss-Legendre quadrature.
    """
    u = 0.5 * h * (_GL_NODES + 1.0)
    wq = 0.5 * h * _GL_WEIGHTS
    ch = c * h
    if ch < _SINH_SAFE:
        A = np.sinh(c * (h - u)) / np.sinh(ch)
        B = np.sinh(c * u) / np.sinh(ch)
    else:
        # sinh overflows for c h > ~710 (inf / inf = NaN): the same ratios as
        # e^{-cu} (1 - e^{-2c(h-u)}) / (1 - e^{-2ch}), which cannot overflow
        den = np.expm1(-2 * ch)
        A = np.exp(-c * u) * np.expm1(-2 * c * (h - u)) / den
        B = np.exp(-c * (h - u)) * np.expm1(-2 * c * u) / den
    v = (d2 * d2 / c) * np.expm1(-2 * c * u) * np.expm1(-2 * c * (h - u)) / (-np.expm1(-2 * ch))
    k_theta = np.exp(-a * (h - u))
    k_int = -np.expm1(-a * (h - u)) / a
    out = np.empty((2, 4))
    for row, k in enumerate((k_theta, k_int)):
        out[row, 0] = np.sum(wq * k * A * A)
        out[row, 1] = np.sum(wq * k * 2 * A * B)
        out[row, 2] = np.sum(wq * k * B * B)
        out[row, 3] = np.sum(wq * k * v)
    return out


class StepCoefficients(NamedTuple):
    """Per-interval coefficients (arrays of length K, the number of requested s).

    Passed whole to the numba kernels (a namedtuple of arrays).
    """

    n_steps: np.ndarray  # int64: steps in the interval
    decay_theta: np.ndarray  # e^{-a h}
    int_theta: np.ndarray  # (1 - e^{-a h}) / a
    decay_phi: np.ndarray  # e^{-c h}
    sd_phi: np.ndarray  # sd of the OU step of phi
    wforce: np.ndarray  # (K, 2, 4): forcing weights times (-b), rows theta, I
    sd_noise_theta: np.ndarray  # sd of the interval noise X of theta
    noise_int_x: np.ndarray  # Cov(X, Y) / sd_X: the part of I's noise driven by X
    sd_noise_int: np.ndarray  # sd of Y given X


def step_coefficients(p: ModelParams, n_steps: np.ndarray, h: np.ndarray) -> StepCoefficients:
    """The exact coefficients for every interval (see the module docstring)."""
    K = len(n_steps)
    cols = np.zeros((7, K))
    wforce = np.zeros((K, 2, 4))
    for k in range(K):
        if n_steps[k] == 0:
            continue
        hk = float(h[k])
        L = hk * n_steps[k]
        cols[0, k] = math.exp(-p.a * hk)
        cols[1, k] = -math.expm1(-p.a * hk) / p.a
        cols[2, k] = math.exp(-p.c * hk)
        cols[3, k] = math.sqrt(p.phi_eq2 * -math.expm1(-2 * p.c * hk))
        if p.b != 0.0:
            wforce[k] = -p.b * forcing_weights(p.a, p.c, p.delta2, hk)
        vx, cxy, vy = ou_integrated_cov(p.a, p.delta1, L)
        if vx > 0:
            sx = math.sqrt(vx)
            cols[4:7, k] = (sx, cxy / sx, math.sqrt(max(vy - cxy * cxy / vx, 0.0)))
    return StepCoefficients(
        n_steps.astype(np.int64),
        *(cols[i].copy() for i in range(4)),
        wforce,
        *(cols[i].copy() for i in range(4, 7)),
    )
