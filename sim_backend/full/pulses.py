"""Finite Raman pulses: each atom's two-level dynamics, and the cloud's fringe as a sum of atoms.

A square pulse of Rabi frequency Omega and detuning delta (rad/s), coupling phase phi, in the
basis (|1>, |2>): H = (hbar / 2) [[-delta, Omega e^{-i phi}], [Omega e^{i phi}, delta]],
U = cos(W tau / 2) - i sin(W tau / 2) (2 H / hbar) / W, W = sqrt(Omega^2 + delta^2). The free
evolution between pulse centres is in the point-pulse phase already (paths.py: the laser phases
at the centres, the dark-time detuning phase being its time integral), so each pulse enters
centred, U~ = V(-tau / 2) U V(-tau / 2) with V(t) = exp(i delta t sigma_z / 2), and the point
phase as the coupling phase of the last pulse. In a uniform acceleration this reproduces the
sensitivity-function result of Cheinet et al., IEEE TIM 57, 1141 (2008) (tested).

delta_j = k_eff v_j (v_j the atom's velocity along k relative to the chirp at pulse j),
Omega_j = Omega_0 exp(-2 r_j^2 / w^2) (two-photon Rabi frequency ~ intensity of a Gaussian beam
of 1/e^2 radius w), Omega_0 = pi / tau_pi. An atom's output P(theta) = A + Re(C e^{i theta}) for a
common phase theta (three evaluations give A and C exactly: P is first-harmonic in theta); a
cloud's output is the sum over its detected atoms, P = <A> + Re(<C> e^{i theta}), i.e. offset
<A>, contrast 2 |<C>| and phase arg(-<C>) (ideal pulses: C = -e^{i Phi} / 2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]


@dataclass(frozen=True)
class Fringe:
    """A cloud's output: offset, contrast and phase (rad), from its detected atoms."""

    offset: float
    contrast: float
    phase_rad: float
    detected_fraction: float


def centred_pulse(omega: Array, delta: Array, tau_s: float, phi: Array | float = 0.0) -> CArray:
    """U~ of shape (N, 2, 2): the pulse with the dark evolution of its duration removed."""
    W = np.sqrt(omega * omega + delta * delta)
    c, s = np.cos(0.5 * W * tau_s), np.sin(0.5 * W * tau_s)
    sw = np.where(W > 0, s / np.where(W > 0, W, 1.0), 0.5 * tau_s)
    e = np.exp(1j * np.asarray(phi))
    U = np.empty((*omega.shape, 2, 2), complex)
    U[..., 0, 0] = c + 1j * sw * delta
    U[..., 1, 1] = c - 1j * sw * delta
    U[..., 0, 1] = -1j * sw * omega / e
    U[..., 1, 0] = -1j * sw * omega * e
    half = np.exp(-0.5j * delta * 0.5 * tau_s)  # V(-tau/2) = diag(e^{-i d t/2}, e^{+i d t/2})
    v = np.stack([half, np.conj(half)], axis=-1)
    return v[..., :, None] * U * v[..., None, :]


def atom_fringes(
    phi_rad: Array, omegas: list[Array], deltas: list[Array], taus_s: tuple[float, float, float]
) -> tuple[Array, CArray]:
    """(A, C) per atom for the pi/2 - pi - pi/2 sequence, point phases ``phi_rad``."""
    u1 = centred_pulse(omegas[0], deltas[0], taus_s[0])
    u2 = centred_pulse(omegas[1], deltas[1], taus_s[1])
    psi = np.einsum("nij,nj->ni", u2, u1[..., :, 0])
    p = []
    for theta in (0.0, 0.5 * np.pi, np.pi):
        u3 = centred_pulse(omegas[2], deltas[2], taus_s[2], phi_rad + theta)
        amp = u3[:, 1, 0] * psi[:, 0] + u3[:, 1, 1] * psi[:, 1]
        p.append(np.abs(amp) ** 2)
    A = 0.5 * (p[0] + p[2])
    C = 0.5 * (p[0] - p[2]) - 1j * (p[1] - A)
    return A, C


def cloud_fringe(A: Array, C: CArray, weight: Array) -> Fringe:
    """The summed output of the atoms with ``weight`` (1 detected, 0 lost)."""
    n = float(weight.sum())
    if n == 0:
        return Fringe(0.5, 0.0, 0.0, 0.0)
    a = float(np.dot(weight, A) / n)
    c = complex(np.dot(weight, C) / n)
    return Fringe(a, 2.0 * abs(c), float(np.angle(-c)), n / len(weight))
