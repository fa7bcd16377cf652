"""The analysis's opposite-k pair at the pi pulse (analysis.model.opposite_k) against
independent results: the far-detuned light shift, the double-diffraction closed form at the
apogee (Leveque et al., PRL 103, 080405 (2009)), and the full engine's momentum ladder over the
clouds' velocities (the test may import sim_backend; the analysis does not)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.model.fringe import FringeModel, OpticsState
from analysis.model.opposite_k import opposite_k_pi_pulse
from analysis.model.trajectories import Atoms
from gctl.config.schema import ApparatusConfig

TAU_PI = 20e-6
OMEGA = math.pi / TAU_PI


def _rabi(omega: np.ndarray, delta: np.ndarray, tau: float) -> np.ndarray:
    """Rabi's transfer probability of a square pulse."""
    w2 = omega**2 + delta**2
    return omega**2 / w2 * np.sin(0.5 * np.sqrt(w2) * tau) ** 2


def _constants(cfg: ApparatusConfig, k_sign: int) -> tuple[float, float]:
    """(recoil w_r, k v offset of arm b at the pi pulse) of the config, written out here."""
    c, k = cfg.constants, cfg.k_eff_rad_m
    recoil = c.hbar_J_s * k * k / (2 * c.m_atom_kg)
    delta_t = cfg.v0_m_s / cfg.environment.g_m_s2 - cfg.interferometer.T_s
    return recoil, k_sign * k * cfg.environment.g_m_s2 * delta_t


def test_far_detuned_pair_is_a_light_shift() -> None:
    """40 Omega from both neighbours: each arm's level shifts by (Omega / 2)^2 / (e_n - e_s)
    (Omega^2 / (4 Delta)) and the transfer is Rabi's at delta + s_1 - s_0, to O((Omega / 2
    Delta)^2) = 2e-4 of the amplitudes; the shift itself moves it by > 5e-3 off resonance."""
    recoil, kv0 = 0.1 * OMEGA, 20.0 * OMEGA
    delta = OMEGA * np.array([-0.6, 0.0, 0.5, 1.0])
    omega = np.full(4, OMEGA)
    kv = delta + kv0
    e0, e1 = -delta / 2, delta / 2
    s0 = (OMEGA / 2) ** 2 / (e0 - (delta / 2 - 2 * kv))  # |2, p - hk> below
    s1 = (OMEGA / 2) ** 2 / (e1 - (2 * kv + 4 * recoil - delta / 2))  # |1, p + 2hk> above
    main, lost = opposite_k_pi_pulse(omega, delta, kv, recoil, TAU_PI)
    got = np.abs(main[:, 1, 0]) ** 2
    np.testing.assert_allclose(got, _rabi(omega, delta + s1 - s0, TAU_PI), atol=1e-3)
    seen = np.abs(got - _rabi(omega, delta, TAU_PI))[delta != 0]  # quadratic at delta = 0
    assert np.all(seen > 5e-3)
    assert np.all(lost < 4 * (0.5 / 40) ** 2)  # the sudden switching only: O((Omega/2 Delta)^2)


@pytest.mark.parametrize("tau", [5e-6, 13e-6, 20e-6])
def test_double_diffraction_at_the_apogee(tau: float) -> None:
    """v = 0, delta = 0: both pairs resonant; from |1, p> the bright state couples at
    sqrt(2) Omega: P_0 = cos^2(sqrt(2) Omega t / 2), P_+1 = P_-1 = sin^2(sqrt(2) Omega t / 2) / 2
    (|1, p + 2hk> 4 w_r away: isolated with w_r = 100 Omega)."""
    main, lost = opposite_k_pi_pulse(np.full(1, OMEGA), np.zeros(1), np.zeros(1), 100 * OMEGA, tau)
    x = math.sqrt(2) * OMEGA * tau / 2
    assert abs(main[0, 0, 0]) ** 2 == pytest.approx(math.cos(x) ** 2, abs=1e-4)
    assert abs(main[0, 1, 0]) ** 2 == pytest.approx(math.sin(x) ** 2 / 2, abs=1e-4)
    assert lost[0, 0] == pytest.approx(math.sin(x) ** 2 / 2, abs=1e-4)  # to |2, p - hk>


@pytest.mark.parametrize("k_sign", [1, -1])
def test_against_the_engine_ladder(cfg2: ApparatusConfig, k_sign: int) -> None:
    """The engine's 12-state ladder (sim_backend.full.pulses) at the default pi pulse and
    Delta_t, over the clouds' Doppler detunings (k sigma_vz = 0.57 Omega; +-2.5 Omega here) and
    Rabi frequencies (a quarter to all of Omega_0 across the beam): the main block to twice the
    amplitude of the states two steps away, (Omega / 2)^2 / (Delta_-1 Delta_-2) ~ 0.015 (measured
    1.5e-2 at |delta| ~ 2.4 Omega, 9e-3 within the clouds' spread), 2e-3 on average within it
    (measured 8e-4); the pair itself moves it by > 0.2."""
    from sim_backend.full.pulses import centred_pulse, exact_ladder

    recoil, offset = _constants(cfg2, k_sign)
    rng = np.random.default_rng(4)
    omega = OMEGA * rng.uniform(0.25, 1.0, 3000)
    delta = OMEGA * np.concatenate([rng.normal(0, 0.57, 2000), rng.uniform(-2.5, 2.5, 1000)])
    main, lost = opposite_k_pi_pulse(omega, delta, delta + offset, recoil, TAU_PI)
    engine, from_b, from_a = exact_ladder(omega, delta, offset, recoil, TAU_PI)
    error = np.abs(main - engine)
    assert np.max(error) < 3e-2
    assert np.mean(error[:2000]) < 2e-3
    np.testing.assert_allclose(lost[:, 0], from_b.sum(axis=1), atol=3e-2)
    np.testing.assert_allclose(lost[:, 1], from_a.sum(axis=1), atol=3e-2)
    assert np.max(np.abs(engine - centred_pulse(omega, delta, TAU_PI))) > 0.2
    np.testing.assert_allclose(main[:, 0, 1], main[:, 1, 0], atol=1e-12)  # H real symmetric


def test_fringe_amplitude_against_the_engine(cfg2: ApparatusConfig) -> None:
    """Each atom's C of the analysis (pulses and the opposite pair) against the engine's
    atom_fringes with its ladder, fed the same Rabi frequencies and detunings. C holds the pi
    pulse as |m|^2 times |2 u_1 v_1 u_3 v_3| <= 1/2, so its error is below |d m| (~1e-3 within
    the clouds' spread): to 2e-3 (measured 5e-4); the pair moves C by > 0.02."""
    from sim_backend.full.pulses import LadderTable, atom_fringes

    o = cfg2.optics.model_copy(
        update={"enabled": True, "wavefront": False, "rotation": False, "apertures": False}
    )
    cfg = cfg2.model_copy(update={"optics": o})
    rng = np.random.default_rng(8)
    n = 400
    r, v = rng.normal(0, 3e-3, (2, n)), rng.normal(0, 2e-2, (2, n))
    vz = cfg.v0_m_s + rng.normal(0, 3e-3, n)
    atoms = Atoms(r[0], r[1], np.zeros(n), v[0], v[1], vz)
    T, k = cfg.interferometer.T_s, cfg.k_eff_rad_m
    for k_sign in (1, -1):
        got = FringeModel(cfg, k_sign).amplitude(atoms, OpticsState.of(o))
        recoil, offset = _constants(cfg, k_sign)
        delta = k_sign * k * (vz - cfg.v0_m_s)
        omegas = [
            OMEGA * np.exp(-2 * ((r[0] + v[0] * t) ** 2 + (r[1] + v[1] * t) ** 2) / 0.03**2)
            for t in (0.0, T, 2 * T)
        ]
        table = LadderTable(OMEGA, offset, recoil, TAU_PI)
        _, want = atom_fringes(np.zeros(n), omegas, [delta] * 3, (10e-6, 20e-6, 10e-6), table)
        np.testing.assert_allclose(got, want, atol=2e-3)
        _, two_level = atom_fringes(np.zeros(n), omegas, [delta] * 3, (10e-6, 20e-6, 10e-6))
        assert np.max(np.abs(want - two_level)) > 0.02
