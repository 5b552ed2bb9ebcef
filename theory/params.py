"""Parameters of the coupled theta-phi model (`cou1`, `cou2`, `white`).

    dtheta = (-a theta - b phi^2) ds + Delta_1 sqrt(2) dW_1     (cou1)
    dphi   = -c phi ds              + Delta_2 sqrt(2) dW_2     (cou2)

with the paper's noise normalisation <eta_i(s) eta_j(s')> = 2 delta_ij delta(s - s')
(`white`), hence the sqrt(2).  The initial conditions are independent Gaussians:
theta_0 ~ N(0, sigma0_2) (the paper's sigma_0^2) and phi_0 ~ N(0, phi0_var), and the
integrated angle I(s) = int_0^s theta starts at I(0) = 0 (`Thdef`).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["ModelParams", "check_parameter", "resolve_params"]

# The one rule per model parameter: (condition, what the parameter is).  `ModelParams`,
# the closed forms, the moments and the engines all validate through `check_parameter`.
_RULES: dict[str, tuple[str, str]] = {
    "a": ("> 0", "relaxation rate of theta"),
    "b": ("real", "coupling of theta to phi^2"),
    "c": ("> 0", "relaxation rate of phi"),
    "delta1": (">= 0", "noise amplitude Delta_1"),
    "delta2": (">= 0", "noise amplitude Delta_2"),
    "sigma0_2": (">= 0", "variance of theta_0"),
    "phi0_var": (">= 0", "variance of phi_0"),
    "sigma_eq2": (">= 0", "equilibrium variance Delta_1^2 / a"),
}


def _concrete(value: Any) -> np.ndarray | None:
    """`value` as a float array, or None for a JAX tracer (no value at trace time)."""
    jax = sys.modules.get("jax")
    if jax is not None and isinstance(value, jax.Array):
        try:
            return np.asarray(value, dtype=float)
        except Exception:  # TracerArrayConversionError / ConcretizationTypeError
            return None
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"must be a real number, got {value!r}") from None


def check_parameter(name: str, value: Any, *, scalar: bool = True) -> Any:
    """Validate the model parameter `name` (the one validator of `cou1`/`cou2`'s parameters).

    **Arguments:**

    - `name`: one of a, b, c, delta1, delta2, sigma0_2, phi0_var, sigma_eq2.
    - `value`: a real number (Python or numpy scalar); with `scalar=False` also an array
      (every element checked) or a JAX tracer (not checked: no value at trace time).

    Returns `float(value)` when `scalar`, else `value` unchanged.  Raises `ValueError`
    whose message starts with the parameter's name and says the rule it breaks.
    """
    rule, meaning = _RULES[name]
    try:
        v = _concrete(value)
    except ValueError as exc:
        raise ValueError(f"{name} {exc}") from None
    if v is None:
        return value
    if scalar and v.ndim != 0:
        raise ValueError(f"{name} must be a real number, got {value!r}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if (rule == "> 0" and not np.all(v > 0)) or (rule == ">= 0" and not np.all(v >= 0)):
        raise ValueError(f"{name} must be {rule} ({meaning}), got {value!r}")
    return float(v) if scalar else value


@dataclass(frozen=True)
class ModelParams:
    """Immutable, validated parameters of `cou1`/`cou2`.

    **Arguments:**

    - `a`: relaxation rate of the link angle theta (> 0); xi = 1/a is the orientation
      correlation length of `thcor`.
    - `b`: coupling of theta to the density fluctuation phi^2 (any real; b = 0 is the
      linearised Ornstein-Uhlenbeck model `ou`).
    - `c`: relaxation rate of phi (> 0).
    - `delta1`, `delta2`: noise amplitudes Delta_1, Delta_2 (>= 0), normalised as in `white`.
    - `sigma0_2`: variance sigma_0^2 of the initial link angle theta_0 (>= 0).
    - `phi0_var`: variance of phi_0 (>= 0).  `None` (default) means the stationary value
      Delta_2^2 / c of `cou2`, so that phi is a stationary process.

    Derived: `sigma_eq2` = Delta_1^2 / a, the equilibrium link-angle variance of the paper;
    `phi_eq2` = Delta_2^2 / c; `phi0_var` is stored resolved (never `None`).

    Raises `ValueError` naming the offending parameter (`check_parameter`, the one
    validator).  This is what the closed forms (`params=`), `nonlinear_moments`, the
    predicted distributions and the SDE engines accept.
    """

    a: float
    b: float
    c: float
    delta1: float
    delta2: float
    sigma0_2: float
    phi0_var: float | None = None
    sigma_eq2: float = field(init=False)
    phi_eq2: float = field(init=False)

    def __post_init__(self) -> None:
        vals = {
            name: check_parameter(name, getattr(self, name))
            for name in ("a", "b", "c", "delta1", "delta2", "sigma0_2")
        }
        phi_eq2 = vals["delta2"] ** 2 / vals["c"]
        phi0 = phi_eq2 if self.phi0_var is None else check_parameter("phi0_var", self.phi0_var)
        for name, v in vals.items():
            object.__setattr__(self, name, v)
        object.__setattr__(self, "phi0_var", phi0)
        object.__setattr__(self, "sigma_eq2", vals["delta1"] ** 2 / vals["a"])
        object.__setattr__(self, "phi_eq2", phi_eq2)

    def moment_kwargs(self) -> dict[str, float]:
        """Keyword arguments for `theory.nonlinear_moments` (a, b, c, delta1, delta2, ...)."""
        return {
            "a": self.a,
            "b": self.b,
            "c": self.c,
            "delta1": self.delta1,
            "delta2": self.delta2,
            "sigma0_2": self.sigma0_2,
            "phi0_var": self.phi0_var,
        }


def resolve_params(
    where: str, params: ModelParams | None, given: dict[str, Any], required: tuple[str, ...]
) -> ModelParams | None:
    """`params`, or None when the keyword form is used; refuses a mix of the two.

    `given` maps the keyword names to their values (None: not given); with `params` none
    may be given, without it every name in `required` must be (`TypeError` otherwise).
    """
    passed = [k for k, v in given.items() if v is not None]
    if params is not None:
        if not isinstance(params, ModelParams):
            raise TypeError(f"{where}: params must be a ModelParams, got {type(params).__name__}")
        if passed:
            raise TypeError(
                f"{where}: give either params= or the keywords {', '.join(required)}, "
                f"not both (got params and {', '.join(passed)})"
            )
        return params
    missing = [k for k in required if given.get(k) is None]
    if missing:
        raise TypeError(f"{where}: missing {', '.join(missing)} (or pass params=ModelParams)")
    return None
