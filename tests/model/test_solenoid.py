"""Closed-form finite-solenoid field (Derby & Olbert) against independent references."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import ellipe, ellipk, ellipkm1

from analysis.model.solenoid import (
    MU0_H_M,
    cel,
    solenoid_axis_field_t,
    solenoid_field_biot_savart_t,
    solenoid_field_t,
)

# Short coil of Table 4 (radius of the presets) and the bias coil; n, I are Table 4 values.
SHORT = {"length_m": 0.230, "radius_m": 0.031111, "turns_per_m": 1000.0, "current_a": 0.019}
BIAS = {"length_m": 4.0, "radius_m": 0.06, "turns_per_m": 1000.0, "current_a": 0.0099}
EPS_REL = 2.3e-16  # double-precision unit roundoff


def _field(points: np.ndarray, coil: dict[str, float], center_z_m: float) -> np.ndarray:
    return np.array(solenoid_field_t(*points.T, **coil, center_z_m=center_z_m))


def test_cel_matches_complete_elliptic_integrals() -> None:
    # cel(kc, 1, 1, 1) = K(m), cel(kc, 1, 1, kc^2) = E(m), m = 1 - kc^2; ellipkm1 keeps the
    # precision of K for small kc. Both sides are good to a few roundoffs.
    kc = np.logspace(-150, 0.5, 400)
    small = kc < 1.0
    k_ref = np.where(small, ellipkm1(kc**2), ellipk(1.0 - kc**2))
    np.testing.assert_allclose(cel(kc, 1.0, 1.0, 1.0), k_ref, rtol=20 * EPS_REL)
    kc_e = kc[kc > 1e-7]  # E(m) with m = 1 - kc^2 rounded is exact to O(kc^2 log kc) only
    np.testing.assert_allclose(
        cel(kc_e, 1.0, 1.0, kc_e**2), ellipe(1.0 - kc_e**2), rtol=20 * EPS_REL
    )


@pytest.mark.parametrize(
    ("kc", "p", "c", "s"),
    [(0.3, 0.5, 1.0, -1.0), (0.3, 0.04, 1.0, 0.2), (0.8, 2.0, 0.5, 0.3), (0.05, 0.9, 1.0, -0.9)],
)
def test_cel_positive_p_matches_quadrature(kc: float, p: float, c: float, s: float) -> None:
    def f(t: float) -> float:
        c2, s2 = math.cos(t) ** 2, math.sin(t) ** 2
        return (c * c2 + s * s2) / ((c2 + p * s2) * math.sqrt(c2 + kc * kc * s2))

    ref = quad(f, 0.0, 0.5 * math.pi, epsabs=0.0, epsrel=1e-13, limit=200)[0]
    assert abs(float(cel(kc, p, c, s)) - ref) < 1e-12 * abs(ref)


@pytest.mark.parametrize(("kc", "p", "c", "s"), [(0.3, -0.5, 1.0, 0.7), (0.6, -2.0, 0.3, 1.2)])
def test_cel_negative_p_is_the_principal_value(kc: float, p: float, c: float, s: float) -> None:
    # The integrand has a pole at tan^2 t0 = -1/p; quad's Cauchy weight gives the principal value.
    t0 = math.atan(math.sqrt(-1.0 / p))

    def g(t: float) -> float:  # integrand times (t - t0)
        c2, s2 = math.cos(t) ** 2, math.sin(t) ** 2
        return (c * c2 + s * s2) * (t - t0) / ((c2 + p * s2) * math.sqrt(c2 + kc * kc * s2))

    ref = quad(g, 0.0, 0.5 * math.pi, weight="cauchy", wvar=t0, epsabs=0.0, epsrel=1e-13)[0]
    assert abs(float(cel(kc, p, c, s)) - ref) < 1e-11 * abs(ref)


def test_cel_singular_modulus_is_nan() -> None:
    assert np.isnan(cel(0.0, 1.0, 1.0, 1.0))
    assert np.isfinite(cel(1e-300, 0.0, 1.0, 0.0))


def _points(a: float, b: float) -> np.ndarray:
    """(x, y, z) relative to the centre: inside, outside, near the ends, never on the sheet."""
    rho_z = [
        (0.0, 0.0), (0.5 * a, 0.0), (0.7 * a, 0.9 * b), (0.5 * a, b), (0.3 * a, -1.2 * b),
        (1.5 * a, 0.0), (2.0 * a, b), (1.3 * a, -b), (a, b + 0.3 * a), (a, -b - 0.5 * a),
        (3.0 * a, 1.5 * b), (0.0, 2.0 * b),
    ]  # fmt: skip
    phi = np.linspace(0.3, 5.9, len(rho_z))
    return np.array(
        [(r * np.cos(f), r * np.sin(f), z) for (r, z), f in zip(rho_z, phi, strict=True)]
    )


@pytest.mark.parametrize(("coil", "n_panels"), [(SHORT, 64), (BIAS, 256)])
def test_closed_form_matches_biot_savart(coil: dict[str, float], n_panels: int) -> None:
    # Reference error: every point is >= 0.3 a from the sheet. Azimuth (128 points): error
    # ~ exp(-128 eta), eta >= acosh(1 + 0.09 / 2.6) = 0.26, i.e. < 1e-14. z' panels of width
    # h <= a (bias: 4 m / 256 = 0.26 a): the nearest singularity sits >= 0.3 a / (h/2) half-widths
    # away, Gauss-Legendre error ~ rho^-32 with rho >= 4, i.e. < 1e-19. The closed form is good to
    # ~1e-15 (a few roundoffs times the cancellation between the two ends). So 1e-12 has margin
    # and is far tighter than the 1e-9 asked for.
    center = -1.373
    rel = _points(coil["radius_m"], 0.5 * coil["length_m"])
    pts = rel + np.array([0.0, 0.0, center])
    closed = _field(pts, coil, center)
    ref = np.array(
        solenoid_field_biot_savart_t(*pts.T, **coil, center_z_m=center, n_panels=n_panels)
    )
    err = np.linalg.norm(closed - ref, axis=0) / np.linalg.norm(ref, axis=0)
    assert np.all(err < 1e-12), err


def test_axis_matches_elementary_formula() -> None:
    b = 0.5 * SHORT["length_m"]
    z = np.linspace(-3.0 * b, 3.0 * b, 601)  # includes z = +-b (kc = 1 there on the axis)
    bx, by, bz = solenoid_field_t(0.0, 0.0, z, **SHORT)
    ref = solenoid_axis_field_t(z, **SHORT)
    np.testing.assert_array_equal(bx, 0.0)
    np.testing.assert_array_equal(by, 0.0)
    assert np.max(np.abs(bz - ref)) < 10 * EPS_REL * np.max(np.abs(ref))


def test_long_solenoid_limit() -> None:
    # L = 1000 a. Each end acts like a magnetic charge q = n I pi a^2 at distance L/2, so at the
    # mid-plane B_z / (mu0 n I) = 1 - 2 a^2/L^2 inside (axis: L/sqrt(L^2 + 4a^2), next term
    # 6 a^4/L^4) and -2 a^2/L^2 (1 + O((rho^2 + a^2)/L^2)) outside.
    a, length = 0.05, 50.0
    coil = {"length_m": length, "radius_m": a, "turns_per_m": 1000.0, "current_a": 0.01}
    b_inf = MU0_H_M * 1000.0 * 0.01
    e2 = (a / length) ** 2
    rho_in = np.array([0.0, 0.3, 0.6, 0.9]) * a
    bx, _, bz = solenoid_field_t(rho_in, 0.0, 0.0, **coil)
    assert np.max(np.abs(bz / b_inf - (1.0 - 2.0 * e2))) < 30.0 * e2 * e2
    assert np.max(np.abs(bx)) < 1e-15 * b_inf
    rho_out = np.array([1.1, 1.5, 3.0, 10.0]) * a
    _, _, bz = solenoid_field_t(rho_out, 0.0, 0.0, **coil)
    rel = bz / (-2.0 * e2 * b_inf) - 1.0
    assert np.all(np.abs(rel) < 10.0 * (rho_out**2 + a * a) / length**2)


def test_divergence_and_curl_vanish_off_the_sheet() -> None:
    # Central differences, step h = 1e-4 a. Points are >= 0.3 a from the sheet, so the field
    # varies on d >= 0.3 a: truncation ~ (h/d)^2 / 6 ~ 2e-8 of the largest derivative, rounding
    # ~ 1e-15 |B| / h ~ 1e-11 |B| / a. Tolerance 1e-6 of the largest Jacobian entry.
    a, b = SHORT["radius_m"], 0.5 * SHORT["length_m"]
    center = 0.2
    pts = _points(a, b)[1:] + np.array([0.0, 0.0, center])  # skip the centre (zero Jacobian rows)
    h = 1e-4 * a
    jac = np.empty((3, 3, len(pts)))  # jac[i, j] = dB_i / dx_j
    for j in range(3):
        step = np.zeros(3)
        step[j] = h
        plus, minus = _field(pts + step, SHORT, center), _field(pts - step, SHORT, center)
        jac[:, j] = (plus - minus) / (2.0 * h)
    scale = np.max(np.abs(jac), axis=(0, 1))
    div = jac[0, 0] + jac[1, 1] + jac[2, 2]
    curl = np.array([jac[2, 1] - jac[1, 2], jac[0, 2] - jac[2, 0], jac[1, 0] - jac[0, 1]])
    assert np.all(np.abs(div) < 1e-6 * scale)
    assert np.all(np.max(np.abs(curl), axis=0) < 1e-6 * scale)


def test_mirror_symmetry_about_the_centre() -> None:
    # B_z even and B_rho odd in z - z_c: exact up to rounding of z -> z - z_c (~eps |z_c|).
    a, b = SHORT["radius_m"], 0.5 * SHORT["length_m"]
    center = -1.373
    rel = _points(a, b)
    up = _field(rel + np.array([0.0, 0.0, center]), SHORT, center)
    down = _field(rel * np.array([1.0, 1.0, -1.0]) + np.array([0.0, 0.0, center]), SHORT, center)
    scale = np.linalg.norm(up, axis=0)
    assert np.all(np.abs(up[2] - down[2]) < 1e-12 * scale)
    assert np.all(np.abs(up[:2] + down[:2]) <= 1e-12 * scale)


def test_on_the_sheet_and_at_the_winding_edge() -> None:
    a, b = SHORT["radius_m"], 0.5 * SHORT["length_m"]
    b_sheet = MU0_H_M * SHORT["turns_per_m"] * SHORT["current_a"]
    z = 0.3 * b
    # rho = a exactly (gamma = 0, cel with p = 0): the mean of both sides; B_z jumps by mu0 n I
    # (Ampere), B_rho is continuous. Both sides at +-delta differ from the limits by O(delta / a).
    delta = 1e-9 * a
    inner = solenoid_field_t(a - delta, 0.0, z, **SHORT)
    outer = solenoid_field_t(a + delta, 0.0, z, **SHORT)
    on = solenoid_field_t(a, 0.0, z, **SHORT)
    assert abs((inner[2] - outer[2]) / b_sheet - 1.0) < 1e-7
    assert abs(0.5 * (inner[2] + outer[2]) - on[2]) < 1e-7 * b_sheet
    assert abs(inner[0] - outer[0]) < 1e-7 * b_sheet
    # The edge ring itself (kc = 0) is singular; next to it B_rho grows like the field of a
    # sheet edge, (mu0 n I / 2 pi) ln(1/distance), up to O(distance / a).
    assert np.all(np.isnan(solenoid_field_t(a, 0.0, b, **SHORT)))
    eps = np.array([1e-3, 1e-6, 1e-9]) * a
    b_rho = solenoid_field_t(a, 0.0, b + eps, **SHORT)[0]
    step = b_sheet * math.log(1e3) / (2.0 * math.pi)
    np.testing.assert_allclose(np.diff(b_rho), step, rtol=1e-2)
    assert abs(b_rho[2] - b_rho[1] - step) < 1e-5 * step
