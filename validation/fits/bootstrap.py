"""Bootstrap over configurations: `ConfigBootstrap` (resamples drawn once, stratified by
volume fraction) and `bootstrap_fit`, which turns a `Fit` and its replicates into `Estimate`s."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from .results import Estimate, Fit, FitError


class ConfigBootstrap:
    """Bootstrap over configurations: resample configurations with replacement.

    Draws are made once at construction (``n_boot`` replicates, numpy Generator from
    ``seed``), so every estimator using the same object sees the same resamples and
    joint quantities (a common fit across volume fractions) stay coherent. With
    ``strata`` (one label per configuration, e.g. the target Phi) configurations are
    resampled within each stratum, keeping the number per stratum fixed.

    **Arguments:**

    - `configs`: the configuration labels (unique).
    - `strata`: optional stratum label per configuration.
    - `n_boot`: number of replicates B (0 disables the bootstrap).
    - `seed`: seed of the numpy Generator.
    """

    def __init__(
        self,
        configs: Sequence[Any] | np.ndarray,
        *,
        strata: Sequence[Any] | np.ndarray | None = None,
        n_boot: int = 200,
        seed: int = 0,
    ) -> None:
        configs = np.asarray(configs)
        if configs.ndim != 1 or configs.size == 0:
            raise ValueError("ConfigBootstrap: configs must be a non-empty 1-D sequence")
        if np.unique(configs).size != configs.size:
            raise ValueError("ConfigBootstrap: configs must be unique labels")
        if int(n_boot) < 0:
            raise ValueError(f"ConfigBootstrap: n_boot must be >= 0, got {n_boot}")
        if strata is None:
            strata = np.zeros(configs.size, dtype=np.int64)
        strata = np.asarray(strata)
        if strata.shape != configs.shape:
            raise ValueError("ConfigBootstrap: strata must have one label per configuration")
        self.configs = configs
        self.strata = strata
        self.n_boot = int(n_boot)
        self.seed = int(seed)
        rng = np.random.default_rng(seed)
        groups = [configs[strata == s] for s in np.unique(strata)]
        self.draws: list[np.ndarray] = [
            np.concatenate([rng.choice(g, size=g.size, replace=True) for g in groups])
            for _ in range(self.n_boot)
        ]

    def row_indices(self, row_configs: np.ndarray) -> list[np.ndarray]:
        """For a table whose rows carry configuration labels, the row indices of each replicate.

        A configuration drawn k times contributes its rows k times; rows whose
        configuration is not among ``configs`` never appear.
        """
        row_configs = np.asarray(row_configs)
        order = np.argsort(row_configs, kind="stable")
        sorted_labels = row_configs[order]
        out = []
        for draw in self.draws:
            starts = np.searchsorted(sorted_labels, draw, side="left")
            stops = np.searchsorted(sorted_labels, draw, side="right")
            counts = stops - starts
            total = int(counts.sum())
            if total == 0:
                out.append(np.zeros(0, dtype=np.int64))
                continue
            offsets = np.cumsum(counts) - counts
            idx = np.repeat(starts - offsets, counts) + np.arange(total)
            out.append(order[idx])
        return out


def bootstrap_fit(
    fitter: Callable[[Mapping[str, np.ndarray]], Fit],
    data: Mapping[str, np.ndarray],
    boot: ConfigBootstrap | None,
    *,
    config_key: str = "config",
    names: Mapping[str, str] | None = None,
    notes: str = "",
) -> tuple[dict[str, Estimate], Fit, np.ndarray]:
    """Run ``fitter`` on ``data`` and on each bootstrap replicate of its configurations.

    ``data`` maps column names to equal-length arrays, one of them (``config_key``)
    the configuration label of each row. Returns the estimates by parameter name
    (renamed through ``names``), the full-data `Fit`, and the replicate values, shape
    ``(B, n_params)`` with nan where the estimator failed on a replicate (counted in
    ``n_boot_failed``). The bootstrap standard error is the sample standard deviation
    (ddof = 1) of the successful replicates.
    """
    fit = fitter(data)
    keys = list(fit.params)
    reps = np.full((0 if boot is None else boot.n_boot, len(keys)), np.nan)
    if boot is not None and boot.n_boot > 0:
        rows = boot.row_indices(np.asarray(data[config_key]))
        for b, idx in enumerate(rows):
            sub = {k: np.asarray(v)[idx] for k, v in data.items()}
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    rf = fitter(sub)
                reps[b] = [rf.params.get(k, np.nan) for k in keys]
            except (FitError, ValueError, RuntimeError, FloatingPointError):
                pass
    return _estimates_from(fit, reps, names=names, notes=notes), fit, reps


def _estimates_from(
    fit: Fit, reps: np.ndarray, *, names: Mapping[str, str] | None = None, notes: str = ""
) -> dict[str, Estimate]:
    out = {}
    for j, k in enumerate(fit.params):
        col = reps[:, j] if reps.size else np.zeros(0)
        ok = col[np.isfinite(col)]
        se_b = float(np.std(ok, ddof=1)) if ok.size >= 2 else float("nan")
        se_a = float(fit.stderr.get(k, np.nan))
        name = (names or {}).get(k, k)
        bound = k in fit.at_bound
        note = notes
        if bound:
            note = (note + "; " if note else "") + (
                f"{k} = {fit.params[k]:g} is at a bound of the fit: not constrained by the data"
            )
        out[name] = Estimate(
            name=name,
            value=float(fit.params[k]),
            stderr=se_b if np.isfinite(se_b) else se_a,
            method=fit.method,
            quality=fit.quality,
            poor_fit=fit.quality.is_poor() or bound,
            at_bound=bound,
            n_used=fit.n_used,
            stderr_analytic=se_a,
            stderr_bootstrap=se_b,
            n_boot=int(reps.shape[0]),
            n_boot_failed=int(reps.shape[0] - ok.size),
            notes=note,
        )
    return out
