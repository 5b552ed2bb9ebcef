"""What an estimator returns: `Fit` (parameters, analytic errors, quality), `Quality`
(chi^2, dof, p-value) and `Estimate` (a number with its bootstrap error, as it goes into the
table); `FitError` when an estimator cannot run on the data given."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

#: chi^2 p-value under which a fit is flagged as poor (reported, never hidden)
POOR_FIT_P_VALUE = 1e-3


class FitError(ValueError):
    """An estimator could not run on the data given (too few points, degenerate data)."""


@dataclasses.dataclass(frozen=True)
class Quality:
    """Goodness of fit: chi^2 (or a stated statistic), its degrees of freedom and p-value."""

    statistic: str
    chi2: float
    dof: int
    p_value: float

    @property
    def reduced(self) -> float:
        """chi^2 / dof (nan where dof <= 0)."""
        return self.chi2 / self.dof if self.dof > 0 else float("nan")

    def is_poor(self, threshold: float = POOR_FIT_P_VALUE) -> bool:
        return bool(np.isfinite(self.p_value) and self.p_value < threshold)

    def to_dict(self) -> dict[str, Any]:
        return {
            "statistic": self.statistic,
            "chi2": _f(self.chi2),
            "dof": int(self.dof),
            "chi2_per_dof": _f(self.reduced),
            "p_value": _f(self.p_value),
        }


def _f(x: Any) -> float | None:
    """JSON-friendly float (None for nan/inf)."""
    x = float(x)
    return x if math.isfinite(x) else None


@dataclasses.dataclass(frozen=True)
class Fit:
    """One estimator's result on one data set.

    - `params`: fitted values by name.
    - `stderr`: analytic standard errors by name (Fisher information / covariance).
    - `quality`: goodness of fit.
    - `n_used`: samples (or points) the fit used.
    - `method`: what was done, in words (truncation, range, weights).
    - `extra`: anything the figures need (histograms, fitted curve inputs).
    - `at_bound`: names of parameters that ended on a bound of a bounded fit (the
      data did not constrain them there; their analytic errors mean nothing).
    """

    params: dict[str, float]
    stderr: dict[str, float]
    quality: Quality
    n_used: int
    method: str
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)
    at_bound: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class Estimate:
    """A number with its uncertainty and fit quality, as it goes into the table.

    ``stderr`` is the bootstrap standard error over configurations where a bootstrap
    was run (``stderr_bootstrap``), else the analytic one (``stderr_analytic``).
    ``n_boot_failed`` counts bootstrap replicates on which the estimator failed.
    ``poor_fit`` is set when the chi^2 p-value is below `POOR_FIT_P_VALUE`, or when
    the parameter ended on a bound of its fit (``at_bound``; said in ``notes``).
    """

    name: str
    value: float
    stderr: float
    method: str
    quality: Quality | None = None
    poor_fit: bool = False
    n_used: int = 0
    stderr_analytic: float = float("nan")
    stderr_bootstrap: float = float("nan")
    n_boot: int = 0
    n_boot_failed: int = 0
    notes: str = ""
    at_bound: bool = False

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "value": _f(self.value),
            "stderr": _f(self.stderr),
            "stderr_analytic": _f(self.stderr_analytic),
            "stderr_bootstrap": _f(self.stderr_bootstrap),
            "n_boot": int(self.n_boot),
            "n_boot_failed": int(self.n_boot_failed),
            "method": self.method,
            "quality": self.quality.to_dict() if self.quality is not None else None,
            "poor_fit": bool(self.poor_fit),
            "n_used": int(self.n_used),
            "notes": self.notes,
            "at_bound": bool(self.at_bound),
        }

    @classmethod
    def missing(cls, name: str, reason: str) -> Estimate:
        """An estimate that could not be made, with the reason (reported, not hidden)."""
        return cls(name=name, value=float("nan"), stderr=float("nan"), method="", notes=reason)
