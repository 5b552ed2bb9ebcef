"""Parameters of the coupled theta-phi model (`cou1`, `cou2`, `white`).

    dtheta = (-a theta - b phi^2) ds + Delta_1 sqrt(2) dW_1     (cou1)
    dphi   = -c phi ds              + Delta_2 sqrt(2) dW_2     (cou2)

with the paper's noise normalisation <eta_i(s) eta_j(s')> = 2 delta_ij delta(s - s')
(`white`), hence the sqrt(2).  The initial conditions are independent Gaussians:
theta_0 ~ N(0, sigma0_2) (the paper's sigma_0^2) and phi_0 ~ N(0, phi0_var), and the
integrated angle I(s) = int_0^s theta starts at I(0) = 0 (`Thdef`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["ModelParams"]


def _check_real(name: str, value: object) -> float:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"ModelParams: {name} must be a real number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"ModelParams: {name} must be finite, got {value!r}")
    return x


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

    Raises `ValueError` naming the offending parameter.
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
        vals = {}
        for name in ("a", "b", "c", "delta1", "delta2", "sigma0_2"):
            vals[name] = _check_real(name, getattr(self, name))
        if vals["a"] <= 0:
            raise ValueError(f"ModelParams: a must be > 0 (relaxation rate), got {self.a!r}")
        if vals["c"] <= 0:
            raise ValueError(f"ModelParams: c must be > 0 (relaxation rate), got {self.c!r}")
        for name in ("delta1", "delta2"):
            if vals[name] < 0:
                raise ValueError(f"ModelParams: {name} must be >= 0, got {getattr(self, name)!r}")
        if vals["sigma0_2"] < 0:
            raise ValueError(
                f"ModelParams: sigma0_2 must be >= 0 (a variance), got {self.sigma0_2!r}"
            )
        phi_eq2 = vals["delta2"] ** 2 / vals["c"]
        if self.phi0_var is None:
            phi0 = phi_eq2
        else:
            phi0 = _check_real("phi0_var", self.phi0_var)
            if phi0 < 0:
                raise ValueError(
                    f"ModelParams: phi0_var must be >= 0 (a variance), got {self.phi0_var!r}"
                )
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
