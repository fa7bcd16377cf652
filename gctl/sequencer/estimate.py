"""A simple G estimate, used until analysis.campaign.analyze_log exists (then swap
``estimate_g`` for it). Kept in this one module on purpose.

Per measurement block and k_sign: direct ellipse fit, then the measured gravity phase
g = phi - Phi_B(model) - compensation(model, logged detuning). Per pattern cycle and k_sign:
(mean g close - mean g far) / (model gravity close - far), which rejects drifts linear over the
cycle (FCCF) and the Earth's gradient. G = G_nominal * mean ratio; std from the cycle scatter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gctl.logfile import CampaignLog
from gctl.protocol.messages import CoilSettings
from gctl.sequencer.predict import Predictions
from gctl.sequencer.scan import ellipse_phase

METHOD = "gctl.sequencer.estimate (simple: direct ellipse fits, close-minus-far per cycle)"


@dataclass(frozen=True)
class BlockPhase:
    ordinal: int  # position among the measurement blocks (0, 1, ...)
    position: str
    k_sign: int
    detuning_hz: float
    n_shots: int
    phi_rad: float
    phi_std_rad: float
    gravity_rad: float  # phi - Phi_B - compensation


@dataclass(frozen=True)
class GEstimate:
    G_m3_kg_s2: float
    G_std_m3_kg_s2: float
    ratio_to_nominal: float
    n_cycles: int
    blocks: list[BlockPhase]
    method: str = METHOD

    def summary_lines(self) -> list[str]:
        lines = [f"{'block':>5} {'pos':>5} {'k':>2} {'shots':>5} {'phi (rad)':>12} {'+-':>9}"]
        for b in self.blocks:
            lines.append(
                f"{b.ordinal:5d} {b.position:>5} {b.k_sign:+2d} {b.n_shots:5d} "
                f"{b.phi_rad:12.6f} {b.phi_std_rad:9.2e}"
            )
        rel = self.G_std_m3_kg_s2 / self.G_m3_kg_s2 if self.G_m3_kg_s2 else float("nan")
        lines.append(
            f"G = {self.G_m3_kg_s2:.6e} +- {self.G_std_m3_kg_s2:.1e} m^3 kg^-1 s^-2 "
            f"({rel:.1e} relative; G/G_nominal = {self.ratio_to_nominal:.6f}, "
            f"{self.n_cycles} cycles)"
        )
        lines.append(f"estimate: {self.method}")
        return lines


def block_phases(
    ordinal: int,
    position: str,
    detuning_hz: float,
    coils: CoilSettings,
    k_sign: NDArray[np.integer],
    p_upper: NDArray[np.floating],
    p_lower: NDArray[np.floating],
    predictions: Predictions,
) -> list[BlockPhase]:
    """One BlockPhase per k_sign present in the block."""
    out = []
    for k in sorted({int(v) for v in k_sign}, reverse=True):
        sel = k_sign == k
        ph = ellipse_phase(p_lower[sel], p_upper[sel], f"block {ordinal} k={k:+d}")
        g = (
            ph.phi_rad
            - predictions.phi_b_rad(coils, k)
            - predictions.compensation_rad(detuning_hz, k)
        )
        out.append(
            BlockPhase(ordinal, position, k, detuning_hz, int(sel.sum()), ph.phi_rad, ph.std_rad, g)
        )
    return out


def combine(
    blocks: list[BlockPhase], pattern_len: int, predictions: Predictions
) -> GEstimate | None:
    """G from block phases; None until a cycle has both positions."""
    ratios = []
    cycles = sorted({b.ordinal // pattern_len for b in blocks})
    for cycle in cycles:
        for k in (1, -1):
            mine = [b for b in blocks if b.ordinal // pattern_len == cycle and b.k_sign == k]
            close = [b.gravity_rad for b in mine if b.position == "close"]
            far = [b.gravity_rad for b in mine if b.position == "far"]
            if close and far:
                model = predictions.gravity_rad("close", k) - predictions.gravity_rad("far", k)
                ratios.append((np.mean(close) - np.mean(far)) / model)
    if not ratios:
        return None
    ratio = float(np.mean(ratios))
    std = float(np.std(ratios, ddof=1) / np.sqrt(len(ratios))) if len(ratios) > 1 else np.nan
    g_nom = predictions.cfg.constants.G_m3_kg_s2
    return GEstimate(g_nom * ratio, g_nom * std, ratio, len(cycles), blocks)


def estimate_g(log: CampaignLog, predictions: Predictions) -> GEstimate | None:
    """The simple estimate from a campaign log (measurement blocks only)."""
    if log.run_start is None:
        raise ValueError(f"{log.path}: no run-start record")
    pattern_len = len(log.run_start.plan["measurement"]["pattern"])
    s = log.shots
    phases: list[BlockPhase] = []
    measure = [b for b in sorted(log.blocks, key=lambda b: b.index) if b.kind == "measure"]
    for ordinal, block in enumerate(measure):
        sel = s["block"] == block.index
        if sel.sum() < 6:
            continue
        i = int(np.argmax(sel))
        coils = CoilSettings(
            bias_current_a=float(s["bias_current_a"][i]),
            short_current_a=float(s["short_current_a"][i]),
            pulse_start_after_pi_s=float(s["pulse_start_after_pi_s"][i]),
            pulse_duration_s=float(s["pulse_duration_s"][i]),
            pulse_enabled=bool(s["pulse_enabled"][i]),
        )
        phases += block_phases(
            ordinal,
            block.position,
            float(s["detuning_hz"][i]),
            coils,
            s["k_sign"][sel],
            s["p_upper"][sel],
            s["p_lower"][sel],
            predictions,
        )
    return combine(phases, pattern_len, predictions)
