"""Table 1 optimizer: the homogeneous region's definition, the stationary z0, the far position."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.model.gradiometer_optimize import (
    FD_STEP_M,
    AxisGradiometer,
    gradient_s2,
    homogeneous_region,
)
from gctl.config import ApparatusConfig
from gctl.config.schema import MassPosition


@pytest.fixture(scope="module")
def axis2(cfg2: ApparatusConfig) -> AxisGradiometer:
    i = cfg2.interferometer
    return AxisGradiometer(cfg2, i.T_s, i.d_m, (-0.5, -0.2), v0_m_s=cfg2.v0_m_s)


def test_homogeneous_region_is_maximal(axis2: AxisGradiometer) -> None:
    """Every gradient in [z_lo, z_hi] within 2 % of the mean; one more step either side fails."""
    region = homogeneous_region(axis2.close, 0.02)
    z = np.arange(region.z_lo_m, region.z_hi_m + 1e-9, region.step_m)
    gamma = gradient_s2(axis2.close, z)
    assert np.abs(gamma / gamma.mean() - 1).max() <= 0.02
    for lo, hi in ((z[0] - region.step_m, z[-1]), (z[0], z[-1] + region.step_m)):
        g = gradient_s2(axis2.close, np.arange(lo, hi + 1e-9, region.step_m))
        assert np.abs(g / g.mean() - 1).max() > 0.02
    # the copper stack is symmetric about its barycentre: so is the region, to a few steps
    assert abs(region.z_lo_m + region.z_hi_m) < 10 * region.step_m


def test_stationary_z0_and_the_finite_differences(
    cfg2: ApparatusConfig, axis2: AxisGradiometer
) -> None:
    pt = axis2.stationary_z0()
    assert abs(pt.dphi_dz0_rad_m) < 1e-7  # FD error ~3e-8 rad/m (module docstring)
    assert abs(pt.dphi_dz0_accel_rad_m) < 1e-7  # the paper's acceleration form agrees
    # a maximum of |Phi|: 1 mm either side is smaller by ~ Phi'' h^2 / 2 ~ 1e-5 rad
    for h in (-1e-3, 1e-3):
        assert abs(axis2.phi_rad(pt.z0_m + h)[0]) < abs(pt.phi_rad) - 1e-6
    # at the paper's z0 the slope is large, and FD matches the exact derivative
    paper = axis2.point(cfg2.interferometer.z0_m)
    assert paper.dphi_dz0_rad_m == pytest.approx(paper.dphi_dz0_accel_rad_m, abs=1e-7)
    assert abs(paper.dphi_dz0_rad_m) > 1.0
    # FD error analysis: halving and doubling the step changes the quotient by < 1e-7 rad/m
    for step in (0.5 * FD_STEP_M, 2 * FD_STEP_M):
        assert axis2.dphi_dz0_rad_m(pt.z0_m, step)[0] == pytest.approx(0.0, abs=1e-7)


def test_far_position_moves_the_stationary_point(
    cfg2: ApparatusConfig, axis2: AxisGradiometer
) -> None:
    i = cfg2.interferometer
    removed = axis2.stationary_z0().z0_m

    def lifted(dz_m: float) -> float:
        far = MassPosition(dz_m=dz_m)
        ax = AxisGradiometer(cfg2, i.T_s, i.d_m, (-0.5, -0.2), far, v0_m_s=cfg2.v0_m_s)
        return ax.stationary_z0().z0_m

    assert abs(lifted(4.0) - removed) < 2e-3  # far away: the removed case
    assert abs(lifted(2.0) - removed) > 5e-3  # 2 m: a shift of centimetres
