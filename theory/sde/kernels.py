"""numba kernels of the fast engine (compiled on first use, cached on disk).

One path is one serial loop of scalar arithmetic; a chunk of paths is one kernel call
with its own generator (the kernel releases the GIL, so chunks run in threads).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["get_kernels"]

_KERNELS: dict[str, Any] = {}


def get_kernels() -> dict[str, Any]:
    """{"fast": the ensemble kernel, "paired": the paired-levels kernel} (numba njit)."""
    if _KERNELS:
        return _KERNELS
    from numba import njit

    @njit(nogil=True, cache=True, inline="always")
    def forced_step(th, ii, p0, p1, decay, integ, wf):
        # exact linear propagator + forcing -b phi^2 (bridge conditional mean)
        q00 = p0 * p0
        q01 = p0 * p1
        q11 = p1 * p1
        th_new = decay * th + wf[0, 0] * q00 + wf[0, 1] * q01 + wf[0, 2] * q11 + wf[0, 3]
        ii_new = ii + integ * th + wf[1, 0] * q00 + wf[1, 1] * q01 + wf[1, 2] * q11 + wf[1, 3]
        return th_new, ii_new

    @njit(nogil=True, cache=True)
    def fast_kernel(gen, n, sd_theta0, sd_phi0, s, co, forced, out):
        # out: (Theta, theta, phi) arrays; theta / phi of zero rows when not kept
        out_Theta, out_theta, out_phi = out
        keep_theta = out_theta.shape[0] > 0
        keep_phi = out_phi.shape[0] > 0
        K = s.shape[0]
        for i in range(n):
            th = sd_theta0 * gen.standard_normal()
            ph = sd_phi0 * gen.standard_normal()
            th0 = th
            ii = 0.0
            for k in range(K):
                m = co.n_steps[k]
                if forced:
                    decay = co.decay_theta[k]
                    integ = co.int_theta[k]
                    dphi = co.decay_phi[k]
                    sphi = co.sd_phi[k]
                    wf = co.wforce[k]
                    for _j in range(m):
                        ph_new = dphi * ph + sphi * gen.standard_normal()
                        th, ii = forced_step(th, ii, ph, ph_new, decay, integ, wf)
                        ph = ph_new
                elif m > 0:
                    # b = 0: one exact step per interval; phi only if it is returned
                    ii = ii + co.int_theta[k] * th
                    th = co.decay_theta[k] * th
                    if keep_phi:
                        ph = co.decay_phi[k] * ph + co.sd_phi[k] * gen.standard_normal()
                if m > 0 and co.sd_noise_theta[k] > 0.0:
                    z1 = gen.standard_normal()
                    z2 = gen.standard_normal()
                    th += co.sd_noise_theta[k] * z1
                    ii += co.noise_int_x[k] * z1 + co.sd_noise_int[k] * z2
                out_Theta[i, k] = ii / s[k] if s[k] > 0.0 else th0
                if keep_theta:
                    out_theta[i, k] = th
                if keep_phi:
                    out_phi[i, k] = ph

    @njit(nogil=True, cache=True)
    def paired_levels_kernel(gen, n, sd_theta0, sd_phi0, s_end, n_fine, levels, noise, out):
        # One interval [0, s_end]; phi on the finest grid (n_fine steps); level l uses
        # every 2^l-th grid point with its own step coefficients; theta_0, phi path and the
        # interval noise are shared by all levels (paired noise).
        L = levels.decay_theta.shape[0]
        phi = np.empty(n_fine + 1)
        for i in range(n):
            th0 = sd_theta0 * gen.standard_normal()
            phi[0] = sd_phi0 * gen.standard_normal()
            for j in range(n_fine):
                phi[j + 1] = levels.decay_phi[0] * phi[j] + levels.sd_phi[0] * gen.standard_normal()
            z1 = gen.standard_normal()
            z2 = gen.standard_normal()
            for lev in range(L):
                stride = 1 << lev
                decay = levels.decay_theta[lev]
                integ = levels.int_theta[lev]
                wf = levels.wforce[lev]
                th = th0
                ii = 0.0
                for j in range(0, n_fine, stride):
                    th, ii = forced_step(th, ii, phi[j], phi[j + stride], decay, integ, wf)
                ii += noise[0] * z1 + noise[1] * z2
                out[i, lev] = ii / s_end

    _KERNELS["fast"] = fast_kernel
    _KERNELS["paired"] = paired_levels_kernel
    return _KERNELS
