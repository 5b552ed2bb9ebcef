"""Goodness of fit shared by the estimators: Pearson chi^2 of counts with pooled bins, the
chi^2 of a weighted least-squares fit, and the weighted straight line of the log-log fits."""

from __future__ import annotations

import numpy as np
from scipy import stats

from .results import Quality


def pooled_chi2(
    observed: np.ndarray, expected: np.ndarray, *, n_params: int, min_expected: float = 5.0
) -> Quality:
    """Pearson chi^2 of counts, adjacent bins pooled (left to right) until each expects >= 5.

    dof = (pooled bins) - 1 - n_params (the total is fixed by the normalisation).
    """
    observed = np.asarray(observed, dtype=np.float64)
    expected = np.asarray(expected, dtype=np.float64)
    obs_p, exp_p = [], []
    o_acc = e_acc = 0.0
    for o, e in zip(observed, expected, strict=True):
        o_acc += o
        e_acc += e
        if e_acc >= min_expected:
            obs_p.append(o_acc)
            exp_p.append(e_acc)
            o_acc = e_acc = 0.0
    if e_acc > 0 or o_acc > 0:
        if exp_p:
            obs_p[-1] += o_acc
            exp_p[-1] += e_acc
        else:
            obs_p.append(o_acc)
            exp_p.append(e_acc)
    obs_p = np.array(obs_p)
    exp_p = np.array(exp_p)
    dof = len(obs_p) - 1 - n_params
    chi2 = float(np.sum((obs_p - exp_p) ** 2 / np.where(exp_p > 0, exp_p, np.inf)))
    p = float(stats.chi2.sf(chi2, dof)) if dof > 0 else float("nan")
    return Quality(f"Pearson chi2 (pooled bins, expected >= {min_expected:g})", chi2, dof, p)


def _lsq_quality(resid_over_sigma: np.ndarray, n_params: int) -> Quality:
    chi2 = float(np.sum(resid_over_sigma**2))
    dof = resid_over_sigma.size - n_params
    p = float(stats.chi2.sf(chi2, dof)) if dof > 0 else float("nan")
    return Quality("weighted least-squares chi2", chi2, dof, p)


def _weighted_line(x: np.ndarray, y: np.ndarray, sy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted straight-line fit y = c0 + c1 x; returns (coef, cov) with absolute sigmas."""
    w = 1.0 / sy**2
    A = np.stack([np.ones_like(x), x], axis=1)
    cov = np.linalg.inv(A.T @ (A * w[:, None]))
    coef = cov @ (A.T @ (w * y))
    return coef, cov
