"""The run state machine: every allowed transition of the specification (docs/architecture.md,
the diagram in gctl.sequencer.states) goes through and is reported, every other one is refused.
The expectation is written out here, not read from the table under test."""

from __future__ import annotations

import pytest

from gctl.sequencer.states import (
    STATES,
    TERMINAL,
    TRANSITIONS,
    IllegalTransitionError,
    RunState,
    RunStateMachine,
)

# The path that reaches each state from idle (shortest), to test transitions one by one.
PATHS: dict[RunState, list[RunState]] = {
    "idle": [],
    "validating": ["validating"],
    "running": ["validating", "running"],
    "paused": ["validating", "running", "paused"],
    "stopping": ["validating", "running", "stopping"],
    "done": ["validating", "running", "done"],
    "aborted": ["aborted"],
    "failed": ["validating", "failed"],
}
# The specification: the states each state may move to (everything else is illegal).
ALLOWED: dict[RunState, set[RunState]] = {
    "idle": {"validating", "aborted"},  # checking the plan, or given up before
    "validating": {"running", "failed", "aborted"},  # plan refused: failed
    "running": {"paused", "stopping", "done", "failed"},
    "paused": {"running", "stopping", "failed"},  # rig back / operator; stop; timeout
    "stopping": {"aborted", "failed"},  # the shots in flight collected, or a fault meanwhile
    "done": set(),
    "aborted": set(),
    "failed": set(),
}
PAIRS = [(a, b) for a in STATES for b in STATES]


def machine_in(state: RunState) -> tuple[RunStateMachine, list[tuple[str, str, str]]]:
    seen: list[tuple[str, str, str]] = []
    m = RunStateMachine(lambda old, new, why: seen.append((old, new, why)))
    for s in PATHS[state]:
        m.to(s, "setup")
    assert m.state == state
    seen.clear()
    return m, seen


@pytest.mark.parametrize(("old", "new"), PAIRS, ids=[f"{a}->{b}" for a, b in PAIRS])
def test_transition(old: RunState, new: RunState) -> None:
    m, seen = machine_in(old)
    if new in ALLOWED[old]:
        m.to(new, "why")
        assert m.state == new and seen == [(old, new, "why")]
    else:
        with pytest.raises(IllegalTransitionError, match=f"{old} -> {new}"):
            m.to(new)
        assert m.state == old and seen == []


def test_states_and_terminal_states() -> None:
    assert set(STATES) == set(ALLOWED)
    assert {s for s, to in ALLOWED.items() if not to} == TERMINAL
    assert set(TRANSITIONS) == set(STATES)
