"""Compiled hot loop: the gravity phase of many atoms through a FieldMap (numba).

Same quantity as ``interferometer.potential_phase_rad(FieldMap, ...)`` (the numpy Clenshaw
path, kept as the readable reference and tested against this one), fused into one pass per atom
so that no (atoms x nodes) temporaries are built.
"""

from __future__ import annotations

from math import factorial

import numpy as np
from numba import njit
from numpy.typing import NDArray

from analysis.model.fieldmap import FieldMap
from analysis.model.trajectories import Atoms, Quadrature, Timing, arm_positions

Array = NDArray[np.float64]
# Reordered and fused sums only: no "nnan"/"ninf", the kernel signals atoms outside the map by NaN
FAST = {"reassoc", "contract", "arcp"}


@njit(cache=True, nogil=True, fastmath=FAST)
def _potential(z, r2, z_min, seg_m, coef, n_terms, a_n):
    """sum_n a_n r^(2n) P_n,s(u): Horner in the local coordinate u of segment s."""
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
def _phase_sums(x0, y0, z0, vx, vy, vz, t, w, T, g, vr, z_min, seg_m, coef, n_terms, a_n, out):
    """out_i = sum_j w_j [U(x_a) - U(x_b)] at node t_j of atom i: both arms share x, y (so r^2
    and its powers), each arm's U by ``_potential``; fastmath lets the compiler reorder the
    sums (a few ulps, far below the 1e-9 rad the tests require against the exact sum)."""
    for i in range(z0.shape[0]):
        acc = 0.0
        for j in range(t.shape[0]):
            x, y, za, zb = arm_positions(x0[i], y0[i], z0[i], vx[i], vy[i], vz[i], t[j], T, g, vr)
            r2 = x * x + y * y
            ua = _potential(za, r2, z_min, seg_m, coef, n_terms, a_n)
            ub = _potential(zb, r2, z_min, seg_m, coef, n_terms, a_n)
            acc += w[j] * (ua - ub)
        out[i] = acc


class CompiledFieldMap:
    """A FieldMap packed for the compiled kernel."""

    def __init__(self, fmap: FieldMap) -> None:
        self.fmap = fmap
        n_orders = len(fmap.coefficients)
        n_seg = fmap.coefficients[0].shape[0]
        width = max(c.shape[1] for c in fmap.coefficients)
        self.coef = np.zeros((n_orders, n_seg, width))
        for n, c in enumerate(fmap.coefficients):
            # Chebyshev -> power series in u on each segment (degree <= ~8 on [-1, 1]: the
            # conversion costs a few ulps), evaluated by Horner's rule in the kernel
            self.coef[n, :, : c.shape[1]] = [np.polynomial.chebyshev.cheb2poly(row) for row in c]
        self.n_terms = np.array([c.shape[1] for c in fmap.coefficients], dtype=np.int64)
        self.a_n = np.array([(-1.0) ** n / (4.0**n * factorial(n) ** 2) for n in range(n_orders)])

    def potential_phase_rad(
        self, atoms: Atoms, timing: Timing, quad: Quadrature, m_over_hbar_s_m2: float
    ) -> Array:
        """-(m/hbar) int [U(x_a) - U(x_b)] dt per atom (see interferometer.py)."""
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
        if np.isnan(out).any():
            raise ValueError(
                f"atoms left the field map range [{self.fmap.z_min_m:.4f}, "
                f"{self.fmap.z_max_m:.4f}] m; enlarge it or use numerics.gravity_method='exact'"
            )
        return -m_over_hbar_s_m2 * out
