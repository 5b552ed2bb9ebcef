"""Time-series statistics of a chain's per-cycle observables: the integrated
autocorrelation time (Sokal's automatic windowing), block-means standard errors and the
detection of the steady state (two-window test on the residuals about each window's
line). Pure functions of the series, so a resumed chain decides exactly as an
uninterrupted one."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np


def _autocov_fft(x: np.ndarray) -> np.ndarray:
    n = x.size
    f = np.fft.rfft(x - x.mean(), n=2 * n)
    acov = np.fft.irfft(f * np.conjugate(f))[:n] / n
    return acov


def autocorrelation_time(
    x: Any, *, c: float = 5.0, return_window: bool = False
) -> float | tuple[float, int]:
    """Integrated autocorrelation time ``tau = 1 + 2 sum_{t=1}^{M} rho(t)`` of a series.

    The window M is chosen by Sokal's automatic windowing: the smallest M with
    ``M >= c * tau(M)`` (``c = 5`` by default). With this convention independent samples
    have tau = 1 and the variance of the mean of N samples is ``sigma^2 tau / N``; an
    AR(1) series ``x_t = a x_{t-1} + noise`` has tau = (1 + a) / (1 - a). The statistical
    error is about ``tau * sqrt(2 (2M + 1) / N)`` (Madras & Sokal 1988); reliable estimates
    need N >~ 50 tau. If no window satisfies the rule (series too short) the estimate at
    the largest window is returned. A constant series returns 1.

    **Arguments:**

    - `x`: 1-D series (at least 4 finite values).
    - `c`: Sokal's window constant.
    - `return_window`: also return M.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1 or x.size < 4:
        raise ValueError(f"autocorrelation_time: need a 1-D series of >= 4 values, got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("autocorrelation_time: series contains NaN or inf")
    if not (np.isfinite(c) and c > 0):
        raise ValueError(f"autocorrelation_time: c must be positive, got {c}")
    acov = _autocov_fft(x)
    if acov[0] <= 0:
        return (1.0, 0) if return_window else 1.0
    rho = acov / acov[0]
    taus = 2.0 * np.cumsum(rho) - 1.0  # taus[M] = 1 + 2 sum_{t=1}^{M} rho(t)
    ok = np.arange(taus.size) >= c * taus
    m = int(np.argmax(ok)) if np.any(ok) else taus.size - 1
    tau = float(max(taus[m], 1e-12))
    return (tau, m) if return_window else tau


def block_mean_error(
    x: Any, *, tau: float | None = None, min_blocks: int = 5
) -> tuple[float, float, int]:
    """Mean and standard error of a correlated series by block (batch) means.

    Blocks are ``ceil(2 tau)`` long (tau from `autocorrelation_time` when not given), so
    block means are nearly independent; if that leaves fewer than `min_blocks` blocks the
    series is cut into `min_blocks` blocks instead. Returns ``(mean, standard error,
    number of blocks)``; the error is the standard deviation of the block means over
    ``sqrt(blocks)``. Values past the last full block are dropped from the error (not from
    the mean)."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1 or x.size < 2 * min_blocks:
        raise ValueError(
            f"block_mean_error: need a 1-D series of >= {2 * min_blocks} values, got {x.shape}"
        )
    if tau is None:
        tau = float(autocorrelation_time(x))
    b = max(1, math.ceil(2.0 * tau))
    nb = x.size // b
    if nb < min_blocks:
        nb = min_blocks
        b = x.size // nb
    means = x[: nb * b].reshape(nb, b).mean(axis=1)
    return float(x.mean()), float(means.std(ddof=1) / math.sqrt(nb)), int(nb)


def _as_series_matrix(series: Any) -> tuple[list[str], np.ndarray]:
    if isinstance(series, Mapping):
        names = list(series.keys())
        arr = np.array([np.asarray(series[k], dtype=np.float64) for k in names])
    else:
        arr = np.asarray(series, dtype=np.float64)
        if arr.ndim == 1:
            arr = arr[None, :]
        names = [str(i) for i in range(arr.shape[0])]
    if arr.ndim != 2:
        raise ValueError("detect_steady_state: series must be 1-D, 2-D or a mapping of 1-D")
    if not np.all(np.isfinite(arr)):
        raise ValueError("detect_steady_state: series contains NaN or inf")
    return names, arr


def _windows_agree(x: np.ndarray, t: int, window: int, z: float) -> bool:
    a = x[t - 2 * window : t - window]
    b = x[t - window : t]
    ma, mb = a.mean(), b.mean()
    # fluctuations from the residuals about each window's least-squares line: neither a
    # step between the windows nor a drift inside them may pass for noise or for slow
    # correlation (which would widen the error bar and let a drift through)
    u = np.arange(window) - 0.5 * (window - 1)
    ra = a - ma - u * (u @ (a - ma)) / (u @ u)
    rb = b - mb - u * (u @ (b - mb)) / (u @ u)
    resid = np.concatenate([ra, rb])
    if not np.any(np.abs(resid) > 1e-12 * max(1.0, abs(ma))):
        return bool(abs(ma - mb) <= 1e-12 * max(1.0, abs(ma)))
    tau = max(1.0, float(autocorrelation_time(resid)))
    var = float(resid @ resid) / (2 * window - 4)
    se = math.sqrt(2.0 * var * tau / window)
    return bool(abs(ma - mb) <= z * se)


def detect_steady_state(
    series: Any,
    *,
    window: int = 20,
    z: float = 2.0,
    confirm: int | None = None,
    start: int | None = None,
) -> int | None:
    """First time ``t`` (number of values consumed) at which the series looks stationary.

    At each ``t >= 2 window`` the last two windows ``[t - 2W, t - W)`` and ``[t - W, t)``
    are compared: their means must agree within ``z`` standard errors of the difference,
    ``se^2 = 2 var tau / W``, with the variance and the integrated autocorrelation time
    (`autocorrelation_time`) of the residuals about each window's least-squares line
    (so that a drift inside the windows cannot inflate the error bar). Every
    observable (rows of a 2-D array or values of a mapping, e.g. ``{"phi": ..., "Z":
    ...}``) must pass at the same t. Returns that t (everything before it is warm-up),
    or ``None`` if no t qualifies.

    The test must hold at `confirm` consecutive times ``t - confirm + 1 .. t`` (default
    ``window // 2``): a single two-window t-test at level ~5 % (z = 2) is passed by
    chance now and then by a drift of a few standard errors when it is repeated after
    every cycle; requiring a run of passes suppresses that. A stationary series is
    detected after about ``2 window + confirm`` values. `start` skips earlier times.
    """
    window = int(window)
    if window < 3:
        raise ValueError(f"detect_steady_state: window must be >= 3, got {window}")
    if not (np.isfinite(z) and z > 0):
        raise ValueError(f"detect_steady_state: z must be positive, got {z}")
    confirm = max(1, window // 2) if confirm is None else int(confirm)
    if confirm < 1:
        raise ValueError(f"detect_steady_state: confirm must be >= 1, got {confirm}")
    _, arr = _as_series_matrix(series)
    first = 2 * window + confirm - 1
    t0 = first if start is None else max(first, int(start))
    for t in range(t0, arr.shape[1] + 1):
        if all(
            _windows_agree(row, u, window, z) for u in range(t - confirm + 1, t + 1) for row in arr
        ):
            return t
    return None
