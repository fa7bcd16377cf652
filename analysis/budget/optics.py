"""The optics of the budget: the correction of S0 for the detected fringe (finite pulses,
wavefront, rotation, apertures; analysis.model.fringe) and its terms.

The measured far-minus-close D (compensation removed with the model's cloud-mean compensation)
is, for the detected fringe, -S0_eff with

    S0_eff = -{[Phi_up(F) - Phi_dw(F)] - [Phi_up(C) - Phi_dw(C)] - [Phi*(nu_F) - Phi*(nu_C)]}

Phi_cloud(pos) = arg sum_i w_i C_i e^{i (phi_i + theta_i)} over the model's atoms (their gravity
and compensation phases at the campaign's detunings), times the finite-pulse response
(1 + (4/pi - 1) tau / T). So G = -G0 D / (S0 f), f = S0_eff / S0: the correction of G is
1/f - 1. Each optics number of the config (``optics``) has a stated uncertainty
(``tolerances``): its term is -(f(p + sigma) - f(p - sigma)) / (2 f) (the linear part) with the
curvature [f(p + sigma) + f(p - sigma) - 2 f] / (2 f) in quadrature, since the weights'
response is even in some of them (the mirror's residual rotation). The response factor is exact
for a uniform acceleration; the source's phase does not scale as T^2 exactly, so its correction
carries a term of half its size (ASSUMED). The opposite-k pair at the pi pulse
(analysis.model.opposite_k) moves with the pulse length, Rabi frequency and waist terms and
with the clouds' v_z (its detuning 2 k v is the velocity at the pi pulse, k g Delta_t); its
own term is the four-state chain's truncation, 2 % of its correction (the transfer change of
each atom is within 1 % rms of the engine's full ladder over the clouds' velocities, tested).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from analysis.budget.terms import Term
from analysis.model.fringe import FringeModel, OpticsState, response_factor
from analysis.model.trajectories import Atoms
from gctl.config.schema import ApparatusConfig

Array = NDArray[np.float64]
CLOUDS = ("upper", "lower")
EFFECTS = ("finite_pulses", "opposite_k", "wavefront", "rotation", "apertures")
NEEDS = {"opposite_k": ("finite_pulses",)}  # an effect of the pulses: treated with them on
OPPOSITE_K_MODEL_REL = 0.02  # the opposite-k chain's neglected states, of its correction


@dataclass(frozen=True)
class CloudAtoms:
    """One cloud's model atoms and their phases at close and far (gravity + compensation)."""

    atoms: Atoms
    phi_close_rad: Array
    phi_far_rad: Array


class DetectedSignal:
    """S0_eff of one k_eff direction for any OpticsState, on fixed atoms and phases: each
    cloud's detected phase relative to its plain mean, delta = arg sum_i a_i e^{i (phi_i -
    <phi>)}, far relative to close (small: no branch cut), so
    S0_eff = S0 - {[delta_up(F) - delta_dw(F)] - [delta_up(C) - delta_dw(C)]}
    (the plain means give D = -S0 exactly: the compensation's cloud mean is the model's,
    analysis.gvalue)."""

    def __init__(
        self, cfg: ApparatusConfig, k_sign: int, clouds: Mapping[str, CloudAtoms], s0_rad: float
    ) -> None:
        self.cfg = cfg
        self.k_sign = k_sign
        self.clouds = clouds
        self.s0_rad = s0_rad
        self.state = OpticsState.of(cfg.optics)

    def shift_rad(self, state: OpticsState, cfg: ApparatusConfig | None = None) -> float:
        """The detected far-minus-close phase minus the plain means' (upper minus lower)."""
        fm = FringeModel(cfg or self.cfg, self.k_sign)
        shift = 0.0
        for name, sign in (("upper", 1.0), ("lower", -1.0)):
            c = self.clouds[name]
            amp = fm.amplitude(c.atoms, state)
            z_far = np.sum(amp * np.exp(1j * (c.phi_far_rad - c.phi_far_rad.mean())))
            z_close = np.sum(amp * np.exp(1j * (c.phi_close_rad - c.phi_close_rad.mean())))
            shift += sign * float(np.angle(z_far * np.conj(z_close)))
        return shift

    def s0_eff(self, state: OpticsState, cfg: ApparatusConfig | None = None) -> float:
        return self.s0_rad - self.shift_rad(state, cfg)

    def factor(self, state: OpticsState, cfg: ApparatusConfig | None = None) -> float:
        c = cfg or self.cfg
        return self.s0_eff(state, c) / self.s0_rad * response_factor(c, state.pi2_s)


def _alone(cfg: ApparatusConfig, effect: str, with_it: bool = True) -> ApparatusConfig:
    """``cfg`` with only ``effect`` of the optics on (and what it needs; ``with_it`` false:
    only what it needs)."""
    on = {*NEEDS.get(effect, ()), *((effect,) if with_it else ())}
    update = {e: e in on for e in EFFECTS}
    return cfg.model_copy(update={"optics": cfg.optics.model_copy(update=update)})


@dataclass(frozen=True)
class OpticsResult:
    factor: float  # f: S0_eff / S0 (response included); G = -G0 D / (S0 f)
    corrections_rel: dict[str, float]  # the G correction of each effect alone, 1/f - 1
    # (opposite_k: beyond finite pulses alone)
    terms: list[Term]


def sample_term(sig: DetectedSignal, n_atoms: int) -> Term:
    """The rig's fixed sample of ``n_atoms`` antithetic atoms per cloud: the sampling error of
    its detected S0, from the model's atoms (pairs i, i + N/2 are antithetic, as the rig's):
    per cloud the detected phase difference linearized, S = sum w s / sum w (w_i = Re(a_i
    e^{i (phi_i - Phi)}), a_i the atom's amplitude, Phi the cloud's phase, s the phase close
    minus far), its linearization z_i = w_i (s_i - S) / <w>, averaged over
    each antithetic pair, std / sqrt(n / 2); the clouds add in quadrature."""
    fm = FringeModel(sig.cfg, sig.k_sign)
    var = 0.0
    for c in sig.clouds.values():
        w = np.ones(c.phi_close_rad.shape)
        if sig.cfg.optics.enabled:
            a = fm.amplitude(c.atoms, sig.state) * np.exp(1j * c.phi_close_rad)
            w = np.real(a * np.exp(-1j * np.angle(np.sum(a))))
        s = c.phi_close_rad - c.phi_far_rad
        z = w * (s - np.sum(w * s) / np.sum(w)) / np.mean(w)
        half = len(z) // 2
        pairs = 0.5 * (z[:half] + z[half : 2 * half])
        var += float(np.var(pairs, ddof=1)) / (n_atoms / 2)
    return Term(
        "rig: fixed atom sample",
        "Monte Carlo",
        "rad",
        float(n_atoms),
        float(np.sqrt(var)),
        -1.0 / sig.s0_rad,
        note=f"one antithetic sample of {n_atoms} atoms per cloud for every shot",
    )


def optics_terms(sig: DetectedSignal) -> OpticsResult:
    """The correction factor and the optics terms (none with ideal optics)."""
    cfg = sig.cfg
    o, tol, base = cfg.optics, cfg.tolerances, sig.state
    if not o.enabled:
        return OpticsResult(1.0, {}, [])
    f = sig.factor(base)
    corrections = {}
    for effect in EFFECTS:
        if getattr(o, effect) and all(getattr(o, e) for e in NEEDS.get(effect, ())):
            corrections[effect] = 1.0 / sig.factor(base, _alone(cfg, effect)) - 1.0
            if effect in NEEDS:
                corrections[effect] -= 1.0 / sig.factor(base, _alone(cfg, effect, False)) - 1.0
    rows: list[tuple[str, str, str, float, float, bool]] = [
        ("pi/2 pulse length", "pi2_s", "s", base.pi2_s, tol.pulse_duration_s, o.finite_pulses),
        ("pi pulse length", "pi_s", "s", base.pi_s, tol.pulse_duration_s, o.finite_pulses),
        ("Rabi frequency", "rabi_rel", "rel", 0.0, tol.rabi_frequency_rel, o.finite_pulses),
        ("beam waist", "waist_m", "m", base.waist_m, tol.beam_waist_m, o.finite_pulses),
        (
            "wavefront curvature",
            "curvature_1_m",
            "1/m",
            base.curvature_1_m,
            tol.wavefront_curvature_1_m,
            o.wavefront,
        ),
        (
            "rotation compensation",
            "rotation_residual",
            "rel",
            base.rotation_residual,
            tol.rotation_compensation_rel,
            o.rotation and o.rotation_compensation,
        ),
        ("tube radius", "tube_radius_m", "m", base.tube_radius_m, tol.tube_radius_m, o.apertures),
        (
            "detection radius",
            "detection_radius_m",
            "m",
            base.detection_radius_m,
            tol.detection_radius_m,
            o.apertures,
        ),
        (
            "detection time",
            "detection_delay_s",
            "s",
            base.detection_delay_s,
            tol.detection_delay_s,
            o.apertures,
        ),
    ]
    terms = []
    for label, attr, unit, value, sigma, active in rows:
        if not active or sigma == 0.0:
            continue
        plus, minus = (sig.factor(replace(base, **{attr: value + s * sigma})) for s in (1.0, -1.0))
        sens = -(plus - minus) / (2.0 * sigma * f)
        curv = (plus + minus - 2.0 * f) / (2.0 * f)
        terms.append(Term(f"optics: {label}", "optics", unit, value, sigma, sens, 1, abs(curv)))
    if "opposite_k" in corrections:
        corr = corrections["opposite_k"]
        terms.append(
            Term(
                "optics: opposite-k chain",
                "optics",
                "rel",
                corr,
                OPPOSITE_K_MODEL_REL * abs(corr),
                1.0,
                note="the four-state chain against the full ladder: 1 % rms of each atom's "
                "transfer change (tests); 2 % of the correction stated",
            )
        )
    if o.finite_pulses:
        resp = response_factor(cfg, base.pi2_s) - 1.0
        terms.append(
            Term(
                "optics: finite-pulse response",
                "optics",
                "rel",
                resp,
                0.5 * resp,
                1.0,
                note="(4/pi - 1) tau / T, exact for a uniform acceleration; half of it stated",
            )
        )
    return OpticsResult(f, corrections, terms)
