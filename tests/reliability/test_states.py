"""The run state machine: every transition of the table allowed, every other one refused."""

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
    if new in TRANSITIONS[old]:
        m.to(new, "why")
        assert m.state == new and seen == [(old, new, "why")]
    else:
        with pytest.raises(IllegalTransitionError, match=f"{old} -> {new}"):
            m.to(new)
        assert m.state == old and seen == []


def test_table_shape() -> None:
    assert set(TRANSITIONS) == set(STATES)
    assert all(not TRANSITIONS[s] for s in TERMINAL)
    # every non-terminal state can fail or be left towards a terminal state
    assert all(TRANSITIONS[s] for s in set(STATES) - TERMINAL)
    assert TRANSITIONS["paused"] >= {"running", "stopping", "failed"}
