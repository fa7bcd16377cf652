"""Campaign reduction on synthetic block phases: drift rejection, scan zero, flags, G algebra."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.blocks import BlockPhase, UnitStream, measurement_order, reduce_scan, unit_differences
from analysis.ellipse import EllipseFit
from analysis.gtext import format_g
from analysis.gvalue import AnalysisSettings, CampaignModel, extract_g
from analysis.model.apparatus import ApparatusModel
from analysis.model.mass_magnetism import cloud_atoms, magnetised_mass, zeeman_phase_with_mass_rad
from analysis.model.trajectories import Atoms
from gctl.config import ApparatusConfig, load_apparatus


def fit(phi: float, std: float = 1e-3) -> EllipseFit:
    return EllipseFit(phi, std, 0.5, 0.5, 0.25, 0.25, 0.01, 100, 0.01, "direct", True, "")


def block(
    i: int,
    kind: str,
    pos: str,
    nu: float,
    t: float,
    phi: float,
    k: int = 1,
    flag: str = "",
    std: float = 1e-3,
) -> BlockPhase:
    return BlockPhase(i, kind, pos, nu, k, t, 100, fit(phi, std), flag)


def fccf_blocks(n_units: int, noise_rad: float, std_rad: float, seed: int) -> list[BlockPhase]:
    """FCCF units whose block phases scatter by ``noise_rad`` while their fits say ``std_rad``."""
    rng = np.random.default_rng(seed)
    return [
        block(
            i,
            "measure",
            "far" if "FCCF"[i % 4] == "F" else "close",
            0.0,
            10.0 * i,
            1.5 + noise_rad * rng.standard_normal(),
            std=std_rad,
        )
        for i in range(4 * n_units)
    ]


def test_the_standard_error_is_the_larger_of_scatter_and_fit_errors() -> None:
    """Birge: a unit's fit-propagated error is sqrt(2 (sigma_b^2 / 4) + ...) = sigma_b for
    FCCF (two blocks per position); units that agree perfectly still carry sigma_b / sqrt(n),
    units scattering 3x their fits carry their scatter, and the running stream agrees with
    the offline reduction."""
    sigma_b = 2e-3
    quiet = unit_differences(fccf_blocks(8, 0.0, sigma_b, 0), "FCCF", 1, {0.0: 0.0})
    assert quiet is not None and quiet.d_rad.std() == 0.0
    assert quiet.std_err_rad == pytest.approx(sigma_b / np.sqrt(8), rel=1e-12, abs=0)
    assert quiet.birge_ratio == 0.0
    one = unit_differences(fccf_blocks(1, 0.0, sigma_b, 0), "FCCF", 1, {0.0: 0.0})
    assert one is not None and one.std_err_rad == pytest.approx(sigma_b, rel=1e-12, abs=0)
    noisy_blocks = fccf_blocks(400, 3 * sigma_b, sigma_b, 1)
    noisy = unit_differences(noisy_blocks, "FCCF", 1, {0.0: 0.0})
    assert noisy is not None
    external = noisy.d_rad.std(ddof=1) / np.sqrt(400)
    assert noisy.std_err_rad == pytest.approx(external, rel=1e-12, abs=0)
    assert noisy.birge_ratio == pytest.approx(3.0, rel=3 * 0.035)  # 1/sqrt(2 * 399)
    stream = UnitStream("FCCF", 1, lambda _nu: 0.0)
    for b in measurement_order(noisy_blocks, 1):
        stream.add(b)
    assert stream.std_err_rad == pytest.approx(noisy.std_err_rad, rel=1e-9, abs=0)


def test_fccf_units_cancel_a_linear_drift() -> None:
    """Far-minus-close of each FCCF unit is the same whatever the linear drift rate."""
    pattern = "FCCF"
    signal = 0.01234
    blocks = []
    for drift in (0.0, 3e-5):
        blocks = []
        for i in range(40):
            pos = "far" if pattern[i % 4] == "F" else "close"
            t = 150.0 * i
            blocks.append(
                block(
                    i, "measure", pos, 0.0, t, 1.5 + drift * t + (signal if pos == "far" else 0.0)
                )
            )
        d = unit_differences(blocks, pattern, 1, {0.0: 0.0})
        assert d is not None and d.d_rad.size == 10
        np.testing.assert_allclose(d.d_rad, signal, atol=1e-12)
    # a flagged block drops its unit only
    blocks[5] = block(5, "measure", "close", 0.0, 750.0, 1.5, flag="fit failed")
    d = unit_differences(blocks, pattern, 1, {0.0: 0.0})
    assert d is not None and d.d_rad.size == 9


def test_compensation_of_each_block_is_removed() -> None:
    blocks = [
        block(i, "measure", "far" if c == "F" else "close", nu, 10.0 * i, phi)
        for i, (c, nu, phi) in enumerate(
            [("F", 5.0, 1.6), ("C", -1.0, 1.5), ("C", -1.0, 1.5), ("F", 5.0, 1.6)] * 2
        )
    ]
    comp = {5.0: 0.05, -1.0: -0.01}
    d = unit_differences(blocks, "FCCF", 1, comp)
    assert d is not None
    np.testing.assert_allclose(d.d_rad, (1.6 - 0.05) - (1.5 + 0.01))
    assert (d.detuning_close_hz, d.detuning_far_hz) == (-1.0, 5.0)


def test_scan_zero_crossing_with_uncertainty() -> None:
    rng = np.random.default_rng(1)
    slope, nu0, phi_b = -2e-8, -1.7e7, 1.5708
    nus = nu0 + np.array([-2e6, -1e6, 0.0, 1e6, 2e6]) + 3e5
    blocks = [
        block(i, "scan", "close", nu, 0.0, phi_b + slope * (nu - nu0) + rng.normal(0, 1e-3))
        for i, nu in enumerate(nus)
    ]
    scan = reduce_scan(blocks, "close", 1, phi_b, nu0)
    assert scan is not None
    assert scan.slope_rad_per_hz == pytest.approx(slope, rel=0.05)
    # 1 mrad per point, 5 points, slope 2e-8 rad/Hz: sigma(nu0) ~ 1e-3 / sqrt(5) / 2e-8 = 22 kHz
    assert 5e3 < scan.delta_nu0_std_hz < 1e5
    assert abs(scan.delta_nu0_hz - nu0) < 4 * scan.delta_nu0_std_hz
    assert reduce_scan(blocks[:1], "close", 1, phi_b, nu0) is None


def test_format_g() -> None:
    assert format_g(6.674301e-11, 1.5e-15) == "G = 6.67430(15) x 1e-11 m^3 kg^-1 s^-2"
    assert format_g(6.6736e-11, 3.6e-14) == "G = 6.6736(36) x 1e-11 m^3 kg^-1 s^-2"


def test_extract_g_inverts_the_model(cfg2: ApparatusConfig) -> None:
    """A measured D equal to the model's prediction for G_true returns G_true, per k."""
    model = CampaignModel(cfg2, AnalysisSettings(model_atoms=2000, budget_atoms=400))
    g0 = cfg2.constants.G_m3_kg_s2
    g_true = g0 * (1 + 300e-6)
    s0 = model.source_rad(1, "close") - model.source_rad(1, "far")
    delta = model.magnetic_delta_rad(1)  # the magnetised mass's Phi_B(close) - Phi_B(far)
    d = -(g_true / g0) * s0 - delta
    result = extract_g(model, {1: (d, 1e-5, -5.2e7, 0.0)})
    assert result.G_m3_kg_s2 == pytest.approx(g_true, rel=1e-12, abs=0)
    assert result.stat_rel == pytest.approx(1e-5 / abs(s0) / (1 + 300e-6), rel=1e-9, abs=0)
    assert result.budget is not None
    assert result.budget.term("cloud sigma_vr").contribution_rel > 0
    assert result.codata_diff_ppm == pytest.approx(300.0, abs=1e-3)


def close_far_over(model: ApparatusModel, clouds: tuple[Atoms, Atoms], chi: dict) -> float:
    """Phi_B(close) - Phi_B(far) of the gradiometer, coils and mass, cloud means."""
    out = 0.0
    for position, sign in (("close", 1.0), ("far", -1.0)):
        mass = magnetised_mass(model, position, chi, {})  # type: ignore[arg-type]
        up, dw = (np.mean(zeeman_phase_with_mass_rad(model, c, mass)) for c in clouds)
        out += sign * float(up - dw)
    return out


def test_extract_g_corrects_the_stated_susceptibility() -> None:
    """A D without the mass's magnetism is read as G shifted by each material's stated chi's
    delta summed (each alone: linear in chi to O(chi^2)) over the same clouds, opposite in
    sign, and the correction is reported; the budget's terms (barycentres) give it within 5 %
    (config1-design: the W-Ni-Fe stacks, the Al platform, the 316L carriage)."""
    cfg = load_apparatus("config1-design")
    model = CampaignModel(cfg, AnalysisSettings(model_atoms=2000, budget_atoms=400))
    g0 = cfg.constants.G_m3_kg_s2
    s0 = model.source_rad(1, "close") - model.source_rad(1, "far")
    result = extract_g(model, {1: (-s0, 1e-5, -5.2e7, 0.0)})
    m = model.model(1)
    clouds = cloud_atoms(m)
    base = close_far_over(m, clouds, {})
    tol = cfg.tolerances
    materials = dict.fromkeys(el.material for el in cfg.source_mass.elements)
    each = [close_far_over(m, clouds, {x: tol.susceptibility_si[x]}) - base for x in materials]
    effect_rel = sum(each) / s0
    assert abs(effect_rel) > 1e-5
    assert result.G_m3_kg_s2 / g0 - 1.0 == pytest.approx(-effect_rel, rel=1e-3, abs=0)
    assert result.magnetism_rel == pytest.approx(-effect_rel, rel=1e-3, abs=0)
    assert result.budget is not None
    chi_terms = [t for t in result.budget.terms if t.name.endswith(" susceptibility")]
    budget_rel = sum(t.value * t.sensitivity for t in chi_terms)
    assert budget_rel == pytest.approx(effect_rel, rel=0.05, abs=0)


def test_the_k_directions_are_combined_by_their_half_sum() -> None:
    """With k reversal G is the plain mean of the two directions' G, sigma_stat^2 = (sigma_+^2
    + sigma_-^2) / 4 (sigma_k = G0 sigma_D / |S0_k|), whatever their statistical errors; so a
    phase that does not change sign with k_eff (delta added to both D: the eddy currents' Phi_B)
    cancels but for the directions' S0 asymmetry, where inverse-variance weights 9:1 (errors 1:3)
    would keep 80 % of it."""
    cfg = load_apparatus("config1-design")
    model = CampaignModel(cfg, AnalysisSettings(model_atoms=500, systematics=False))
    g0 = cfg.constants.G_m3_kg_s2
    s0 = {k: model.source_rad(k, "close") - model.source_rad(k, "far") for k in (1, -1)}
    sd = {1: 1e-7, -1: 3e-7}
    nu = {k: (model.model(k).delta_nu0_hz("close"), model.model(k).delta_nu0_hz("far")) for k in s0}

    def measured(delta_rad: float) -> dict[int, tuple[float, float, float, float]]:
        return {k: (-s0[k] + delta_rad, sd[k], *nu[k]) for k in s0}

    clean = extract_g(model, measured(0.0))
    half_sum = (clean.per_k[1] + clean.per_k[-1]) / 2
    assert clean.G_m3_kg_s2 == pytest.approx(half_sum, rel=1e-12, abs=0)
    sigma = [g0 * sd[k] / abs(s0[k]) for k in (1, -1)]
    stat_rel = math.hypot(*sigma) / 2 / clean.G_m3_kg_s2
    assert clean.stat_rel == pytest.approx(stat_rel, rel=1e-12, abs=0)
    delta = 1e-3 * abs(s0[1])  # a 1e-3 of G bias on each direction, of opposite signs
    biased = extract_g(model, measured(delta))
    one_direction = abs(biased.per_k[1] / clean.per_k[1] - 1)
    assert one_direction == pytest.approx(1e-3, rel=0.05)
    residual = abs(biased.G_m3_kg_s2 / clean.G_m3_kg_s2 - 1)
    asymmetry = abs(s0[1] + s0[-1]) / abs(s0[1])  # the directions' S0 differ by this
    assert residual < 1e-3 * (asymmetry + 1e-6) * 2
    assert residual < 0.05 * one_direction
