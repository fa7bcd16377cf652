"""Finite Raman pulses: each atom's pulse dynamics, and the cloud's fringe as a sum of atoms.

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
of 1/e^2 radius w), Omega_0 = pi / tau_pi.

Paths. A pulse that fails to transfer (an off-resonant or weakly driven atom) leaves part of an
arm on a path that does not close: at the last pulse it is v_rec T (2.6 mm) from the closed
pair, far beyond the coherence length of a thermal atom (~0.2 um), so it adds to the detected
population without interfering. The output of an atom is therefore the closed pair's coherent
amplitude plus the open paths' populations: P(theta) = A + Re(C e^{i theta}) for a common phase
theta, C from the closed pair only (three evaluations give it exactly), A with the open paths.
A cloud's output is the sum over its detected atoms, offset <A>, contrast 2 |<C>| and phase
arg(-<C>) (ideal pulses: A = 1/2, C = -e^{i Phi} / 2).

The opposite-k transition. The retro-reflected beams also form the pair of opposite k_eff, which
couples |F=1, p> to |F=2, p - hbar k> (and |F=2, p> to |F=1, p + hbar k>): a ladder of momentum
states n (p + n hbar k, F=1 for even n, F=2 for odd), energies in the frame of the chirp

    E_n = n k v + n^2 w_r + [n odd] (delta - k v - w_r),     w_r = hbar k^2 / (2 m),

v the velocity along k of the n = 0 state in the frame of the retro mirror (E_0 = 0, E_1 =
delta), neighbours coupled by Omega / 2. At the pi pulse v = g Delta_t (the clouds' apogee is
Delta_t = 1 ms later: the paper's velocity selection) and the opposite pair is only 2 k v =
5.9e5 rad/s ~ 3.7 Omega off resonance (k = 2.99e7 /m at 420 nm, the 20 us pi pulse): it takes
a velocity-dependent part of each arm out of the interferometer. Further down the ladder
E_-3 - E_-2 = 2 k (v_rec - v) + delta = 4.6 Omega + delta (v = 9.8 mm/s, v_rec = 21.8 mm/s);
the ladder is kept from n = -5 to 6 (``LADDER``: six more states change the amplitudes by
1e-14, six fewer by 1.3e-5; tests/full/test_pulses.py). At the pi/2 pulses v ~ g T and
2 k v ~ 1.3e8 rad/s ~ 800 Omega: a population of ~(Omega / 2 k v)^2 ~ 2e-6 and a phase of
~Omega^2 tau / (8 k v) ~ 5e-7 rad, common to close and far, left out. A chain
has no closed loops, so the coupling phases of the opposite pair cancel from every amplitude;
the ladder's states other than 0 and 1 leave the interferometer (2 v_rec T away) and are
detected with the probability the last pulse gives them on their own resonance.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]
LADDER = range(-5, 7)  # momentum states n of the pi pulse's ladder (converged to 2e-9: tested)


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


def ladder_energies(delta: Array, kv: Array, recoil: float, n: int) -> Array:
    """E_n (rad/s) of the momentum ladder (module docstring)."""
    odd = n % 2 == 1
    return n * kv + n * n * recoil + (delta - kv - recoil if odd else 0.0)


def ladder_pulse(
    omega: Array, delta: Array, kv: Array, recoil: float, tau_s: float, states: range = LADDER
) -> CArray:
    """U~ of shape (N, M, M) over the ladder's ``states`` (must hold 0 and 1), centred like
    ``centred_pulse`` (the diagonal measured from (E_0 + E_1) / 2, dark evolution removed)."""
    diag = np.stack([ladder_energies(delta, kv, recoil, n) - 0.5 * delta for n in states], -1)
    m = len(states)
    H = np.zeros((*omega.shape, m, m))
    idx = np.arange(m)
    H[..., idx, idx] = diag
    H[..., idx[:-1], idx[1:]] = H[..., idx[1:], idx[:-1]] = 0.5 * omega[..., None]
    lam, vec = np.linalg.eigh(H)
    U = np.einsum("...ij,...j,...kj->...ik", vec, np.exp(-1j * lam * tau_s), vec)
    d = np.exp(0.5j * diag * tau_s)
    return d[..., :, None] * U * d[..., None, :]


class LadderTable:
    """The pi pulse's ladder for every atom of an engine, interpolated: at the pi pulse k v =
    delta + kv_offset (the chirp's nominal velocity k g Delta_t plus the atom's Doppler
    detuning), so each atom's ladder depends on (Omega, delta) only. Cubic B-splines
    (scipy.ndimage) on a grid of step Omega_0 / ``per_omega0`` over Omega in [0, Omega_0] and
    delta in +-12 Omega_0 (``PAD`` steps more on each side, away from the filter's edges) of
    the main block and of the stray populations (from arm b and arm a); an atom outside the
    grid is propagated exactly. Interpolation error < 2e-6 of an amplitude (tested; smooth in
    (Omega, delta), so common to close and far), one 12 x 12 eigensolve per grid node instead
    of one per atom and state. ``ladder_table`` keeps one per pulse."""

    def __init__(
        self, omega0: float, kv_offset: float, recoil: float, tau_s: float, per_omega0: int = 20
    ) -> None:
        from scipy.ndimage import spline_filter

        self.omega0, self.kv_offset, self.recoil, self.tau_s = omega0, kv_offset, recoil, tau_s
        self.step = omega0 / per_omega0
        self.half_width = 12.0 * omega0
        self._x0, self._y0 = -PAD * self.step, -self.half_width - PAD * self.step
        x = self._x0 + self.step * np.arange(per_omega0 + 1 + 2 * PAD)
        y = self._y0 + self.step * np.arange(24 * per_omega0 + 1 + 2 * PAD)
        om, de = (g.ravel() for g in np.meshgrid(x, y, indexing="ij"))
        columns = _ladder_columns(ladder_pulse(om, de, de + kv_offset, recoil, tau_s))
        self._coef = [spline_filter(c.reshape(len(x), len(y)), order=3) for c in columns]

    def __call__(self, omega: Array, delta: Array) -> tuple[CArray, Array, Array]:
        """(main block (N, 2, 2), stray populations of arm b and arm a (N, M - 2)) per atom."""
        from scipy.ndimage import map_coordinates

        inside = np.abs(delta) <= self.half_width
        at = np.stack([(omega[inside] - self._x0), (delta[inside] - self._y0)]) / self.step
        cols = np.empty((_N_COLUMNS, len(omega)))
        for j, coef in enumerate(self._coef):
            cols[j, inside] = map_coordinates(coef, at, order=3, prefilter=False)
        if not inside.all():
            out = ~inside
            exact = ladder_pulse(
                omega[out], delta[out], delta[out] + self.kv_offset, self.recoil, self.tau_s
            )
            cols[:, out] = np.stack(_ladder_columns(exact))
        return _from_columns(cols)


@functools.lru_cache(maxsize=8)
def ladder_table(omega0: float, kv_offset: float, recoil: float, tau_s: float) -> LadderTable:
    """One LadderTable per pi pulse and k (every engine of a process shares it)."""
    return LadderTable(omega0, kv_offset, recoil, tau_s)


PAD = 10  # grid steps beyond the domain: the spline filter's edge error decays 0.27 per step
_STRAYS = [i for i, n in enumerate(LADDER) if n not in (0, 1)]
_N_COLUMNS = 8 + 2 * len(_STRAYS)


def _ladder_columns(u: CArray) -> list[Array]:
    """The real functions a LadderTable interpolates: Re and Im of the main block, then the
    populations each arm leaves in each stray state."""
    i0 = LADDER.index(0)
    main = u[:, i0 : i0 + 2, i0 : i0 + 2].reshape(-1, 4)
    cols = [main[:, j].real for j in range(4)] + [main[:, j].imag for j in range(4)]
    cols += [np.abs(u[:, i, i0]) ** 2 for i in _STRAYS]
    cols += [np.abs(u[:, i, i0 + 1]) ** 2 for i in _STRAYS]
    return cols


def _from_columns(cols: Array) -> tuple[CArray, Array, Array]:
    main = (cols[0:4] + 1j * cols[4:8]).T.reshape(-1, 2, 2)
    k = len(_STRAYS)
    return main, cols[8 : 8 + k].T, cols[8 + k :].T


def exact_ladder(
    omega: Array, delta: Array, kv_offset: float, recoil: float, tau_s: float
) -> tuple[CArray, Array, Array]:
    """What LadderTable interpolates, computed per atom (the reference of its test)."""
    return _from_columns(
        np.stack(_ladder_columns(ladder_pulse(omega, delta, delta + kv_offset, recoil, tau_s)))
    )


def transfer(omega: Array, delta: Array, tau_s: float) -> Array:
    """Rabi's transfer probability of a square pulse: Omega^2 / W^2 sin^2(W tau / 2)."""
    W2 = omega * omega + delta * delta
    return (
        np.where(W2 > 0, omega * omega / np.where(W2 > 0, W2, 1.0), 0.0)
        * np.sin(0.5 * np.sqrt(W2) * tau_s) ** 2
    )


def atom_fringes(
    phi_rad: Array,
    omegas: list[Array],
    deltas: list[Array],
    taus_s: tuple[float, float, float],
    ladder: LadderTable | None = None,
) -> tuple[Array, CArray]:
    """(A, C) per atom for the pi/2 - pi - pi/2 sequence, point phases ``phi_rad``: the closed
    pair coherently, the open paths (and, with the opposite-k ``ladder`` of the pi pulse, its
    stray states) as populations."""
    u1 = centred_pulse(omegas[0], deltas[0], taus_s[0])
    b, a = u1[:, 0, 0], u1[:, 1, 0]  # arm b stays in |1, p>, arm a is kicked to |2, p + hk>
    if ladder is None:
        u2 = centred_pulse(omegas[1], deltas[1], taus_s[1])
        stray = np.zeros(len(phi_rad))
    else:
        u2, from_b, from_a = ladder(omegas[1], deltas[1])
        population = from_b * np.abs(b[:, None]) ** 2 + from_a * np.abs(a[:, None]) ** 2
        stray = _stray_detected(population, omegas[2], deltas[2], taus_s[2], ladder.recoil)
    closed_1, closed_2 = u2[:, 0, 1] * a, u2[:, 1, 0] * b  # arm a in |1, p>, arm b in |2, p + hk>
    open_1, open_2 = np.abs(u2[:, 0, 0] * b) ** 2, np.abs(u2[:, 1, 1] * a) ** 2
    p = []
    for theta in (0.0, 0.5 * np.pi, np.pi):
        u3 = centred_pulse(omegas[2], deltas[2], taus_s[2], phi_rad + theta)
        p.append(np.abs(u3[:, 1, 0] * closed_1 + u3[:, 1, 1] * closed_2) ** 2)
    u3 = centred_pulse(omegas[2], deltas[2], taus_s[2])
    A = 0.5 * (p[0] + p[2])
    C = 0.5 * (p[0] - p[2]) - 1j * (p[1] - A)
    A = A + np.abs(u3[:, 1, 0]) ** 2 * open_1 + np.abs(u3[:, 1, 1]) ** 2 * open_2 + stray
    return A, C


def _stray_detected(
    population: Array, omega3: Array, delta3: Array, tau3_s: float, recoil: float
) -> Array:
    """The F=2 population, after the last pulse, of the stray states of the pi pulse (each
    arm's share apart: the arms are v_rec T apart), each driven by the last pulse with its
    neighbour of the selected pair: n <-> n + 1 from F=1 (detuning E_n+1 - E_n = 2 n w_r +
    delta), n <-> n - 1 from F=2 (-(2 (n - 1) w_r + delta)); k v cancels from both."""
    out = np.zeros(len(delta3))
    for j, i in enumerate(_STRAYS):
        n = LADDER[i]
        f2 = n % 2 == 1
        detuning = 2.0 * (n - 1 if f2 else n) * recoil + delta3
        moved = transfer(omega3, detuning, tau3_s)
        out += population[:, j] * (1.0 - moved if f2 else moved)
    return out


def cloud_fringe(A: Array, C: CArray, weight: Array) -> Fringe:
    """The summed output of the atoms with ``weight`` (1 detected, 0 lost)."""
    n = float(weight.sum())
    if n == 0:
        return Fringe(0.5, 0.0, 0.0, 0.0)
    a = float(np.dot(weight, A) / n)
    c = complex(np.dot(weight, C) / n)
    return Fringe(a, 2.0 * abs(c), float(np.angle(-c)), n / len(weight))
