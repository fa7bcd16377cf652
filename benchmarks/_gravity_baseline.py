"""The per-atom gravity kernel as it was before issue #18 target 5 (main at b10a26b), kept only
as the baseline of bench_model.py: the on-axis map to r^6 (no azimuthal harmonics) and a
quadrature loop over the Gauss-Legendre nodes, both arms, per atom."""

from __future__ import annotations

from math import factorial

import numpy as np
from numba import njit
from numpy.typing import NDArray

from analysis.model.fieldmap import FieldMap
from analysis.model.trajectories import Atoms, Quadrature, Timing, arm_positions

Array = NDArray[np.float64]
FAST = {"reassoc", "contract", "arcp"}


@njit(cache=True, nogil=True, fastmath=FAST)
def _potential(z, r2, z_min, seg_m, coef, n_terms, a_n):  # type: ignore[no-untyped-def]
    n_seg = coef.shape[1]
    t = (z - z_min) / seg_m
    if t < -1e-9 or t > n_seg + 1e-9:
        return np.nan
    s = min(max(int(np.floor(t)), 0), n_seg - 1)
    u = 2.0 * (t - s) - 1.0
    total = 0.0
    r2n = 1.0
    for n in range(coef.shape[0]):
        p = 0.0
        for j in range(n_terms[n] - 1, -1, -1):
            p = p * u + coef[n, s, j]
        total += a_n[n] * r2n * p
        r2n *= r2
    return total


@njit(cache=True, nogil=True, fastmath=FAST)
def _phase_sums(x0, y0, z0, vx, vy, vz, t, w, T, g, vr, z_min, seg_m, coef, n_terms, a_n, out):  # type: ignore[no-untyped-def]
    for i in range(z0.shape[0]):
        acc = 0.0
        for j in range(t.shape[0]):
            x, y, za, zb = arm_positions(x0[i], y0[i], z0[i], vx[i], vy[i], vz[i], t[j], T, g, vr)
            r2 = x * x + y * y
            ua = _potential(za, r2, z_min, seg_m, coef, n_terms, a_n)
            ub = _potential(zb, r2, z_min, seg_m, coef, n_terms, a_n)
            acc += w[j] * (ua - ub)
        out[i] = acc


class BaselineKernel:
    """Main's CompiledFieldMap on main's map (order 3, r_max 1 cm, no harmonics)."""

    def __init__(self, fmap: FieldMap) -> None:
        n_orders = len(fmap.coefficients)
        n_seg = fmap.coefficients[0].shape[0]
        width = max(c.shape[1] for c in fmap.coefficients)
        self.fmap = fmap
        self.coef = np.zeros((n_orders, n_seg, width))
        for n, c in enumerate(fmap.coefficients):
            self.coef[n, :, : c.shape[1]] = [np.polynomial.chebyshev.cheb2poly(row) for row in c]
        self.n_terms = np.array([c.shape[1] for c in fmap.coefficients], dtype=np.int64)
        self.a_n = np.array([(-1.0) ** n / (4.0**n * factorial(n) ** 2) for n in range(n_orders)])

    def potential_phase_rad(
        self, atoms: Atoms, timing: Timing, quad: Quadrature, m_over_hbar_s_m2: float
    ) -> Array:
        out = np.empty(len(atoms))
        _phase_sums(
            atoms.x_m,
            atoms.y_m,
            atoms.z_m,
            atoms.vx_m_s,
            atoms.vy_m_s,
            atoms.vz_m_s,
            quad.t_s,
            quad.w_s,
            timing.T_s,
            timing.g_m_s2,
            timing.v_rec_m_s,
            self.fmap.z_min_m,
            self.fmap.segment_m,
            self.coef,
            self.n_terms,
            self.a_n,
            out,
        )
        return -m_over_hbar_s_m2 * out
