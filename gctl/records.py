"""What a campaign log (MCAP) holds besides the wire messages: run start/stop, blocks, scan fits,
events and refused commands. Topic names are fixed here; gctl.logfile reads them back.

Topics: /run/start, /run/state (run state transitions), /run/stop, /shots (ShotResult),
/blocks, /scan, /events, /errors, and per registered device (gctl.protocol.devices)
/<device>/cmd (the command sent), /<device>/ack (the settings applied, from the reply),
/<device>/state (the device's own state publication), /<device>/reading (a read-only sensor's
reading, taken by the sequencer).
"""

from __future__ import annotations

from typing import Any, Literal, get_args

from pydantic import Field

from gctl.protocol.devices import REGISTRY
from gctl.protocol.messages import ErrorReply, Finite, KSign, Message

RUN_START = "/run/start"
RUN_STOP = "/run/stop"
SHOTS = "/shots"
BLOCKS = "/blocks"
SCAN = "/scan"
EVENTS = "/events"
ERRORS = "/errors"
RUN_STATE = "/run/state"


DeviceTopic = Literal["cmd", "ack", "state", "reading"]


def device_topic(device: str, kind: DeviceTopic) -> str:
    return f"/{device}/{kind}"


class RunStart(Message):
    """Everything needed to reproduce and analyse the run (first message of the log)."""

    campaign: str
    rig: str
    endpoint: str = Field(description="Zenoh endpoint the sequencer used")
    plan_toml: str = Field(description="the plan file as given (raw text)")
    plan: dict[str, Any] = Field(description="the resolved, validated plan")
    apparatus: dict[str, Any] = Field(description="resolved apparatus config (analysis side)")
    seeds: dict[str, int | None]
    versions: dict[str, str]
    git_revision: str | None
    argv: list[str]
    started_unix_s: Finite


RunStatus = Literal["completed", "interrupted", "fault"]


class RunStop(Message):
    status: RunStatus
    message: str
    n_shots: int = Field(ge=0)
    stopped_unix_s: Finite


class Block(Message):
    """A run of shots at fixed settings; shots ``first_shot_id`` .. + ``n_shots`` - 1."""

    index: int = Field(ge=0)
    kind: Literal["scan", "measure"]
    position: str
    detuning_hz: Finite
    k_sign: KSign = Field(description="k_eff direction of the first shot")
    k_reversal: bool = Field(description="k_eff reversed every other shot")
    pulse_enabled: bool
    first_shot_id: int = Field(ge=0)
    n_shots: int = Field(ge=0)


class ScanFit(Message):
    """Live reduction of one Delta nu_0 scan: residual phase = ellipse phase - model Phi_B,
    fitted linearly in the detuning; ``delta_nu0_hz`` zeroes it."""

    position: str
    k_sign: KSign
    detunings_hz: list[Finite]
    phases_rad: list[Finite]
    phase_std_rad: list[Finite]
    phi_b_model_rad: Finite
    slope_rad_per_hz: Finite
    delta_nu0_hz: Finite
    delta_nu0_std_hz: Finite
    model_delta_nu0_hz: Finite


EventKind = Literal["pause", "resume", "fault", "interrupt", "info"]


class Event(Message):
    kind: EventKind
    message: str
    t_unix_s: Finite


class Transition(Message):
    """A change of the sequencer's run state (gctl.sequencer.states)."""

    old: str
    new: str
    reason: str
    t_unix_s: Finite


class CommandError(Message):
    """A command the device refused or did not answer."""

    device: str
    request: str = Field(description="the command as sent (JSON)")
    error: ErrorReply | None = Field(description="the device's error reply; None: no reply")
    message: str


def topic_model(topic: str) -> type[Message] | None:
    """The message model of a log topic (None: not a gctl topic, or a device not registered)."""
    from gctl.protocol.messages import ShotResult

    fixed: dict[str, type[Message]] = {
        RUN_START: RunStart,
        RUN_STOP: RunStop,
        RUN_STATE: Transition,
        SHOTS: ShotResult,
        BLOCKS: Block,
        SCAN: ScanFit,
        EVENTS: Event,
        ERRORS: CommandError,
    }
    parts = topic.split("/")
    if len(parts) == 3 and parts[2] in get_args(DeviceTopic):
        spec = REGISTRY.find(parts[1])
        if spec is None or spec.kind == "trigger":
            return None
        return spec.settings if parts[2] == "cmd" else spec.readback
    return fixed.get(topic)
