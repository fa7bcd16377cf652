"""The run state machine of the sequencer: an explicit transition table, illegal moves raise.

    idle -> validating -> running <-> paused
                |            |          |
                |            +-> stopping -> aborted
                |            +-> done
                +------------+----------+--> failed   (and validating/idle -> aborted)

Pause and stop act at shot boundaries: no new trigger is sent, the shots in flight are
collected. Every change is reported to ``on_change`` (the runner logs it on ``/run/state``).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from typing import Literal, get_args

from gctl.errors import GctlError

RunState = Literal[
    "idle", "validating", "running", "paused", "stopping", "done", "aborted", "failed"
]
STATES: tuple[RunState, ...] = get_args(RunState)
TERMINAL: frozenset[RunState] = frozenset({"done", "aborted", "failed"})

TRANSITIONS: Mapping[RunState, frozenset[RunState]] = {
    "idle": frozenset({"validating", "aborted"}),
    "validating": frozenset({"running", "failed", "aborted"}),
    "running": frozenset({"paused", "stopping", "done", "failed"}),
    "paused": frozenset({"running", "stopping", "failed"}),
    "stopping": frozenset({"aborted", "failed"}),
    "done": frozenset(),
    "aborted": frozenset(),
    "failed": frozenset(),
}


class IllegalTransitionError(GctlError, RuntimeError):
    """A state change the transition table does not allow."""


def _noop(_old: RunState, _new: RunState, _reason: str) -> None:
    return None


class RunStateMachine:
    """The current state; ``to(new, reason)`` checks the table and reports the change."""

    def __init__(self, on_change: Callable[[RunState, RunState, str], None] = _noop) -> None:
        self._state: RunState = "idle"
        self._lock = threading.Lock()
        self.on_change = on_change

    @property
    def state(self) -> RunState:
        return self._state

    def to(self, new: RunState, reason: str = "") -> None:
        with self._lock:
            old = self._state
            if new not in TRANSITIONS[old]:
                raise IllegalTransitionError(f"run state {old} -> {new} is not allowed")
            self._state = new
        self.on_change(old, new, reason)
