"""The drift servo (gctl.sequencer.drift) keeps the measurement blocks near pi/2 under a phase
drift that would otherwise walk them towards pi, and the analysis of the servoed log still
recovers G (the common detuning steps cancel in far-minus-close)."""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import pytest
from proc_utils import FAST_SIM, small_plan

from gctl.sequencer.drift import DriftServo
from gctl.sequencer.plan import DriftServoPlan

GCTL = str(Path(__file__).resolve().parents[2] / ".venv" / "bin" / "gctl")
SLOPE = -1.9e-8  # rad/Hz


def test_servo_steps_once_per_unit_beyond_the_threshold() -> None:
    servo = DriftServo(DriftServoPlan(threshold_rad=0.2))
    assert servo.update(1, math.pi / 2 + 0.1, SLOPE) is None  # within the threshold
    message = servo.update(2, math.pi / 2 + 0.3, SLOPE)
    assert message is not None and "unit 2" in message
    assert servo.offset_hz == pytest.approx(-0.3 / SLOPE)  # brings the phase back to pi/2
    assert servo.update(2, math.pi / 2 + 0.3, SLOPE) is None  # same unit: no second step
    assert servo.update(3, float("nan"), SLOPE) is None  # no usable unit
    off = DriftServo(DriftServoPlan(enabled=False))
    assert off.update(1, 3.0, SLOPE) is None and off.offset_hz == 0.0


def run(tmp_path: Path, name: str, *extra: str) -> dict:
    plan = tmp_path / "plan.toml"
    plan.write_text(small_plan("servo", shots_per_point=100, total_shots=6000))
    argv = [GCTL, "campaign", "run", str(plan), "--out", str(tmp_path / f"{name}.mcap"), "--json"]
    argv += [*FAST_SIM, "--analysis-atoms", "500", "--sim-set", "drift.rate_rad_per_h=0.25"]
    done = subprocess.run([*argv, *extra], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)["analysis"]


def measured_phases(analysis: dict) -> list[float]:
    return [b["phi_rad"] for b in analysis["blocks"] if b["kind"] == "measure"]


def test_servo_holds_the_blocks_near_quadrature(tmp_path: Path) -> None:
    """0.25 rad/h over the run's ~3 h: ~0.7 rad unservoed."""
    free = run(tmp_path, "free", "--plan-set", "measurement.drift_servo.enabled=false")
    held = run(tmp_path, "held")
    assert max(measured_phases(free)) - math.pi / 2 > 0.5
    assert max(abs(p - math.pi / 2) for p in measured_phases(held)) < 0.35
    g_free, g_held = free["G"], held["G"]
    both = math.hypot(g_free["stat_ppm"], g_held["stat_ppm"])
    assert abs(g_held["G_m3_kg_s2"] / g_free["G_m3_kg_s2"] - 1) * 1e6 < 4 * both
