"""Exact Newtonian potential of a uniform solid vertical cylinder, and its derivatives.

For a cylinder of radius R spanning heights [z_c - H, z_c + H], density rho, at a field point a
horizontal distance r from its axis and at height z:

    U = -G rho * J_0,     J_k = int dalpha [ d^k F(s, c) / dc^k ]  (s: s_lo..s_hi, c: c1..c2)

with c1 = z_c - H - z, c2 = z_c + H - z, polar coordinates (s, alpha) centred on the field
point's projection, and (the z' integral of 1/distance done in closed form, then the s integral)

    F(s, c) = s^2/2 asinh(c/s) + c/2 sqrt(s^2 + c^2),    dF/dc = sqrt(s^2 + c^2),
    dF/ds = s asinh(c/s).

Inside the projection (r < R): alpha over the full circle, s from 0 to
s_max = -r cos(alpha) + sqrt(R^2 - r^2 sin^2 alpha), trapezoidal rule (periodic, exponentially
convergent). Outside (r > R): |alpha| < asin(R/r), s between r cos(alpha) -+ sqrt(...),
alpha = alpha_m sin(theta) removes the square-root end points, Gauss-Legendre in theta.
The s = 0 terms are exact: F(0,c) = c|c|/2, dF/dc = |c|, d2F/dc2 = sign(c), higher 0.

Derivatives along z: d^k U / dz^k = -G rho (-1)^k J_k. Accelerations: a_z = -G rho J_1,
a_r = G rho dJ_0/dr. Valid outside matter (the s = 0 terms are singular on a face).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from analysis.model.trajectories import gauss_legendre

Array = NDArray[np.float64]
_TINY = 1e-300


@lru_cache(maxsize=32)
def _gauss_half(n: int) -> tuple[Array, Array]:
    """Gauss-Legendre nodes and weights on [0, pi/2]."""
    x, w = gauss_legendre(n)
    return 0.25 * np.pi * (x + 1.0), 0.25 * np.pi * w


def _legendre_stack(u: Array, m_max: int) -> list[Array]:
    """P_0..P_m_max at u (Bonnet recursion)."""
    p = [np.ones_like(u), u]
    for m in range(1, m_max):
        p.append(((2 * m + 1) * u * p[m] - m * p[m - 1]) / (m + 1))
    return p[: m_max + 1]


def dF_dc(s: Array, c: Array, k: int) -> Array:
    """k-th derivative of F(s, c) with respect to c, for s > 0 (see module docstring).

    k >= 3 uses d^(k-1) q / dc^(k-1) = (k-2) D_(k-3) + c D_(k-2), with q = sqrt(s^2 + c^2) and
    D_m = d^m (1/q) / dc^m = (-1)^m m! P_m(c/q) / q^(m+1).
    """
    q = np.sqrt(s * s + c * c)
    if k == 0:
        return 0.5 * (s * s * np.arcsinh(c / np.maximum(s, _TINY)) + c * q)
    if k == 1:
        return q
    if k == 2:
        return c / q
    u = c / q
    p = _legendre_stack(u, k - 2)
    fact_a = float(np.prod(np.arange(1, k - 2)))  # (k-3)!
    d_a = (-1.0) ** (k - 3) * fact_a * p[k - 3] / q ** (k - 2)
    d_b = (-1.0) ** (k - 2) * fact_a * (k - 2) * p[k - 2] / q ** (k - 1)
    return (k - 2) * d_a + c * d_b


def dF_dc_axis(c: Array, k: int) -> Array:
    """k-th c-derivative of F(0, c): c|c|/2, |c|, sign(c), then 0."""
    if k == 0:
        return 0.5 * c * np.abs(c)
    if k == 1:
        return np.abs(c)
    if k == 2:
        return np.sign(c)
    return np.zeros_like(c)


def _bracket(fn, c1: Array, c2: Array) -> Array:  # type: ignore[no-untyped-def]  # fn: a lambda with a bound k, which mypy cannot infer
    return fn(c2) - fn(c1)


def _azimuth_layout(
    r: Array, R: Array, n: int
) -> tuple[Array, Array, Array, Array, Array, NDArray[np.bool_]]:
    """Quadrature layout in alpha for each (point, cylinder): returns s_lo, s_hi, weight,
    ds_lo/dr, ds_hi/dr with a trailing axis of length n, and a mask 'inside' (r < R)."""
    r = r[..., None]
    R = R[..., None]
    inside = r < R
    # inside: trapezoid on the full circle
    alpha_in = 2.0 * np.pi * np.arange(n) / n
    sin_in, cos_in = np.sin(alpha_in), np.cos(alpha_in)
    # outside: alpha = alpha_m sin(theta), theta in [0, pi/2], doubled for the mirror half
    theta, w_theta = _gauss_half(n)
    alpha_m = np.arcsin(np.minimum(R / np.maximum(r, _TINY), 1.0))
    alpha_out = alpha_m * np.sin(theta)
    sin_a = np.where(inside, sin_in, np.sin(alpha_out))
    cos_a = np.where(inside, cos_in, np.cos(alpha_out))
    root = np.sqrt(np.maximum(R * R - (r * sin_a) ** 2, 0.0))
    droot_dr = -r * sin_a * sin_a / np.maximum(root, _TINY)
    s_hi = np.where(inside, root - r * cos_a, r * cos_a + root)
    s_lo = np.where(inside, 0.0, r * cos_a - root)
    ds_hi = np.where(inside, droot_dr - cos_a, cos_a + droot_dr)
    ds_lo = np.where(inside, 0.0, cos_a - droot_dr)
    weight = np.where(inside, 2.0 * np.pi / n, 2.0 * w_theta * alpha_m * np.cos(theta))
    return s_lo, s_hi, weight, ds_lo, ds_hi, inside


def cylinder_J(
    r_m: Array,
    dz_m: Array,
    radius_m: Array,
    half_height_m: Array,
    orders: tuple[int, ...],
    n_azimuth: int = 64,
    radial: bool = False,
) -> dict[int | str, Array]:
    """J_k (and dJ_0/dr if ``radial``) for points at horizontal distance ``r_m`` from the axis
    and height ``dz_m`` above the center of cylinders of ``radius_m``, ``half_height_m``.

    All inputs broadcast together; the result has their broadcast shape. Units: J_k in
    m^(2-k) (so that U = -G rho J_0 in J/kg). The azimuth layout depends on r and R alone and
    is laid out on their own broadcast shape: points that share them (a column of heights on
    the tube axis, ExactField.axis_derivatives) share it.
    """
    r, dz, R, H = (np.asarray(a, dtype=float) for a in (r_m, dz_m, radius_m, half_height_m))
    shape = np.broadcast_shapes(r.shape, dz.shape, R.shape, H.shape)
    r, R = np.broadcast_arrays(r, R)
    s_lo, s_hi, w, ds_lo, ds_hi, inside = _azimuth_layout(r, R, n_azimuth)
    c1 = np.broadcast_to(-H - dz, shape)[..., None]
    c2 = np.broadcast_to(H - dz, shape)[..., None]
    out: dict[int | str, Array] = {}
    for k in orders:
        hi = _bracket(lambda c, k=k: dF_dc(s_hi, c, k), c1, c2)
        lo = _bracket(lambda c, k=k: dF_dc(s_lo, c, k), c1, c2)
        lo_axis = _bracket(lambda c, k=k: dF_dc_axis(c, k), c1, c2)
        lo = np.where(inside, lo_axis, lo)
        out[k] = np.sum(w * (hi - lo), axis=-1)
    if radial:

        def dfds(s: Array, c: Array) -> Array:
            return s * np.arcsinh(c / np.maximum(s, _TINY))

        term = _bracket(lambda c: dfds(s_hi, c), c1, c2) * ds_hi
        term -= _bracket(lambda c: dfds(s_lo, c), c1, c2) * ds_lo
        out["dr"] = np.sum(w * term, axis=-1)
    return out


def axis_J(dz_m: Array, radius_m: Array, half_height_m: Array, k: int) -> Array:
    """J_k on the cylinder's own axis in closed form: 2 pi [d^k F(R,c) - d^k F(0,c)]_c1^c2.

    For k = 0: 2 pi [c sqrt(R^2+c^2)/2 + R^2 asinh(c/R)/2 - c|c|/2]_c1^c2.
    """
    dz, R, H = np.broadcast_arrays(
        *(np.asarray(a, dtype=float) for a in (dz_m, radius_m, half_height_m))
    )
    c1, c2 = -H - dz, H - dz
    hi = dF_dc(R, c2, k) - dF_dc(R, c1, k)
    lo = dF_dc_axis(c2, k) - dF_dc_axis(c1, k)
    return 2.0 * np.pi * (hi - lo)
