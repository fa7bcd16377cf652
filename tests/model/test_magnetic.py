"""Second-order Zeeman phase Phi_B, the short-coil radius and the Table 4 optimizers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.model.apparatus import coil_system, timing_of
from analysis.model.coil_optimize import (
    PAPER_SHORT_LENGTH_M,
    coil_position_derivative_rad_m,
    length_design,
    nominal_atoms,
    nominal_magnetic_phase_rad,
    optimize_short_length,
    optimize_short_position,
    position_sensitivity_rad_m,
    solve_short_radius_m,
    upper_apogee_z_m,
    with_short,
)
from analysis.model.magnetic import (
    GAUSS_T,
    gradiometer_magnetic_phase_rad,
    pulse_window_s,
    zeeman_phase_rad,
)
from analysis.model.solenoid import MU0_H_M, solenoid_axis_field_t, solenoid_field_t
from analysis.model.trajectories import Atoms, Quadrature, arm_offsets, center_path
from gctl.config import load_apparatus
from gctl.config.schema import ApparatusConfig, Coils, Solenoid

CFG1 = load_apparatus("config1")
CFG2 = load_apparatus("config2")
ALPHA_HZ_G2 = CFG1.constants.zeeman_alpha_hz_g2
TIMING = timing_of(CFG1)
TWO_PI_ALPHA_SI = 2.0 * math.pi * ALPHA_HZ_G2 / GAUSS_T**2


def _phi(atoms: Atoms, coils: Coils, n_nodes: int = 24) -> np.ndarray:
    """Per-atom phi_B with the frame offset of ``coils``."""
    return zeeman_phase_rad(
        atoms, TIMING, coil_system(coils), ALPHA_HZ_G2, coils.source_frame_origin_z_m, n_nodes
    )


def _random_atoms(n: int, z0_m: float, seed: int = 1) -> Atoms:
    rng = np.random.default_rng(seed)
    return Atoms(
        x_m=rng.normal(0.0, 3e-3, n),
        y_m=rng.normal(0.0, 3e-3, n),
        z_m=z0_m + rng.normal(0.0, 3e-3, n),
        vx_m_s=rng.normal(0.0, 0.02, n),
        vy_m_s=rng.normal(0.0, 0.02, n),
        vz_m_s=CFG1.v0_m_s + rng.normal(0.0, 3e-3, n),
    )


def _uniform_coils(
    bias_current_a: float, short_current_a: float, start_s: float, duration_s: float
) -> Coils:
    """Two 10 km solenoids around the origin: their fields are uniform to ~(a/L)^2 (z/L)^2."""

    def long(current_a: float, radius_m: float) -> Solenoid:
        return Solenoid(
            length_m=1e4, radius_m=radius_m, turns_per_m=1000.0, current_a=current_a, center_z_m=0.0
        )

    return Coils(
        bias=long(bias_current_a, 0.06),
        short=long(short_current_a, 0.03),
        pulse_start_after_pi_s=start_s,
        pulse_duration_s=duration_s,
        pulse_enabled=True,
        source_frame_origin_z_m=0.0,
    )


def test_uniform_bias_without_pulse_gives_no_phase() -> None:
    # Both halves carry 2 pi alpha B^2 T ~ 12 rad and cancel; the 10 km coil is uniform to
    # 1e-20 over the atoms' 0.3 m, so only rounding (~1e-14 rad) remains.
    coils = _uniform_coils(0.0099, 0.019, 0.0, 4e-3).model_copy(update={"pulse_enabled": False})
    phi = _phi(_random_atoms(50, -0.5), coils)
    assert np.max(np.abs(phi)) < 1e-12


@pytest.mark.parametrize(("start_s", "tau_s"), [(0.0, 4e-3), (0.05, 0.01)])
def test_uniform_fields_give_the_closed_form(start_s: float, tau_s: float) -> None:
    # phi_B = -2 pi alpha [B_b^2 T - (B_b^2 (T - tau) + (B_b + B_s)^2 tau)]
    #       = +2 pi alpha ((B_b + B_s)^2 - B_b^2) tau, for every atom wherever it is in x, y.
    coils = _uniform_coils(0.0099, 0.019, start_s, tau_s)
    b_b = float(solenoid_axis_field_t(0.0, 1e4, 0.06, 1000.0, 0.0099))
    b_s = float(solenoid_axis_field_t(0.0, 1e4, 0.03, 1000.0, 0.019))
    expected = TWO_PI_ALPHA_SI * ((b_b + b_s) ** 2 - b_b**2) * tau_s
    phi = _phi(_random_atoms(50, -0.5), coils)
    assert np.max(np.abs(phi - expected)) < 1e-12 * 12.0  # rounding of the ~12 rad halves


def test_window_is_clipped_at_the_last_pulse() -> None:
    T = TIMING.T_s
    late = _uniform_coils(0.0099, 0.019, T - 1e-3, 4e-3)  # only 1 ms before 2T counts
    b_b = float(solenoid_axis_field_t(0.0, 1e4, 0.06, 1000.0, 0.0099))
    b_s = float(solenoid_axis_field_t(0.0, 1e4, 0.03, 1000.0, 0.019))
    phi = _phi(_random_atoms(5, -0.5), late)
    np.testing.assert_allclose(
        phi, TWO_PI_ALPHA_SI * ((b_b + b_s) ** 2 - b_b**2) * 1e-3, atol=1e-11
    )
    after = _uniform_coils(0.0099, 0.019, T, 4e-3)
    phi = _phi(_random_atoms(5, -0.5), after)
    assert np.max(np.abs(phi)) < 1e-12


def _window_nodes(coils: Coils, n_nodes: int) -> tuple[Quadrature, np.ndarray, np.ndarray]:
    """The nodes of phi_B (split at T and the window edges), the short coil's window mask on
    them and the weights signed + on [0, T], - on [T, 2T]."""
    T = TIMING.T_s
    t_on, t_off = pulse_window_s(T, coil_system(coils))
    quad = Quadrature.on_intervals([0.0, T, t_on, t_off, 2.0 * T], n_nodes)
    on = (quad.t_s > t_on) & (quad.t_s < t_off)
    return quad, on, np.where(quad.t_s < T, 1.0, -1.0) * quad.w_s


def _phi_by_arrays(atoms: Atoms, coils: Coils, n_nodes: int = 24) -> np.ndarray:
    """phi_B composed from array operations: the paths on every node (center_path,
    arm_offsets), both solenoids' fields there (solenoid_field_t, the short coil only inside
    its window), -2 pi alpha sum_j w_j sign_j (B_a^2 + B_b^2) / 2."""
    quad, on, signed_w = _window_nodes(coils, n_nodes)
    x, y, z = center_path(atoms, quad.t_s, TIMING.g_m_s2)
    z = z + coils.source_frame_origin_z_m
    on = on.astype(float)
    b2 = np.zeros_like(x)
    for dz in arm_offsets(quad.t_s, TIMING):
        fields = [
            solenoid_field_t(
                x, y, z + dz, c.length_m, c.radius_m, c.turns_per_m, c.current_a, c.center_z_m
            )
            for c in (coils.bias, coils.short)
        ]
        b2 += 0.5 * sum((b + on * s) ** 2 for b, s in zip(*fields, strict=True))
    return -TWO_PI_ALPHA_SI * (b2 @ signed_w)


@pytest.mark.parametrize("cfg", [CFG1, CFG2], ids=["config1", "config2"])
def test_compiled_phase_equals_the_array_composition(cfg: ApparatusConfig) -> None:
    """The compiled per-atom pass gives the same phases as array operations over (atoms x
    nodes) with the tested field (summation order only: ~1e-16 relative per term, so 1e-12 of
    the largest phase bounds it)."""
    atoms = _random_atoms(200, cfg.interferometer.z0_m + cfg.interferometer.d_m)
    got = _phi(atoms, cfg.coils)
    ref = _phi_by_arrays(atoms, cfg.coils)
    np.testing.assert_allclose(got, ref, rtol=0.0, atol=1e-12 * np.abs(ref).max())


def test_quadrature_converges() -> None:
    # Preset fields (finite coils, lower cloud 0.15 m from the bias-coil end, off-axis atoms):
    # the integrands are analytic in t on each interval, Gauss-Legendre converges geometrically.
    z0, d = CFG1.interferometer.z0_m, CFG1.interferometer.d_m
    for atoms in (_random_atoms(20, z0), _random_atoms(20, z0 + d)):
        phis = [_phi(atoms, CFG1.coils, n) for n in (4, 8, 24, 64)]
        errs = [np.max(np.abs(p - phis[-1])) for p in phis[:-1]]
        assert errs[0] > errs[1] > errs[2] or errs[1] < 1e-13
        assert errs[2] < 1e-12  # the config's 24 nodes per interval are converged


def test_phase_is_quadratic_in_the_short_coil_current() -> None:
    # B is linear in the current, so phi(I) = p0 + p1 I + p2 I^2 exactly; without bias p0 = p1 = 0
    # and the B_s^2 term scales with I^2. Rounding ~1e-14 of the ~12 rad halves.
    atoms = _random_atoms(10, CFG1.interferometer.z0_m + CFG1.interferometer.d_m)

    def phi(coils: Coils, current_a: float) -> np.ndarray:
        return _phi(atoms, with_short(coils, current_a=current_a))

    i0 = CFG1.coils.short.current_a
    f0, fp, fm, f3 = (phi(CFG1.coils, i) for i in (0.0, i0, -i0, 3.0 * i0))
    np.testing.assert_allclose(f3, f0 + 1.5 * (fp - fm) + 4.5 * (fp + fm - 2.0 * f0), atol=1e-12)
    no_bias = CFG1.coils.model_copy(
        update={"bias": CFG1.coils.bias.model_copy(update={"current_a": 0.0})}
    )
    np.testing.assert_allclose(phi(no_bias, 3.0 * i0), 9.0 * phi(no_bias, i0), rtol=1e-13)


def test_lower_cloud_sees_the_fringe_field() -> None:
    upper, lower = nominal_atoms(CFG1)
    off = CFG1.coils.model_copy(update={"pulse_enabled": False})
    fringe = [float(_phi(a, CFG1.coils)[0]) - float(_phi(a, off)[0]) for a in (upper, lower)]
    # Lower cloud 0.24 m below the coil centre: B_s ~ 2 % of the centre value, phase ~ 1 %.
    assert 1e-3 * fringe[0] < fringe[1] < 2e-2 * fringe[0]
    total = gradiometer_magnetic_phase_rad(
        upper,
        lower,
        TIMING,
        coil_system(CFG1.coils),
        ALPHA_HZ_G2,
        CFG1.coils.source_frame_origin_z_m,
        24,
    )
    single = [float(_phi(a, CFG1.coils)[0]) for a in (upper, lower)]
    assert total == single[0] - single[1]


def test_source_frame_offset_is_applied() -> None:
    upper, _ = nominal_atoms(CFG1)
    shift = 0.37
    moved = Atoms(upper.x_m, upper.y_m, upper.z_m - shift, upper.vx_m_s, upper.vy_m_s, upper.vz_m_s)
    coils = CFG1.coils.model_copy(
        update={"source_frame_origin_z_m": CFG1.coils.source_frame_origin_z_m + shift}
    )
    ref = _phi(upper, CFG1.coils)
    np.testing.assert_allclose(_phi(moved, coils), ref, atol=1e-13)
    origin = CFG1.coils.source_frame_origin_z_m + shift  # the explicit argument is the one used
    explicit = zeeman_phase_rad(moved, TIMING, coil_system(CFG1.coils), ALPHA_HZ_G2, origin, 24)
    np.testing.assert_allclose(explicit, ref, atol=1e-13)


def test_presets_give_a_quarter_turn() -> None:
    # Config I: the radius was solved there; rounding it to 5 significant digits (<= 5e-7 m)
    # moves Phi_B by <= 6.3 rad/m * 5e-7 m = 3e-6 rad.
    assert abs(nominal_magnetic_phase_rad(CFG1) - 0.5 * math.pi) < 1e-5
    assert CFG1.coils.short.radius_m == pytest.approx(solve_short_radius_m(CFG1), abs=5e-7)
    assert CFG2.coils.short == CFG1.coils.short.model_copy(
        update={"center_z_m": CFG2.coils.short.center_z_m}
    )
    # Config II, same coil at its own apogee: the lower cloud sits 0.33 m (not 0.23 m) below the
    # coil, its fringe phase is ~10 mrad smaller, so Phi_B = pi/2 + 8.3 mrad, not within 1e-3.
    phi2 = nominal_magnetic_phase_rad(CFG2)
    assert 5e-3 < phi2 - 0.5 * math.pi < 1.2e-2


def _axis_derivative_rad_m(cfg: ApparatusConfig, upper: bool) -> float:
    """Analytic d phi_B / d z_start on the axis: -2 pi alpha sum_halves +- int (B B'(z_a) +
    B B'(z_b)) dt, B'(z) = mu0 n I a^2 / 2 [((u + b)^2 + a^2)^-3/2 - ((u - b)^2 + a^2)^-3/2],
    u = z - z_c, per coil (the short coil only inside the window)."""
    up, dw = nominal_atoms(cfg)
    atoms = up if upper else dw
    c = cfg.coils
    quad, on, signed_w = _window_nodes(c, 24)
    z = center_path(atoms, quad.t_s, TIMING.g_m_s2)[2][0] + c.source_frame_origin_z_m

    def b_and_slope(zz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        b, slope = np.zeros_like(zz), np.zeros_like(zz)
        for coil, mask in ((c.bias, np.ones_like(on)), (c.short, on)):
            args = (coil.length_m, coil.radius_m, coil.turns_per_m, coil.current_a, coil.center_z_m)
            u, a = zz - coil.center_z_m, coil.radius_m
            h = 0.5 * coil.length_m
            d = ((u + h) ** 2 + a * a) ** -1.5 - ((u - h) ** 2 + a * a) ** -1.5
            b += mask * solenoid_axis_field_t(zz, *args)
            slope += mask * 0.5 * MU0_H_M * coil.turns_per_m * coil.current_a * a * a * d
        return b, slope

    total = np.zeros_like(z)
    for dz in arm_offsets(quad.t_s, TIMING):
        b, slope = b_and_slope(z + dz)
        total += b * slope
    return float(-TWO_PI_ALPHA_SI * np.sum(total * signed_w))


def test_finite_difference_sensitivities_match_the_analytic_derivative() -> None:
    # Error analysis of coil_optimize.FD_STEP_M predicts ~1e-8 rad/m; allow 1e-7.
    d_up, d_dw = position_sensitivity_rad_m(CFG1, CFG1.coils)
    assert abs(d_up - _axis_derivative_rad_m(CFG1, upper=True)) < 1e-7
    assert abs(d_dw + _axis_derivative_rad_m(CFG1, upper=False)) < 1e-7


def test_coil_position_optimum_is_an_extremum() -> None:
    res = optimize_short_position(CFG1)
    below = with_short(CFG1.coils, center_z_m=res.z_b_m - 1e-3)
    above = with_short(CFG1.coils, center_z_m=res.z_b_m + 1e-3)
    assert coil_position_derivative_rad_m(CFG1, below) > 0.0
    assert coil_position_derivative_rad_m(CFG1, above) < 0.0
    assert res.phi_b_rad > max(
        nominal_magnetic_phase_rad(CFG1, below), nominal_magnetic_phase_rad(CFG1, above)
    )
    assert abs(res.z_b_m - res.paper_z_b_m) < 2e-3  # found -1.3721 m vs Table 4's -1.373 m


def test_length_optimum_beats_the_paper_length() -> None:
    res = optimize_short_length(CFG1)
    assert res.paper.length_m == PAPER_SHORT_LENGTH_M
    assert res.best.chi_rad_m <= res.paper.chi_rad_m
    for design in (res.best, res.paper):  # the constraint Phi_B = pi/2 holds at both
        coils = with_short(
            CFG1.coils,
            length_m=design.length_m,
            current_a=design.current_a,
            center_z_m=upper_apogee_z_m(CFG1),
        )
        assert abs(nominal_magnetic_phase_rad(CFG1, coils) - 0.5 * math.pi) < 1e-10
    # chi is a minimum: larger 5 mm on either side
    for length in (res.best.length_m - 5e-3, res.best.length_m + 5e-3):
        assert length_design(CFG1, length).chi_rad_m > res.best.chi_rad_m
