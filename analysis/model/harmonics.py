"""Azimuthal harmonics of the source-mass potential near the tube axis (cylinders off the axis).

With w = x + i y = rho e^(i phi), the potential near the axis is the axisymmetric Laplace
series (fieldmap.py) plus, for each azimuthal order m >= 1,

    U_m = Re[ w^m sum_n (-1)^n m! / (4^n n! (n+m)!) |w|^(2n) F_m^(2n)(z) ]

(each term of the Bessel series of J_m(k rho) e^(-k|z - z'|)). The generating function F_m
follows from the cylindrical expansion of 1/|x - x'| (Jackson 3.148) with J_m(k rho) ~
(k rho / 2)^m / m! and (Gradshteyn 6.623.1)

    int_0^inf k^m J_m(k a) e^(-k c) dk = (2m)! a^m / (2^m m! (a^2 + c^2)^(m+1/2)):

    F_m(z) = -G sum_cyl rho_cyl 2 (2m)! / (4^m m!^2) int_A dA conj(w')^m
             [K_m(z - z_lo; |w'|) - K_m(z - z_hi; |w'|)]

over the cylinder's cross-section A (points w'), with the height integral in closed form,
K_m(c; a) = int_0^c (a^2 + s^2)^(-m-1/2) ds:

    K_0 = asinh(c / a),   K_(m+1) = [c (a^2 + c^2)^(-m-1/2) + 2m K_m] / ((2m + 1) a^2).

The cross-section integral is a product rule in polar coordinates about the cylinder's centre
(Gauss-Legendre in the radius, trapezoid in the angle: periodic and analytic, so both converge
geometrically while the cylinder keeps clear of the axis). Cylinders on the axis have no m >= 1
part; a cylinder whose cross-section reaches the axis without being centred on it is refused.
"""

from __future__ import annotations

from math import factorial

import numpy as np
from numpy.typing import NDArray

from analysis.model.geometry import Cylinders
from analysis.model.trajectories import gauss_legendre

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]
# Cross-section rule: converged to ~1e-12 relative for a disk whose edge is as far from the axis
# as its radius (config I's inner stacks: radius 0.1 m at 0.2 m); F_m enters the phase at
# <= 1e-6 rad, so relative 1e-12 is far below anything that matters.
N_RADIUS = 16
N_ANGLE = 32
AXIS_TOLERANCE_M = 1e-9


def _K(c: Array, a: Array, m_max: int) -> list[Array]:
    """K_0..K_m_max at (c, a) by the upward recursion (no cancellation: both terms share the
    sign of c)."""
    a2 = a * a
    q2 = a2 + c * c
    out = [np.arcsinh(c / a)]
    power = 1.0 / np.sqrt(q2)  # (a^2 + c^2)^(-m-1/2) at m = 0
    for m in range(m_max):
        out.append((c * power + 2 * m * out[m]) / ((2 * m + 1) * a2))
        power = power / q2
    return out


def _dK(c: Array, a: Array, m: int, k: int) -> Array:
    """d^k K_m / dc^k (k >= 1) = d^(k-1)/dc^(k-1) q^(-2 lam), lam = m + 1/2, q^2 = a^2 + c^2:
    (-1)^j j! q^(-2 lam - j) C_j^(lam)(c/q), j = k - 1 (Gegenbauer generating function)."""
    lam = m + 0.5
    q = np.sqrt(a * a + c * c)
    u = c / q
    j = k - 1
    prev, cur = np.ones_like(u), 2.0 * lam * u  # C_0, C_1
    if j == 0:
        cur = prev
    for n in range(2, j + 1):
        prev, cur = cur, (2.0 * u * (n + lam - 1) * cur - (n + 2 * lam - 2) * prev) / n
    return (-1.0) ** j * factorial(j) * cur / q ** (2 * lam + j)


def harmonic_axis_functions(
    cylinders: Cylinders,
    G_m3_kg_s2: float,
    z_m: Array,
    m_values: tuple[int, ...],
    orders: tuple[int, ...] = (0,),
) -> dict[tuple[int, int], CArray]:
    """d^k F_m / dz^k (z) for each m in ``m_values`` (m >= 1) and k in ``orders``, complex,
    shape of ``z_m``, in J/kg/m^(m+k); keys (m, k). The derivatives are analytic (those of
    K_m, ``_dK``), not differences."""
    c = cylinders
    r0 = np.hypot(c.x_m, c.y_m)
    off = r0 > AXIS_TOLERANCE_M  # an m >= 1 part ~ r0^m: nothing at round-off offsets
    if np.any(off & (r0 <= c.radius_m)):
        raise ValueError("a cylinder off the axis reaches the axis: no near-axis harmonics")
    z = np.asarray(z_m, float).ravel()
    out = {(m, k): np.zeros(z.shape, complex) for m in m_values for k in orders}
    if not off.any() or not m_values:
        return {mk: v.reshape(np.shape(z_m)) for mk, v in out.items()}
    # Cylinders alike but for their azimuth share one cross-section integral; their azimuths
    # enter through sum_k rho_k e^(-i m phi_k) (e.g. a hexagonal ring: 6 e^(-i m phi_0) when
    # 6 divides m, else 0).
    keys = np.round(np.stack([r0, c.z_m, c.radius_m, c.height_m], 1)[off], 14)
    uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    phi = np.arctan2(c.y_m[off], c.x_m[off])
    rho = c.density_kg_m3[off]
    x, wx = gauss_legendre(N_RADIUS)
    theta = 2.0 * np.pi * np.arange(N_ANGLE) / N_ANGLE
    for g, (ru, zu, Ru, hu) in enumerate(uniq):
        mine = inverse == g
        scale = np.sum(np.abs(rho[mine]))
        weight = {m: complex(np.sum(rho[mine] * np.exp(-1j * m * phi[mine]))) for m in m_values}
        live = [m for m in m_values if abs(weight[m]) > 1e-12 * scale]
        if not live:
            continue
        s = 0.5 * Ru * (x + 1.0)  # radius about the cylinder's centre
        w_area = np.repeat(0.5 * Ru * wx * s * (2.0 * np.pi / N_ANGLE), N_ANGLE)
        wp = (ru + s[:, None] * np.exp(1j * theta[None, :])).ravel()  # w' at azimuth 0
        a = np.abs(wp)[None, :]
        lo, hi = zu - 0.5 * hu, zu + 0.5 * hu
        moments = {
            m: (-G_m3_kg_s2 * 2.0 * factorial(2 * m) / (4.0**m * factorial(m) ** 2))
            * weight[m]
            * np.conj(wp) ** m
            * w_area
            for m in live
        }
        # real (z x nodes) @ real (nodes x 2): BLAS, not numpy's mixed real-complex loop
        parts = {m: np.stack([v.real, v.imag], axis=1) for m, v in moments.items()}
        for block in range(0, z.size, 64):
            zb = z[block : block + 64, None]
            k_lo, k_hi = _K(zb - lo, a, max(live)), _K(zb - hi, a, max(live))
            for m in live:
                for k in orders:
                    if k == 0:
                        diff = k_lo[m] - k_hi[m]
                    else:
                        diff = _dK(zb - lo, a, m, k) - _dK(zb - hi, a, m, k)
                    re_im = diff @ parts[m]
                    out[(m, k)][block : block + 64] += re_im[:, 0] + 1j * re_im[:, 1]
    return {mk: v.reshape(np.shape(z_m)) for mk, v in out.items()}
