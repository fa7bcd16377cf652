"""Drift tracking of a long campaign: a servo of the gradient compensation that keeps the
measurement blocks' ellipse phase near pi/2.

The differential phase drifts (the simulator's default: 2 mrad/h plus a 1 mrad sine; a 3e6-shot
campaign at 1.5 s per shot lasts 52 days, ~2.5 rad). Left alone, the blocks reach 0 or pi after
~1.7e6 shots, where the ellipse phase folds and the blocks are flagged. After each complete
unit of the pattern (FCCF) the servo compares the mean ellipse phase of the unit's blocks with
pi/2; beyond ``threshold_rad`` it shifts the detuning of both positions by

    Delta nu = -(Phi_unit - pi/2) / (dPhi/dnu),

dPhi/dnu the model's compensation slope (the Predictor port; -8 pi k / c times the cloud
separation at the pi pulse, kinematics only, the same at both positions). Not the scan fit's
slope: a drift during the scan (scanned in increasing detuning) biases it, by +0.0125 rad/MHz
at 0.1 rad/h against the true -0.019 rad/MHz, and a servo with that gain oscillates. A step
lands between units, so every unit has one detuning per position; the analysis removes each
block's compensation phase at its logged detuning (analysis.campaign), and a common shift
cancels in far-minus-close. Each step is logged as an event. The servo reads the ellipse
phases through the LiveAnalysis port (``unit_phase_rad``), never the analysis itself.
"""

from __future__ import annotations

import math

from gctl.sequencer.plan import DriftServoPlan

TARGET_RAD = math.pi / 2


class DriftServo:
    """The detuning offset (Hz) added to every measurement block's detuning."""

    def __init__(self, plan: DriftServoPlan) -> None:
        self.plan = plan
        self.offset_hz = 0.0
        self._units_seen = 0

    def update(self, units: int, phase_rad: float, slope_rad_per_hz: float) -> str | None:
        """After a block: ``units`` complete units so far, ``phase_rad`` the mean ellipse phase
        of the last. Returns the event message of a detuning step, None if the servo did not
        act (off, no new unit, within the threshold, or no scan slope)."""
        if not self.plan.enabled or units <= self._units_seen:
            return None
        self._units_seen = units
        error = phase_rad - TARGET_RAD
        if not abs(error) > self.plan.threshold_rad or not slope_rad_per_hz:
            return None
        step = -error / slope_rad_per_hz
        self.offset_hz += step
        return (
            f"drift servo: unit {units} phase {phase_rad:.4f} rad ({error:+.4f} from pi/2); "
            f"detuning of both positions {step / 1e6:+.6f} MHz, offset now "
            f"{self.offset_hz / 1e6:+.6f} MHz"
        )
