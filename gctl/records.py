"""What a campaign log (MCAP) holds besides the wire messages: run start/stop, blocks, scan fits,
events and refused commands. Topic names are fixed here; gctl.logfile reads them back.

Topics: /run/start, /run/state (run state transitions), /run/stop, /shots (ShotResult),
/blocks, /scan, /events, /errors, and per device /<device>/cmd (the command sent),
/<device>/ack (the settings applied, from the reply), /<device>/state (the device's own state
publication).
"""

from __future__ import annotations

import json
from typing import Any, Literal

from pydantic import Field

from gctl.protocol.keys import Device
from gctl.protocol.messages import ErrorReply, Finite, KSign, Message

RUN_START = "/run/start"
RUN_STOP = "/run/stop"
SHOTS = "/shots"
BLOCKS = "/blocks"
SCAN = "/scan"
EVENTS = "/events"
ERRORS = "/errors"
RUN_STATE = "/run/state"


def device_topic(device: Device, kind: Literal["cmd", "ack", "state"]) -> str:
    return f"/{device}/{kind}"


BackendKind = Literal["embedded-simulator", "external"]


class BackendInfo(Message):
    """What the sequencer ran against: an embedded simulator it started itself, or a rig
    already running at ``endpoint`` (simulated or real). Never the simulated truth: that is in
    the sealed truth record beside the log (gctl.truth), committed here by a salted digest."""

    kind: BackendKind
    endpoint: str = Field(description="Zenoh endpoint the sequencer used")
    noise_seed: int | None = Field(None, ge=0, description="embedded simulator's noise seed")
    simulator: dict[str, Any] | None = Field(
        None, description="embedded simulator's resolved settings (sim_backend.config)"
    )
    sim_overrides: list[str] = Field(
        default_factory=list, description="the simulator overrides as given (--sim-set)"
    )
    truth_sha256: str | None = Field(
        None, description="SHA-256 of the sealed truth record (embedded simulator)"
    )


class RunStart(Message):
    """Everything needed to reproduce and analyse the run (first message of the log).

    Version 2 (this one): ``run_id`` and the structured ``backend``; no command line. Version 1
    logs (``argv``, ``endpoint``) are read through ``run_start_from_json``."""

    schema_version: Literal[2] = 2  # type: ignore[assignment]  # records version apart
    run_id: str = Field(min_length=1, max_length=64)
    campaign: str
    rig: str
    backend: BackendInfo
    plan_toml: str = Field(description="the plan file as given (raw text)")
    plan: dict[str, Any] = Field(description="the resolved, validated plan")
    apparatus: dict[str, Any] = Field(description="resolved apparatus config (analysis side)")
    seeds: dict[str, int | None]
    versions: dict[str, str]
    git_revision: str | None
    started_unix_s: Finite

    @property
    def endpoint(self) -> str:
        return self.backend.endpoint


def run_start_from_json(data: bytes | str) -> RunStart:
    """A /run/start record of any version, as the current RunStart.

    Version 1 had ``endpoint`` and ``argv`` (the command line) and no run id: the backend is
    read from its seeds (an embedded simulator had a backend seed), the run id is derived from
    the start time."""
    raw = json.loads(data)
    if not (isinstance(raw, dict) and raw.get("schema_version") == 1):
        return RunStart.model_validate_json(data)
    seed = (raw.get("seeds") or {}).get("backend")
    raw["backend"] = {
        "kind": "embedded-simulator" if seed is not None else "external",
        "endpoint": raw.pop("endpoint", ""),
        "noise_seed": seed,
    }
    raw.pop("argv", None)
    raw["run_id"] = f"v1-{raw.get('started_unix_s', 0):.6f}"
    raw["schema_version"] = 2
    return RunStart.model_validate_json(json.dumps(raw))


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
    """The message model of a log topic (None: not a gctl topic)."""
    from gctl.protocol.messages import CoilSettings, RamanSettings, ShotResult, SourceMassSettings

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
    devices: dict[str, type[Message]] = {
        "raman": RamanSettings,
        "source_mass": SourceMassSettings,
        "coils": CoilSettings,
    }
    parts = topic.split("/")
    if len(parts) == 3 and parts[2] in ("cmd", "ack", "state"):
        return devices.get(parts[1])
    return fixed.get(topic)
