"""Campaign plans: validation, expansion into blocks, limit checks, cost estimate."""

from __future__ import annotations

from pathlib import Path

import pytest

from gctl.config.loader import ConfigError, load_apparatus
from gctl.limits import CoilLimits, RamanLimits, Range, SourceMassLimits
from gctl.sequencer import schedule
from gctl.sequencer.plan import SHOT_TIMEOUT_MARGIN_S, load_plan


def test_default_plan_is_valid_and_sized() -> None:
    plan, text = load_plan(None)
    assert "FCCF" in text
    blocks = schedule.scan_blocks(plan) + schedule.measurement_blocks(plan)
    cost = schedule.cost(plan, blocks)
    assert cost.n_shots == 13000
    assert 10_000 <= cost.n_shots <= 40_000  # ~10-30 s at ~1-3 kshots/s
    assert "mass moves" in cost.summary_lines()[0]


def test_measurement_blocks_follow_the_pattern() -> None:
    plan, _ = load_plan(None, ["measurement.total_shots=950", "measurement.pattern='FCCF'"])
    blocks = schedule.measurement_blocks(plan)
    assert [b.position[0].upper() for b in blocks] == list("FCCFFCCFFC")
    assert [b.n_shots for b in blocks] == [100] * 9 + [50]
    assert schedule.cost(plan, blocks, start="far").n_moves == 5


@pytest.mark.parametrize(
    "override, field",
    [
        ("measurement.pattern='CCCC'", "measurement.pattern"),
        ("scan.offsets_hz=[1.0, 1.0]", "scan.offsets_hz"),
        ("measurement.shots_per_block=3", "measurement.shots_per_block"),
        ("window=0", "window"),
        ("shot_timeout_s=0", "shot_timeout_s"),
        ("nonsense=1", "nonsense: unknown field"),
    ],
)
def test_bad_plans_name_the_field(override: str, field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        load_plan(None, [override])


def test_shot_timeout_covers_the_window_at_the_rigs_pace() -> None:
    """The last of ``window`` triggers in flight is answered ~window x cycle time after it is
    sent: the default timeout is that plus SHOT_TIMEOUT_MARGIN_S; an explicit value wins."""
    plan, _ = load_plan(None, ["window=32", "timing.cycle_time_s=1.5"])
    assert plan.shot_timeout() == SHOT_TIMEOUT_MARGIN_S + 48.0
    plan, _ = load_plan(None, ["window=32", "shot_timeout_s=12.5"])
    assert plan.shot_timeout() == 12.5


def test_missing_plan_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read plan"):
        load_plan(tmp_path / "none.toml")


def test_check_plan_lists_every_problem() -> None:
    cfg = load_apparatus("config1")
    plan, _ = load_plan(None)
    limits = {
        "raman": RamanLimits(detuning_hz=Range(min=-20e6, max=20e6), T_s=Range(min=0.2, max=0.3)),
        "source_mass": SourceMassLimits(positions=["close", "far"]),
        "coils": CoilLimits(short_current_a=Range(min=0.0, max=0.01)),
    }
    problems = schedule.check_plan(plan, cfg, limits, {"close": -16.97e6, "far": 53.27e6})
    assert any("raman.detuning_hz: 53270000 Hz outside" in p for p in problems)
    assert any("coils.short_current_a" in p for p in problems)
    ok = {
        "raman": RamanLimits(T_s=Range(min=0.22, max=0.22)),
        "source_mass": SourceMassLimits(),
        "coils": CoilLimits(),
    }
    assert schedule.check_plan(plan, cfg, ok, {"close": -16.97e6, "far": 53.27e6}) == []
