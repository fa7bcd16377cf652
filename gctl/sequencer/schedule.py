"""Expand a plan into blocks, check it against the rig's limits, estimate its cost."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from gctl.config.schema import ApparatusConfig
from gctl.limits import CoilLimits, LimitError, RamanLimits, SourceMassLimits
from gctl.protocol.apparatus import coil_settings
from gctl.protocol.messages import Message, RamanSettings, SourceMassSettings
from gctl.sequencer.plan import LETTERS, CampaignPlan, Position

# Measured on simulator logs (benchmarks/bench_campaign.py: 83 B/shot, zstd), rounded up.
LOG_BYTES_PER_SHOT = 100


@dataclass(frozen=True)
class BlockSpec:
    """A block to run. Scan blocks: detuning = predicted Delta nu_0 + ``offset_hz``;
    measurement blocks: the scanned (or predicted) Delta nu_0 times (1 + offset_rel)."""

    kind: str  # "scan" or "measure"
    position: Position
    n_shots: int
    k_sign: int
    k_reversal: bool
    pulse_enabled: bool
    offset_hz: float = 0.0


def scan_blocks(plan: CampaignPlan) -> list[BlockSpec]:
    s = plan.scan
    if not s.enabled:
        return []
    return [
        BlockSpec("scan", pos, s.shots_per_point, s.k_sign, False, True, off)
        for pos in s.positions
        for off in s.offsets_hz
    ]


def measurement_blocks(plan: CampaignPlan) -> list[BlockSpec]:
    """ceil(total / per block) blocks following the pattern; the last one may be shorter."""
    m = plan.measurement
    n_blocks = math.ceil(m.total_shots / m.shots_per_block)
    blocks = []
    for i in range(n_blocks):
        n = min(m.shots_per_block, m.total_shots - i * m.shots_per_block)
        pos = LETTERS[m.pattern[i % len(m.pattern)]]
        blocks.append(BlockSpec("measure", pos, n, m.k_sign, m.k_reversal, m.pulse_enabled))
    return blocks


@dataclass(frozen=True)
class PlanCost:
    n_shots: int
    n_blocks: int
    n_moves: int
    instrument_time_s: float
    log_bytes: int

    def summary_lines(self) -> list[str]:
        h = self.instrument_time_s / 3600.0
        return [
            f"plan: {self.n_shots} shots in {self.n_blocks} blocks, {self.n_moves} mass moves",
            f"estimated time on the instrument: {h:.2f} h; log size about "
            f"{self.log_bytes / 1e6:.1f} MB",
        ]


def cost(plan: CampaignPlan, blocks: list[BlockSpec], start: str | None = None) -> PlanCost:
    moves, here = 0, start
    for b in blocks:
        moves += b.position != here
        here = b.position
    n = sum(b.n_shots for b in blocks)
    t = n * plan.timing.cycle_time_s + moves * plan.timing.mass_move_time_s
    return PlanCost(n, len(blocks), moves, t, n * LOG_BYTES_PER_SHOT)


@dataclass(frozen=True)
class RigLimits:
    raman: RamanLimits
    source_mass: SourceMassLimits
    coils: CoilLimits


def check_plan(
    plan: CampaignPlan,
    cfg: ApparatusConfig,
    limits: RigLimits,
    predicted_delta_nu0_hz: dict[str, float],
) -> list[str]:
    """Every limit the plan would break (empty: fine). Measurement detunings are checked at the
    predicted Delta nu_0; the scanned value is checked again when it is commanded."""
    problems: list[str] = []

    def check(fn: Callable[[Any], None], settings: Message) -> None:
        try:
            fn(settings)
        except LimitError as exc:
            if str(exc) not in problems:
                problems.append(str(exc))

    m = plan.measurement
    positions = set(plan.scan.positions if plan.scan.enabled else ()) | {
        LETTERS[c] for c in m.pattern
    }
    T = cfg.interferometer.T_s
    for pos in sorted(positions):
        check(limits.source_mass.check, SourceMassSettings(position=pos))
        dnu0 = predicted_delta_nu0_hz[pos]
        detunings = [dnu0 * (1.0 + m.detuning_offset_rel)]
        if plan.scan.enabled and pos in plan.scan.positions:
            detunings += [dnu0 + off for off in plan.scan.offsets_hz]
        for det in detunings:
            for k in {plan.scan.k_sign, m.k_sign, -m.k_sign if m.k_reversal else m.k_sign}:
                check(limits.raman.check, RamanSettings(detuning_hz=det, k_sign=k, T_s=T))
    coils = coil_settings(cfg.coils)
    for enabled in {m.pulse_enabled, True}:
        check(limits.coils.check, coils.model_copy(update={"pulse_enabled": enabled}))
    return problems
