"""Azimuthal harmonics of the source near the axis and the per-cell phase tables."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from analysis.model.apparatus import ApparatusModel
from analysis.model.geometry import Cylinders
from analysis.model.gravity import ExactField
from analysis.model.harmonics import harmonic_axis_functions
from analysis.model.trajectories import Atoms
from gctl.config import ApparatusConfig

G = 6.6743e-11


def _ring(n: int, phi0_deg: float, z_m: float = 0.0) -> Cylinders:
    """n cylinders (R 0.05 m, h 0.1 m) at 0.2 m from the axis, phi0 + k 360/n."""
    phi = np.deg2rad(phi0_deg + 360.0 * np.arange(n) / n)
    one = np.ones(n)
    return Cylinders(
        0.2 * np.cos(phi), 0.2 * np.sin(phi), z_m * one, 0.05 * one, 0.1 * one, 1e4 * one
    )


def test_leading_harmonic_is_the_fourier_coefficient_of_the_exact_sum() -> None:
    """U_m(rho) = Re[w^m F_m] (1 + O(rho^2)): the exact sum's azimuthal Fourier coefficient on
    circles of 2 and 4 mm, divided by rho^m, tends to F_m as rho^2 (independent method:
    the element sum, 256 azimuths)."""
    cyl = _ring(3, 10.0)
    z = np.array([0.0, 0.07])
    F = harmonic_axis_functions(cyl, G, z, (3, 6))
    exact = ExactField(cyl, G, 64)
    n_phi = 256
    phi = 2.0 * np.pi * np.arange(n_phi) / n_phi
    for m in (3, 6):
        for i, zi in enumerate(z):
            est = []
            for rho in (0.002, 0.004):
                u = exact.potential(rho * np.cos(phi), rho * np.sin(phi), np.full(n_phi, zi))
                est.append(2.0 * np.fft.fft(u)[m] / n_phi / rho**m)  # U_m = Re[c e^(i m phi)]
            extrapolated = (4.0 * est[0] - est[1]) / 3.0  # Richardson in rho^2
            assert abs(extrapolated / F[(m, 0)][i] - 1.0) < 1e-4


def test_harmonics_follow_the_symmetry_and_derivatives_are_analytic() -> None:
    """A hexagon has only m = 6, 12, ...; F_6'' from the Gegenbauer form matches a central
    difference of F_6 to its O(h^2)."""
    cyl = _ring(6, 0.0)
    h = 1e-3
    z = 0.03 + h * np.array([-1.0, 0.0, 1.0])
    F = harmonic_axis_functions(cyl, G, z, (1, 5, 6), (0, 2))
    assert np.abs(F[(1, 0)]).max() == 0.0 and np.abs(F[(5, 0)]).max() == 0.0
    f = F[(6, 0)]
    second = (f[2] - 2.0 * f[1] + f[0]) / h**2
    assert abs(second / F[(6, 2)][1] - 1.0) < 1e-4


def test_cylinder_reaching_the_axis_falls_back_to_the_exact_sum(
    cfg2: ApparatusConfig, caplog: pytest.LogCaptureFixture
) -> None:
    """A source the near-axis series cannot describe: the model says so and uses the exact
    sum."""
    sm = cfg2.source_mass
    rod = sm.elements[0].model_copy(  # a small rod 1 cm off the axis, well below the clouds
        update={
            "name": "rod",
            "shape": "solid_cylinder",
            "radius_inner_m": 0.0,
            "radius_outer_m": 0.02,
            "height_m": 0.05,
            "x_m": 0.01,
            "z_m": -1.0,
            "n_z": 1,
        }
    )
    cfg = cfg2.model_copy(
        update={"source_mass": sm.model_copy(update={"elements": [*sm.elements, rod]})}
    )
    with caplog.at_level(logging.WARNING):
        src = ApparatusModel(cfg).source("close")
    assert src is not None and src.method == "exact"
    assert "reaches the axis" in caplog.text


def test_phase_of_an_atom_does_not_depend_on_its_batch(model1: ApparatusModel) -> None:
    """Each atom's cell is fixed by its own (z0, vz): alone or among others (new cells built
    in between), the same phase to the bit."""
    rng = np.random.default_rng(3)
    many = model1.sample_atoms("upper", rng, 500)
    first = model1.source_phase_rad(many, "close")
    others = model1.sample_atoms(
        "upper", rng, 200, model1.cfg.clouds.model_copy(update={"sigma_z_m": 0.02})
    )
    model1.source_phase_rad(others, "close")
    for i in (0, 17, 499):
        one = Atoms(
            *(
                getattr(many, f)[i : i + 1]
                for f in ("x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s")
            )
        )
        assert model1.source_phase_rad(one, "close")[0] == first[i]
