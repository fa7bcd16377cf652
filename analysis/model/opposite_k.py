"""The opposite-k_eff pair at the pi pulse: the analysis's treatment of each arm's nearest
off-resonant neighbour (the four-state chain, solved exactly per atom).

The retro-reflected beams also form the pair of opposite k_eff. It couples |F=1, p> to
|F=2, p - hbar k> and |F=2, p + hbar k> to |F=1, p + 2 hbar k>: at the pi pulse each arm's
state has one off-resonant neighbour. With n hbar k the momentum from arm b's state (n = 0:
arm b, |1, p>; n = 1: arm a, |2, p + hbar k>), in the frame of the resonant pair (detuning
delta) and measured from (E_0 + E_1) / 2, the energies are (E_n = p_n^2 / 2 m hbar plus the
hyperfine and laser terms of the rotating frame)

    e_-1 = delta / 2 - 2 k v      (arm b's neighbour |2, p - hbar k>)
    e_0 = -delta / 2,   e_1 = delta / 2
    e_2 = 2 k v + 4 w_r - delta / 2     (arm a's neighbour |1, p + 2 hbar k>)

k v the Doppler shift of the n = 0 state along k in the mirror's frame (at the pi pulse
k v = delta + k_sign k (v0 - g T) = delta + k_sign k g Delta_t), w_r = hbar k^2 / (2 m) the
recoil, neighbours coupled by Omega / 2. H is real symmetric, so U = exp(-i H tau) is
symmetric: the two arms' transfers are equal (m_a = m_b), and the pair enters each atom's fringe
as its transfer probability |m|^2 only: an atom selection, no phase of its own. The chain is
centred like the two-level pulse (analysis.model.fringe): diag(e^{i e_n tau / 2}) on each side.

Why exact and not perturbative: at the default 20 us pi pulse and Delta_t = 1 ms, arm b's
neighbour is |e_-1 - e_0| = 2 k g Delta_t = 3.7 Omega away, so (Omega / 2) / Delta = 0.13, but its
light shift over the pulse, (Omega / 2)^2 tau / Delta = 0.2 rad, is not small: second-order
time-dependent perturbation theory about the two-level pulse gets ~60 % of the transfer's change
on axis with k up (the wrong sign with k down); and in the clouds' tails (|delta| ~ 2 Omega) a
dressed state of the resonant pair crosses e_-1, where no expansion in (Omega / 2) / Delta
holds. The four states are the first order of the ladder (one opposite-k step from each arm).

Neglected: the states two steps away (|1, p - 2 hbar k>, E_-2 - E_0 = 4 w_r - 2 k v = 4.6 Omega
with k up and 8.3 Omega from e_-1; |2, p + 3 hbar k>): amplitude ~(Omega / 2)^2 / (Delta_-1
Delta_-2) ~ 0.015; each atom's transfer is off by 3e-4 rms over the clouds' velocities (1 % of
the pair's own change), up to ~1e-2 of an amplitude in the tails (tested against the full
ladder). At the pi/2 pulses k v ~ k g T (500 Omega): a light shift of ~1e-6 rad, common to close
and far, left out. Tests: the far-detuned light shift (Omega^2 / (4 Delta) of each level) and the
double-diffraction closed form at the apogee (v = 0, both pairs resonant).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]


def chain_energies(delta: Array, kv: Array, recoil: float) -> Array:
    """(N, 4): e_-1, e_0, e_1, e_2 (rad/s, module docstring)."""
    half = 0.5 * delta
    return np.stack([half - 2.0 * kv, -half, half, 2.0 * kv + 4.0 * recoil - half], axis=-1)


def chain_pulse(omega: Array, energies: Array, tau_s: float) -> CArray:
    """exp(-i H tau) (N, 4, 4) of the chain with ``energies`` (N, 4) and every coupling
    Omega / 2, centred: diag(e^{i e_n tau / 2}) on each side."""
    h = np.zeros((*omega.shape, 4, 4))
    i = np.arange(4)
    h[..., i, i] = energies
    h[..., i[:-1], i[1:]] = h[..., i[1:], i[:-1]] = 0.5 * omega[..., None]
    lam, vec = np.linalg.eigh(h)
    u = np.einsum("...ij,...j,...kj->...ik", vec, np.exp(-1j * lam * tau_s), vec)
    d = np.exp(0.5j * energies * tau_s)
    out: CArray = d[..., :, None] * u * d[..., None, :]
    return out


def opposite_k_pi_pulse(
    omega: Array, delta: Array, kv: Array, recoil: float, tau_s: float
) -> tuple[CArray, Array]:
    """(main block (N, 2, 2) over (n = 0, n = 1), population each arm leaves the pair (N, 2):
    arm b from n = 0, arm a from n = 1) of the pi pulse; ``kv`` the Doppler shift of arm b."""
    u = chain_pulse(omega, chain_energies(delta, kv, recoil), tau_s)
    main = u[..., 1:3, 1:3]
    lost = 1.0 - np.sum(np.abs(main) ** 2, axis=-2)
    return main, lost
