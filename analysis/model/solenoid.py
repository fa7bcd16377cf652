"""Magnetic field of an ideal finite solenoid (a uniform azimuthal current sheet), SI units.

The sheet has radius ``a``, length ``L`` (half-length ``b = L/2``), axis along z, centred at
``center_z_m``, surface current density ``K = n I`` (turns per metre times current). Closed form
after Derby & Olbert, Am. J. Phys. 78, 229 (2010), Eqs. (3)-(4), with z measured from the centre:

    B_rho = B0 [alpha+ C(k+, 1, 1, -1) - alpha- C(k-, 1, 1, -1)]
    B_z   = B0 a / (a + rho) [beta+ C(k+, gamma^2, 1, gamma) - beta- C(k-, gamma^2, 1, gamma)]

    B0 = mu0 n I / pi,  z+- = z +- b,  alpha+- = a / sqrt(z+-^2 + (rho + a)^2),
    beta+- = z+- / sqrt(z+-^2 + (rho + a)^2),  gamma = (a - rho) / (a + rho),
    k+- = sqrt((z+-^2 + (a - rho)^2) / (z+-^2 + (rho + a)^2)),

where C = ``cel`` is Bulirsch's generalized complete elliptic integral. On the winding edges
(rho = a, z = +-b, where k = 0) the field of a current sheet diverges: NaN is returned there. On the
sheet itself (rho = a, |z| < b) B_z jumps by mu0 n I and the formula gives the mean of both sides.
"""

from __future__ import annotations

import numpy as np
from numba import njit, vectorize
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

MU0_H_M = 1.25663706127e-6  # vacuum permeability, CODATA 2022
_CEL_TOL = 1e-10  # relative AGM step; convergence is quadratic, so the result is at rounding level
_CEL_MAX_ITER = 64


@njit(cache=True)
def _cel(kc: float, p: float, c: float, s: float) -> float:  # pragma: no cover - compiled
    """Bulirsch's generalized complete elliptic integral, a compiled numpy ufunc (broadcasts).

    cel(kc, p, c, s) = int_0^{pi/2} (c cos^2 t + s sin^2 t)
                       / ((cos^2 t + p sin^2 t) sqrt(cos^2 t + kc^2 sin^2 t)) dt

    Algorithm of Bulirsch, Numer. Math. 13, 305 (1969), as given by Derby & Olbert (2010),
    appendix. p <= 0 is reduced to p > 0 by Bulirsch's transformation (Cauchy principal value for
    p < 0). cel(kc, 1, 1, 1) = K and cel(kc, 1, 1, kc^2) = E with complementary modulus kc.
    kc = 0 (logarithmic divergence) and a non-converging AGM give NaN.
    """
    if kc == 0.0:
        return np.nan
    k = abs(kc)
    if p > 0.0:
        pp = np.sqrt(p)
        cc = c
        ss = s / pp
    else:
        g = 1.0 - p
        q = (1.0 - k * k) * (s - c * p)
        pp = k if p == 0.0 else np.sqrt((k * k - p) / g)
        cc = (c - s) / g
        ss = -q / (g * g * pp) + cc * pp
    em = 1.0
    f = cc
    cc = cc + ss / pp
    g = k / pp
    ss = 2.0 * (ss + f * g)
    pp = g + pp
    g = em
    em = k + em
    kk = k
    converged = False
    for _ in range(_CEL_MAX_ITER):
        if abs(g - k) <= g * _CEL_TOL:
            converged = True
            break
        k = 2.0 * np.sqrt(kk)
        kk = k * em
        f = cc
        cc = cc + ss / pp
        g = kk / pp
        ss = 2.0 * (ss + f * g)
        pp = g + pp
        g = em
        em = k + em
    if not converged:
        return np.nan
    return 0.5 * np.pi * (ss + cc * em) / (em * (em + pp))


# Compiled on its first call, not at import: the Monte Carlo's workers never call it (the
# eager float64 signature cost a quarter of a second per process).
cel = vectorize(nopython=True, cache=True)(_cel.py_func)
cel.__doc__ = _cel.__doc__


@njit(cache=True, nogil=True)
def field_at(x, y, z, a, b, b0, zc):  # pragma: no cover - compiled
    """(bx, by, bz) in tesla at one point, for radius ``a``, half-length ``b``, B0 = ``b0`` (see
    ``coefficient_t``) and centre ``zc``: the module's equations, compiled (callable from other
    compiled loops)."""
    rho = np.hypot(x, y)
    zr = z - zc
    gamma = (a - rho) / (a + rho)
    b_rho = 0.0
    b_z = 0.0
    for sign in (1.0, -1.0):
        z_pm = zr + sign * b
        d_plus = np.sqrt(z_pm * z_pm + (rho + a) ** 2)
        kc = np.sqrt(z_pm * z_pm + (a - rho) ** 2) / d_plus
        b_rho += sign * (a / d_plus) * _cel(kc, 1.0, 1.0, -1.0)
        b_z += sign * (z_pm / d_plus) * _cel(kc, gamma * gamma, 1.0, gamma)
    b_rho *= b0
    b_z *= b0 * a / (a + rho)
    if rho > 0.0:
        return b_rho * (x / rho), b_rho * (y / rho), b_z
    return 0.0, 0.0, b_z


@njit(cache=True, nogil=True)
def _field_kernel(x, y, z, a, b, b0, zc, bx, by, bz):  # pragma: no cover - compiled
    """field_at over arrays of points, into bx, by, bz."""
    for i in range(x.size):
        bx[i], by[i], bz[i] = field_at(x[i], y[i], z[i], a, b, b0, zc)


def coefficient_t(turns_per_m: float, current_a: float) -> float:
    """B0 = mu0 n I / pi (T), the prefactor of Derby & Olbert's Eqs. 3-4."""
    return MU0_H_M * turns_per_m * current_a / np.pi


def solenoid_field_t(
    x_m: ArrayLike,
    y_m: ArrayLike,
    z_m: ArrayLike,
    length_m: float,
    radius_m: float,
    turns_per_m: float,
    current_a: float,
    center_z_m: float = 0.0,
) -> tuple[Array, Array, Array]:
    """Field (bx, by, bz) in tesla of the ideal finite solenoid, Derby & Olbert (2010) Eqs. 3-4.

    Points broadcast against each other; the coil axis is the z axis of the frame of the points.
    """
    x, y, z = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (x_m, y_m, z_m)))
    flat = [np.ascontiguousarray(v).ravel() for v in (x, y, z)]
    bx, by, bz = (np.empty(flat[0].size) for _ in range(3))
    b0 = coefficient_t(turns_per_m, current_a)
    _field_kernel(*flat, radius_m, 0.5 * length_m, b0, center_z_m, bx, by, bz)
    return bx.reshape(x.shape), by.reshape(x.shape), bz.reshape(x.shape)


def solenoid_axis_field_t(
    z_m: ArrayLike,
    length_m: float,
    radius_m: float,
    turns_per_m: float,
    current_a: float,
    center_z_m: float = 0.0,
) -> Array:
    """On-axis B_z (T): mu0 n I / 2 [(z + b) / sqrt((z + b)^2 + a^2) - (z - b) / sqrt(...)].

    Elementary result (sum of circular loops), z measured from the centre, b = L / 2.
    """
    zr = np.asarray(z_m, dtype=float) - center_z_m
    b = 0.5 * length_m
    a2 = radius_m * radius_m
    upper = (zr + b) / np.sqrt((zr + b) ** 2 + a2)
    lower = (zr - b) / np.sqrt((zr - b) ** 2 + a2)
    return 0.5 * MU0_H_M * turns_per_m * current_a * (upper - lower)


def solenoid_field_biot_savart_t(
    x_m: ArrayLike,
    y_m: ArrayLike,
    z_m: ArrayLike,
    length_m: float,
    radius_m: float,
    turns_per_m: float,
    current_a: float,
    center_z_m: float = 0.0,
    n_panels: int = 64,
    n_gauss: int = 16,
    n_azimuth: int = 128,
) -> tuple[Array, Array, Array]:
    """Reference field (T) by direct quadrature of the Biot-Savart law over the current sheet.

    For a field point at (rho, 0, z) and a source at (a cos t, a sin t, z'), with R^2 =
    rho^2 + a^2 - 2 a rho cos t + (z - z')^2 (Biot-Savart, K = n I azimuthal):

        B_rho = mu0 n I a / (4 pi) int dz' int dt (z - z') cos t / R^3
        B_z   = mu0 n I a / (4 pi) int dz' int dt (a - rho cos t) / R^3

    z': Gauss-Legendre on ``n_panels`` equal panels of ``n_gauss`` nodes; t: trapezoidal rule on
    ``n_azimuth`` points (periodic integrand: error ~ exp(-n_azimuth * eta), cosh eta =
    (rho^2 + a^2 + (z - z')^2) / (2 a rho)). Slow; meant for tests, not on the sheet.
    """
    x, y, z = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (x_m, y_m, z_m)))
    a = radius_m
    b = 0.5 * length_m
    u, w = np.polynomial.legendre.leggauss(n_gauss)
    edges = np.linspace(-b, b, n_panels + 1)
    half = 0.5 * np.diff(edges)
    zs = (edges[:-1, None] + half[:, None] * (u[None, :] + 1.0)).ravel()
    wz = (half[:, None] * w[None, :]).ravel()
    t = 2.0 * np.pi * np.arange(n_azimuth) / n_azimuth
    wt = 2.0 * np.pi / n_azimuth
    cos_t = np.cos(t)[None, :]
    pref = MU0_H_M * turns_per_m * current_a * a / (4.0 * np.pi)
    rho = np.hypot(x, y).ravel()
    zr = (z - center_z_m).ravel()
    b_rho = np.empty_like(rho)
    b_z = np.empty_like(rho)
    for i in range(rho.size):
        dz = (zr[i] - zs)[:, None]
        inv_r3 = (rho[i] ** 2 + a * a - 2.0 * a * rho[i] * cos_t + dz * dz) ** -1.5
        b_rho[i] = pref * wt * np.sum(wz[:, None] * dz * cos_t * inv_r3)
        b_z[i] = pref * wt * np.sum(wz[:, None] * (a - rho[i] * cos_t) * inv_r3)
    b_rho = b_rho.reshape(x.shape)
    b_z = b_z.reshape(x.shape)
    rho = rho.reshape(x.shape)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_phi = np.where(rho > 0.0, x / rho, 0.0)
        sin_phi = np.where(rho > 0.0, y / rho, 0.0)
    return b_rho * cos_phi, b_rho * sin_phi, b_z
