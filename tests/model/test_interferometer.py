"""Mach-Zehnder phases against closed forms: uniform force, linear gradient, compensation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from analysis.model.interferometer import (
    compensation_phase_rad,
    earth_gradient_phase_rad,
    potential_phase_rad,
)
from analysis.model.trajectories import Atoms, Quadrature, Timing, gauss_legendre

M_OVER_HBAR = 1.443160648e-25 / 1.054571817e-34
K_EFF = 4 * np.pi / 420.2989e-9
V_REC = K_EFF / M_OVER_HBAR
T = 0.22
G = 9.80665


@dataclass(frozen=True)
class Polynomial:
    """U = a1 z + a2 z^2 (J/kg): a uniform force plus a linear gradient."""

    a1: float
    a2: float

    def potential(self, x_m, y_m, z_m):  # type: ignore[no-untyped-def]
        return self.a1 * z_m + self.a2 * z_m**2


def cloud(n: int = 5) -> Atoms:
    rng = np.random.default_rng(3)
    return Atoms(
        rng.normal(0, 3e-3, n),
        rng.normal(0, 3e-3, n),
        rng.normal(-0.16, 3e-3, n),
        rng.normal(0, 0.02, n),
        rng.normal(0, 0.02, n),
        rng.normal(G * (T + 1e-3), 3e-3, n),
    )


@pytest.mark.parametrize("k_sign", [1, -1])
def test_uniform_force_gives_k_a_T2(k_sign: int) -> None:
    """U = a1 z => acceleration -a1 => phi = k (-a1) T^2 for every atom."""
    timing = Timing(T, G, k_sign * V_REC)
    a1 = 3.2e-6
    phi = potential_phase_rad(
        Polynomial(a1, 0.0), cloud(), timing, Quadrature.mach_zehnder(T, 4), M_OVER_HBAR
    )
    np.testing.assert_allclose(phi, k_sign * K_EFF * (-a1) * T**2, rtol=1e-13)


@pytest.mark.parametrize("k_sign", [1, -1])
def test_linear_gradient_matches_closed_form(k_sign: int) -> None:
    """U = -Gamma z^2/2: phi = k Gamma T^2 [z0 + (v0 + v_rec/2) T - 7/12 g T^2] (recoil and
    launch terms included); Gauss-Legendre with 3 nodes per half is exact for the quartic."""
    timing = Timing(T, G, k_sign * V_REC)
    gamma = 4.5e-6
    atoms = cloud()
    got = potential_phase_rad(
        Polynomial(0.0, -0.5 * gamma), atoms, timing, Quadrature.mach_zehnder(T, 3), M_OVER_HBAR
    )
    closed = earth_gradient_phase_rad(gamma, atoms, timing, M_OVER_HBAR)
    np.testing.assert_allclose(got, closed, rtol=1e-12)
    by_hand = (
        k_sign
        * K_EFF
        * gamma
        * T**2
        * (atoms.z_m + (atoms.vz_m_s + 0.5 * k_sign * V_REC) * T - 7 / 12 * G * T**2)
    )
    np.testing.assert_allclose(closed, by_hand, rtol=1e-12)


def test_compensation_cancels_a_linear_gradient_gradiometer() -> None:
    """Gamma* = -2 Delta k / (k T^2): at Delta k = k Gamma T^2 / 2 the gradiometer phase of a
    pure gradient vanishes (paper Eq. 0-1 in consistent units), for any d and Delta v0."""
    timing = Timing(T, G, V_REC)
    gamma = 4.5e-6
    lower = Atoms.single(z_m=-0.16, vz_m_s=2.167)
    upper = Atoms.single(z_m=0.07, vz_m_s=2.1672)
    field = Polynomial(0.0, -0.5 * gamma)
    quad = Quadrature.mach_zehnder(T, 3)
    phi = (
        potential_phase_rad(field, upper, timing, quad, M_OVER_HBAR)
        - potential_phase_rad(field, lower, timing, quad, M_OVER_HBAR)
    )[0]
    delta_nu_hz = K_EFF * gamma * T**2 / 2 * 299792458.0 / (4 * np.pi)
    star = (
        compensation_phase_rad(delta_nu_hz, upper, timing, 299792458.0, 1)
        - compensation_phase_rad(delta_nu_hz, lower, timing, 299792458.0, 1)
    )[0]
    assert abs(phi + star) < 1e-12 * abs(phi)
    # and Phi = k Gamma T^2 (d + Delta v T)
    assert phi == pytest.approx(K_EFF * gamma * T**2 * (0.23 + 0.0002 * T), rel=1e-12)


def test_gauss_legendre_nodes_are_shared_and_read_only() -> None:
    """One computation per n (numpy's leggauss values), which no caller can alter."""
    x, w = gauss_legendre(12)
    ref_x, ref_w = np.polynomial.legendre.leggauss(12)
    assert x.tobytes() == ref_x.tobytes() and w.tobytes() == ref_w.tobytes()
    assert gauss_legendre(12)[0] is x
    with pytest.raises(ValueError, match="read-only"):
        x[0] = 0.0
