"""The running G estimate shown while a campaign runs (the result of record is
analysis.campaign.analyze_log on the finished log).

Per measurement block and k_sign: direct ellipse fit, then the measured gravity phase
g = phi - Phi_B(model) - compensation(model, logged detuning). Per pattern cycle and k_sign:
(mean g close - mean g far) / (model gravity close - far), which rejects drifts linear over the
cycle (FCCF) and the Earth's gradient. G = G_nominal * mean ratio; std from the cycle scatter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gctl.protocol.messages import CoilSettings
from gctl.sequencer.predict import Predictions
from gctl.sequencer.scan import ellipse_phase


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
    """G from block phases; None until a cycle has both positions. O(len(blocks))."""
    groups: dict[tuple[int, int], dict[str, list[float]]] = {}
    for b in blocks:
        by_pos = groups.setdefault((b.ordinal // pattern_len, b.k_sign), {"close": [], "far": []})
        by_pos[b.position].append(b.gravity_rad)
    ratios = []
    for (_cycle, k), by_pos in sorted(groups.items()):
        if by_pos["close"] and by_pos["far"]:
            model = predictions.gravity_rad("close", k) - predictions.gravity_rad("far", k)
            ratios.append((np.mean(by_pos["close"]) - np.mean(by_pos["far"])) / model)
    if not ratios:
        return None
    ratio = float(np.mean(ratios))
    std = float(np.std(ratios, ddof=1) / np.sqrt(len(ratios))) if len(ratios) > 1 else np.nan
    g_nom = predictions.cfg.constants.G_m3_kg_s2
    n_cycles = len({cycle for cycle, _k in groups})
    return GEstimate(g_nom * ratio, g_nom * std, ratio, n_cycles, blocks)
