"""The running G estimate shown while a campaign runs: the end-of-run reduction
(analysis.campaign, without the systematic budget) on the measurement blocks taken so far.

Each block is fitted once, when it completes (analysis.blocks.fit_block); the far-minus-close
units and G = -G0 D / S0 (analysis.gvalue) are then recomputed from the block phases, O(blocks)
with the model phases cached. With the same AnalysisSettings, the estimate after the last block
is the G of analysis.campaign.analyze on the finished log.
"""

from __future__ import annotations

from analysis.blocks import BlockPhase, fit_block
from analysis.campaign import reduce_measurement
from analysis.gvalue import AnalysisSettings, CampaignModel, GResult
from gctl.config.schema import ApparatusConfig
from gctl.sequencer.plan import LETTERS, MeasurementPlan
from gctl.sequencer.work import BlockData


class LiveEstimate:
    """Block phases and G so far; ``g`` is None until a k_eff direction has 2 complete units."""

    def __init__(
        self, cfg: ApparatusConfig, plan: MeasurementPlan, settings: AnalysisSettings | None = None
    ) -> None:
        settings = (settings or AnalysisSettings()).model_copy(update={"systematics": False})
        self.model = CampaignModel(cfg, settings)
        self.plan = plan
        self.blocks: list[BlockPhase] = []
        self.g: GResult | None = None

    def add(self, index: int, position: str, data: BlockData) -> list[BlockPhase]:
        """Fit measurement block ``index`` and update ``g``; returns its phases (one per k)."""
        phases = fit_block(
            index,
            "measure",
            position,
            data.detuning_hz,
            data.k_sign,
            data.timestamp_s,
            data.p_upper,
            data.p_lower,
        )
        self.blocks += phases
        self.g = reduce_measurement(self.blocks, self.plan.pattern, self.model).g
        return phases

    def warm(self) -> None:
        """Compute the model phases G needs (S0 per k_eff direction) now, not between blocks."""
        m = self.plan
        for k in (m.k_sign, -m.k_sign) if m.k_reversal else (m.k_sign,):
            for position in LETTERS.values():
                self.model.source_rad(k, position)
