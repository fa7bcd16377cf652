"""Shared settings of the full-engine tests (imported by name: pytest puts this folder on
sys.path)."""

from __future__ import annotations

from sim_backend.config import FullEngine

# Every effect beyond the analysis model off: the model's physics, the agreement check.
MODEL_PHYSICS = FullEngine(
    rotation=False,
    gradient_tensor=False,
    finite_pulses=False,
    wavefront=False,
    apertures=False,
    real_apparatus=False,
)


def only(**effects: object) -> FullEngine:
    """MODEL_PHYSICS with some settings changed."""
    return MODEL_PHYSICS.model_copy(update=effects)
