"""Estimators with uncertainties for the bridge statistics of the paper.

Every estimator here is a pure function of numpy arrays that returns a `Fit`: its
parameters, analytic standard errors (Fisher information or the least-squares
covariance), the fit quality (chi^2 / dof with its p-value) and a `poor_fit` flag.
`ConfigBootstrap` resamples **configurations** with replacement (bridges of one
configuration are correlated, so they are resampled together; stratified by volume
fraction when several are analysed together) and `bootstrap_fit` turns a `Fit` and
its bootstrap replicates into `Estimate`s, whose ``stderr`` is the bootstrap standard
deviation (the analytic one is kept beside it).

Estimators by law (module; paper's figure labels in brackets):

- `exponential`: `fit_geometric_mle`, `fit_geometric_lsq`, the length law `fexp`
  f_n = (1 - p) p^n of linear bridges [figflin];
- `power_law`: `fit_power_mle`, `fit_power_lsq`, the size law `fpower` f_n ~ n^-tau of all
  bridges [figfall];
- `power_law`: `fit_diameter_exponent`, R_n ~ n^nu, `nudef` [figrlin: against n - 1; figrall:
  against n for n > 5], also used for the vertical / horizontal extents (`zed`);
- `orientation`: `fit_half_gaussian_sin`, sigma^2 of the half-Gaussian after dividing out the
  sin(Theta) Jacobian [figgauss]; `angle_variance_profile` does it per n;
- `orientation`: `fit_thvar`, sigma_eq^2, a (and sigma_0^2) from <Theta^2>(n) with `Thvar`
  (stationary term or the full form) [figvar];
- `azimuth`: `azimuth_flatness`, deviation per 5-degree bin and a chi^2 test;
- `base_extension`: `base_extension_distributions`, `fit_exponential_tail` [fig8];
- `sizes`: `size_histogram`, `size_profile`, and `complex_dominance_size`, the size from
  which complex bridges dominate;
- `means`: `fit_mean`, a per-configuration mean (Z, Phi, fraction of spheres in bridges);
- `nonlinear`: `fit_nonlinear_moments`, the nonlinear model (b != 0) on the moments of Theta(n)
  [fignonlin, beyond the paper].

The result types live in `results` (`Fit`, `Quality`, `Estimate`, `FitError`), the
bootstrap in `bootstrap`, the shared chi^2 tests in `goodness`.

`validation.analysis.analyse` runs them all on a bridge catalogue.

The formulas of the model (`Thvar`, the sin-times-half-Gaussian law) come from
`theory`; nothing here re-implements them.
"""

# isort: split
from .azimuth import azimuth_flatness as azimuth_flatness
from .base_extension import base_extension_distributions as base_extension_distributions
from .base_extension import fit_exponential_tail as fit_exponential_tail
from .bootstrap import ConfigBootstrap as ConfigBootstrap
from .bootstrap import _estimates_from as _estimates_from
from .bootstrap import bootstrap_fit as bootstrap_fit
from .exponential import fit_geometric_lsq as fit_geometric_lsq
from .exponential import fit_geometric_mle as fit_geometric_mle
from .goodness import _lsq_quality as _lsq_quality
from .goodness import _weighted_line as _weighted_line
from .goodness import pooled_chi2 as pooled_chi2
from .means import fit_mean as fit_mean
from .nonlinear import angle_central_moments as angle_central_moments
from .nonlinear import fit_nonlinear_moments as fit_nonlinear_moments
from .orientation import angle_variance_profile as angle_variance_profile
from .orientation import fit_half_gaussian_sin as fit_half_gaussian_sin
from .orientation import fit_thvar as fit_thvar
from .orientation import raw_angle_moments as raw_angle_moments
from .orientation import s_of_n as s_of_n
from .power_law import fit_diameter_exponent as fit_diameter_exponent
from .power_law import fit_power_lsq as fit_power_lsq
from .power_law import fit_power_mle as fit_power_mle
from .results import POOR_FIT_P_VALUE as POOR_FIT_P_VALUE
from .results import Estimate as Estimate
from .results import Fit as Fit
from .results import FitError as FitError
from .results import Quality as Quality
from .sizes import _as_int_sizes as _as_int_sizes
from .sizes import _log_frequencies as _log_frequencies
from .sizes import complex_dominance_size as complex_dominance_size
from .sizes import size_histogram as size_histogram
from .sizes import size_profile as size_profile
