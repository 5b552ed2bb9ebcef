"""bridgestat.theory: the stochastic model of bridge orientation (Mehta, Barker & Luck 2004).

Public API (explicit re-exports only; see each module for the equation it implements).
`import theory` loads numpy and the package's own modules only: sympy (symbolic
derivations, the moment hierarchy), scipy and JAX/numba (SDE engines) are imported by the
functions that use them.  The symbolic derivations are re-exported lazily for that reason.
"""

from typing import TYPE_CHECKING, Any

# isort: split
# --- closed forms, symbolic derivations, exact moments ---
from .closed_forms import alpha_from_p as alpha_from_p
from .closed_forms import length_density as length_density
from .closed_forms import length_distribution as length_distribution
from .closed_forms import length_mean as length_mean
from .closed_forms import link_angle_correlation as link_angle_correlation
from .closed_forms import link_angle_variance as link_angle_variance
from .closed_forms import mean_angle_variance as mean_angle_variance
from .closed_forms import mean_angle_variance_asymptote as mean_angle_variance_asymptote
from .closed_forms import mean_angle_variance_stationary as mean_angle_variance_stationary
from .closed_forms import survival as survival
from .closed_forms import vertical_extension_variance as vertical_extension_variance
from .moments import NonlinearMoments as NonlinearMoments
from .moments import NonlinearStationary as NonlinearStationary
from .moments import moment_equations as moment_equations
from .moments import nonlinear_moments as nonlinear_moments
from .moments import nonlinear_stationary as nonlinear_stationary
from .moments import stationary_moments_symbolic as stationary_moments_symbolic

# isort: split
# --- SDE integration and predicted distributions ---
from .distributions import SinHalfGaussianFit as SinHalfGaussianFit
from .distributions import ThetaDistribution as ThetaDistribution
from .distributions import fit_sin_half_gaussian_histogram as fit_sin_half_gaussian_histogram
from .distributions import fit_sin_half_gaussian_mle as fit_sin_half_gaussian_mle
from .distributions import gaussian_theta_pdf as gaussian_theta_pdf
from .distributions import predicted_theta_distributions as predicted_theta_distributions
from .distributions import sample_sin_half_gaussian as sample_sin_half_gaussian
from .distributions import sin_half_gaussian_cdf as sin_half_gaussian_cdf
from .distributions import sin_half_gaussian_norm as sin_half_gaussian_norm
from .distributions import sin_half_gaussian_pdf as sin_half_gaussian_pdf
from .ensemble import EnsembleSummary as EnsembleSummary
from .ensemble import ExactMoments as ExactMoments
from .ensemble import HistogramAccumulator as HistogramAccumulator
from .ensemble import MomentAccumulator as MomentAccumulator
from .ensemble import MomentSummary as MomentSummary
from .ensemble import ensemble_statistics as ensemble_statistics
from .ensemble import exact_theta_moments as exact_theta_moments
from .params import ModelParams as ModelParams
from .sde import DiffraxEngine as DiffraxEngine
from .sde import EngineDiagnostics as EngineDiagnostics
from .sde import FastEngine as FastEngine
from .sde import PathChunk as PathChunk
from .sde import SDEPaths as SDEPaths
from .sde import simulate_paths as simulate_paths

# isort: split
# --- lazily re-exported (sympy) ---
if TYPE_CHECKING:  # re-exported lazily (sympy): see __getattr__
    from .symbolic import check_derivations as check_derivations
    from .symbolic import derivations as derivations
    from .symbolic import printed_forms as printed_forms

_LAZY = {"check_derivations": "symbolic", "derivations": "symbolic", "printed_forms": "symbolic"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
