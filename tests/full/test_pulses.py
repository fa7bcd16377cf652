"""Finite pulses against independent results: the open paths of an atom enumerated by brute
force, the opposite-k ladder against second-order perturbation theory, Rabi's formula and the
double-diffraction closed form (Leveque et al., PRL 103, 080405 (2009)), and its truncation."""

from __future__ import annotations

import itertools
import math

import numpy as np

from sim_backend.full.pulses import (
    LADDER,
    LadderTable,
    atom_fringes,
    centred_pulse,
    exact_ladder,
    ladder_pulse,
    transfer,
)

OMEGA = math.pi / 20e-6  # rad/s: the default pi pulse
K_EFF = 4 * math.pi / 420.2989e-9  # rad/m: the presets' two-photon k_eff (420 nm)
RECOIL = 0.5 * K_EFF * 1.054571817e-34 * K_EFF / (86.909180 * 1.66053907e-27)  # k v_rec / 2
OFFSET = K_EFF * 9.81e-3  # k g Delta_t
TAU_PI = 20e-6
I0 = LADDER.index(0)


def _main(u: np.ndarray) -> np.ndarray:
    return u[:, I0 : I0 + 2, I0 : I0 + 2]


def test_open_paths_add_populations_not_amplitudes() -> None:
    """Brute force over the 8 transfer/stay sequences of pi/2 - pi - pi/2: F=2 amplitudes add
    only between paths that end at the same place (the same time spent kicked) and with the
    same momentum; atom_fringes must give that population at every phase theta."""
    rng = np.random.default_rng(3)
    n = 6
    omegas = [OMEGA * rng.uniform(0.5, 1.0, n) for _ in range(3)]
    deltas = [OMEGA * rng.uniform(-1.5, 1.5, n) for _ in range(3)]
    taus = (10e-6, 20e-6, 10e-6)
    phi = rng.uniform(0, 2 * math.pi, n)
    A, C = atom_fringes(phi, omegas, deltas, taus)
    for theta in (0.0, 1.0, 2.5):
        u = [
            centred_pulse(omegas[0], deltas[0], taus[0]),
            centred_pulse(omegas[1], deltas[1], taus[1]),
            centred_pulse(omegas[2], deltas[2], taus[2], phi + theta),
        ]
        groups: dict[tuple[int, int], np.ndarray] = {}
        for seq in itertools.product((0, 1), repeat=3):  # 1: the pulse changes the state
            state, kicked_time, amp = 0, 0, np.ones(n, complex)
            for j, change in enumerate(seq):
                new = state ^ change
                amp = amp * u[j][:, new, state]
                state = new
                if j < 2:
                    kicked_time += state  # |2> carries the kick (units of T)
            if state == 1:
                groups[(kicked_time, state)] = groups.get((kicked_time, state), 0) + amp
        want = sum(np.abs(a) ** 2 for a in groups.values())
        got = A + np.real(C * np.exp(1j * theta))
        np.testing.assert_allclose(got, want, atol=1e-12)
        coherent = np.abs(sum(groups.values())) ** 2  # every F=2 amplitude summed: wrong
        assert np.max(np.abs(coherent - want)) > 1e-2


def test_ideal_pulses_give_the_ideal_fringe() -> None:
    phi = np.array([0.3, 2.0])
    ones = [np.full(2, OMEGA)] * 3
    zeros = [np.zeros(2)] * 3
    A, C = atom_fringes(phi, ones, zeros, (10e-6, 20e-6, 10e-6))
    np.testing.assert_allclose(A, 0.5, atol=1e-14)
    np.testing.assert_allclose(C, -0.5 * np.exp(1j * phi), atol=1e-14)


def test_far_opposite_pair_leaves_the_two_level_pulse() -> None:
    """k v -> infinity: the main block tends to the two-level pulse, off by the light shift
    Omega^2 tau / (8 k v) (4e-8 rad at k v = 1e12 rad/s)."""
    delta = OMEGA * np.array([-0.7, 0.0, 0.4])
    omega = np.full(3, OMEGA)
    two_level = centred_pulse(omega, delta, TAU_PI)
    for kv in (1e10, 1e12):
        far = ladder_pulse(omega, delta, np.full(3, kv), 1e4, TAU_PI)
        shift = OMEGA**2 * TAU_PI / (8 * kv)
        error = np.max(np.abs(_main(far) - two_level))
        assert 0.3 * shift < error < 3 * shift


def test_light_shift_of_the_opposite_pair_is_second_order() -> None:
    """Far (40 Omega) but not infinitely far: the arms' levels shift by |Omega/2|^2 / (E - E'),
    and the transfer is Rabi's at delta + s_1 - s_0, to O((Omega / E)^2) of the amplitudes."""
    recoil, kv = 0.1 * OMEGA, 20.0 * OMEGA
    delta = OMEGA * np.array([0.5, 1.0])
    omega = np.full(2, OMEGA)
    e_m1 = delta - 2 * kv  # E_-1 (pulses.py), E_2 - E_1 = 2 kv + 4 recoil - delta
    e_21 = 2 * kv + 4 * recoil - delta
    s0, s1 = (OMEGA / 2) ** 2 / (0 - e_m1), (OMEGA / 2) ** 2 / (0 - e_21)
    u = ladder_pulse(omega, delta, np.full(2, kv), recoil, TAU_PI)
    got = np.abs(u[:, I0 + 1, I0]) ** 2
    np.testing.assert_allclose(got, transfer(omega, delta + s1 - s0, TAU_PI), atol=1e-3)
    assert np.all(np.abs(got - transfer(omega, delta, TAU_PI)) > 5e-3)  # the shift is seen


def test_double_diffraction_at_the_apogee() -> None:
    """At v = 0 both pairs are resonant: from |1, p> the bright state couples at sqrt(2) Omega,
    P_0 = cos^2(sqrt(2) Omega t / 2), P_+1 = P_-1 = sin^2(sqrt(2) Omega t / 2) / 2 (higher
    orders 4 w_r away: isolated with w_r = 100 Omega)."""
    omega = np.full(1, OMEGA)
    for tau in (5e-6, 13e-6, 20e-6):
        u = ladder_pulse(omega, np.zeros(1), np.zeros(1), 100 * OMEGA, tau)
        p = np.abs(u[0, :, I0]) ** 2
        x = math.sqrt(2) * OMEGA * tau / 2
        assert abs(p[I0] - math.cos(x) ** 2) < 1e-4
        assert abs(p[I0 + 1] - math.sin(x) ** 2 / 2) < 1e-4
        assert abs(p[I0 - 1] - math.sin(x) ** 2 / 2) < 1e-4


def test_ladder_truncation_is_converged() -> None:
    """At the default pi pulse and the 1 ms apogee offset (k v = k g 1 ms), the twelve states
    of LADDER give the main block and the strays as eighteen do, to 1e-8 (measured 1e-14; six
    states: 1.3e-5, four: 2.6e-3)."""
    k, recoil = K_EFF, RECOIL
    kv = np.full(2, k * 9.81e-3)
    delta = np.array([0.0, 0.3 * OMEGA])
    omega = np.full(2, OMEGA)
    wide = range(-8, 10)
    u_kept = ladder_pulse(omega, delta, kv, recoil, TAU_PI)
    u_wide = ladder_pulse(omega, delta, kv, recoil, TAU_PI, wide)
    j0 = wide.index(0)
    np.testing.assert_allclose(_main(u_kept), u_wide[:, j0 : j0 + 2, j0 : j0 + 2], atol=1e-8)
    stray_kept = 1 - np.sum(np.abs(_main(u_kept)[:, :, 0]) ** 2, axis=1)
    stray_wide = 1 - np.sum(np.abs(u_wide[:, j0 : j0 + 2, j0]) ** 2, axis=1)
    np.testing.assert_allclose(stray_kept, stray_wide, atol=1e-8)
    assert np.all(stray_kept > 1e-3)  # the opposite pair at 2 k g Delta_t ~ 2 Omega matters


def test_ladder_table_interpolates_the_exact_ladder() -> None:
    """The engine's interpolated ladder against the exact one at random atoms, inside the grid
    and beyond it (computed exactly there), to 2e-6 of every amplitude and population (1.1e-6
    measured; 5.3e-7 at 1.2 times the grid density: the h^4 of cubic splines)."""
    table = LadderTable(OMEGA, OFFSET, RECOIL, TAU_PI)
    rng = np.random.default_rng(11)
    omega = OMEGA * rng.uniform(0, 1, 3000)
    delta = OMEGA * np.concatenate([rng.normal(0, 2.0, 2990), rng.uniform(13, 20, 10)])
    got, exact = table(omega, delta), exact_ladder(omega, delta, OFFSET, RECOIL, TAU_PI)
    for g, e in zip(got, exact, strict=True):
        np.testing.assert_allclose(g, e, atol=2e-6)
    assert np.max(exact[1]) > 1e-2  # the strays are there to interpolate


def test_strays_are_counted_once() -> None:
    """With the opposite pair on, every atom's populations still add to one: the F=2 output
    over theta stays within [0, 1]; and the strays change the offset."""
    rng = np.random.default_rng(5)
    n = 50
    omegas = [OMEGA * rng.uniform(0.6, 1.0, n) for _ in range(3)]
    deltas = [OMEGA * rng.normal(0, 0.5, n) for _ in range(3)]
    phi = rng.uniform(0, 2 * math.pi, n)
    table = LadderTable(OMEGA, OFFSET, RECOIL, TAU_PI)
    A, C = atom_fringes(phi, omegas, deltas, (10e-6, 20e-6, 10e-6), table)
    assert np.all(A + np.abs(C) <= 1 + 1e-9) and np.all(A - np.abs(C) >= -1e-9)
    A0, _ = atom_fringes(phi, omegas, deltas, (10e-6, 20e-6, 10e-6))
    assert np.max(np.abs(A - A0)) > 1e-3
