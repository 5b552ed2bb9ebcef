"""Synthetic bridge catalogues with known laws, for the validation tests.

Each configuration gets Poisson numbers of linear and complex bridges:

- linear sizes n = 2 + K, K geometric: P(n) proportional to p^n on n >= 2 (`fexp`);
- complex sizes from the discrete power law n^-tau on [3, 400] (`fpower`);
- Theta of linear bridges from sin(Theta) exp(-Theta^2 / 2 sigma^2(n)) on [0, pi],
  sigma^2(n) = Thvar stationary term at s = n - 1 (sigma_eq2, a);
- azimuth uniform, the main axis (axis_x, axis_y, axis_z) of polar angle Theta;
  end-to-end distance r with <r^2> = (c (n - 1)^nu_lin)^2 (linear)
  and (c n^nu_all)^2 (complex), r^2 gamma-distributed about its mean;
- vertical / horizontal extents with exponents 1/2 and nu_lin; base extension with a
  gamma law whose mean grows with n.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

TRUE = {
    "p": 0.37,
    "tau": 2.0,
    "nu_lin": 0.66,
    "nu_all": 0.74,
    "sigma_eq2": 0.093,
    "a": 0.55,
    "zeta_vertical": 0.5,
    "zeta_horizontal": 0.66,
}


def sample_sin_half_gaussian(rng: np.random.Generator, sigma2: np.ndarray) -> np.ndarray:
    """Exact sampler of sin(T) exp(-T^2 / 2 s2) on [0, pi]: Rayleigh proposal, accept sin(T)/T."""
    sigma2 = np.asarray(sigma2, dtype=np.float64)
    out = np.empty(sigma2.shape)
    todo = np.arange(sigma2.size)
    while todo.size:
        t = rng.rayleigh(np.sqrt(sigma2[todo]))
        u = rng.random(todo.size)
        ok = (t <= np.pi) & (u * t <= np.sin(t))
        out[todo[ok]] = t[ok]
        todo = todo[~ok]
    return out


def thvar_stationary(s, sigma_eq2, a):
    x = a * np.asarray(s, dtype=np.float64)
    return 2.0 * sigma_eq2 * (x - 1.0 + np.exp(-x)) / x**2


def make_catalogue(
    *,
    phis=(0.56, 0.58),
    configs_per_phi=20,
    linear_per_config=150.0,
    complex_per_config=40.0,
    seed=1,
    true=TRUE,
):
    """(bridges, configs) DataFrames with the columns `validation.analysis.analyse` reads."""
    rng = np.random.default_rng(seed)
    sizes_c = np.arange(3, 401)
    pc = sizes_c ** (-true["tau"])
    pc = pc / pc.sum()
    rows, crows = [], []
    cid = 0
    for phi in phis:
        for _ in range(configs_per_phi):
            nl = rng.poisson(linear_per_config)
            nc = rng.poisson(complex_per_config)
            n_lin = 2 + rng.geometric(1.0 - true["p"], size=nl) - 1
            n_cpx = rng.choice(sizes_c, size=nc, p=pc)
            n = np.concatenate([n_lin, n_cpx])
            linear = np.concatenate([np.ones(nl, bool), np.zeros(nc, bool)])
            s = np.maximum(n - 1, 1).astype(float)
            theta = np.concatenate(
                [
                    sample_sin_half_gaussian(
                        rng, thvar_stationary(s[:nl], true["sigma_eq2"], true["a"])
                    ),
                    rng.uniform(0, 0.5, nc),
                ]
            )
            r_mean = np.where(linear, 1.1 * (n - 1) ** true["nu_lin"], 0.9 * n ** true["nu_all"])
            r2 = r_mean**2 * rng.gamma(4.0, 0.25, n.size)
            azimuth = rng.uniform(-np.pi, np.pi, n.size)
            vz = 0.4 * s ** true["zeta_vertical"]
            hz = 1.0 * s ** true["zeta_horizontal"]
            rows.append(
                pd.DataFrame(
                    {
                        "config": cid,
                        "phi_target": phi,
                        "n": n,
                        "n_base": np.where(linear, n + 2, n),
                        "linear": linear,
                        "path_like": linear,
                        "theta": theta,
                        "azimuth": azimuth,
                        # the main axis of polar angle theta and azimuth (unit vector)
                        "axis_x": np.sin(theta) * np.cos(azimuth),
                        "axis_y": np.sin(theta) * np.sin(azimuth),
                        "axis_z": np.cos(theta),
                        "base_extension": 0.5 * n**0.5 * rng.gamma(6.0, 1 / 6.0, n.size),
                        "end_to_end": np.sqrt(r2),
                        "vertical_extent": vz * np.sqrt(rng.gamma(4.0, 0.25, n.size)),
                        "horizontal_extent": hz * np.sqrt(rng.gamma(4.0, 0.25, n.size)),
                    }
                )
            )
            crows.append(
                {
                    "config": cid,
                    "phi_target": phi,
                    "phi": phi + rng.normal(0, 0.003),
                    "Z": 4.6 + rng.normal(0, 0.05),
                    "fraction_in_bridges": 0.6 + rng.normal(0, 0.02),
                    "n_spheres": 1000,
                }
            )
            cid += 1
    return pd.concat(rows, ignore_index=True), pd.DataFrame(crows)
