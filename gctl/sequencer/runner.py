"""Execute a campaign plan on a rig, through the protocol only.

``prepare()`` waits for the devices, fetches their limits and checks the whole plan (nothing is
commanded yet); ``run(recorder)`` executes it and logs every command, acknowledgement, device
state, block, scan fit, shot and event. Shot triggers are pipelined within a block (``window``
in flight); settings change only between blocks, after the block's shots are all back. A set
``stop`` event ends the run after the shots in flight (status "interrupted"). An unanswered
command or a lost node pauses the run until the rig answers again (``resume_timeout_s``), then
the block is run again; a refused command, a rig gone for longer, or a failed scan fit ends the
run with status "fault".
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import zenoh
from pydantic import ValidationError

from gctl import records
from gctl.config.schema import ApparatusConfig
from gctl.limits import CoilLimits, RamanLimits, SourceMassLimits
from gctl.protocol.apparatus import coil_settings
from gctl.protocol.client import BadReplyError, NoReplyError, Pending, RequestError, RigClient
from gctl.protocol.keys import Device, node_wildcard, state_wildcard
from gctl.protocol.messages import (
    CoilSettings,
    M,
    Message,
    RamanSettings,
    ShotResult,
    ShotTrigger,
    SourceMassSettings,
)
from gctl.recorder import Recorder
from gctl.sequencer import schedule
from gctl.sequencer.estimate import BlockPhase, GEstimate, block_phases, combine
from gctl.sequencer.plan import CampaignPlan
from gctl.sequencer.predict import Predictions
from gctl.sequencer.scan import FitError, Phase, ellipse_phase, fit_scan

STATE_MODELS: dict[str, type[Message]] = {
    "raman": RamanSettings,
    "source_mass": SourceMassSettings,
    "coils": CoilSettings,
}


class PlanError(ValueError):
    """The plan breaks the rig's limits; nothing was commanded."""


class FaultError(RuntimeError):
    """The run cannot continue (device refused, device gone for too long, fit failed)."""


class _StoppedError(Exception):
    """The operator stopped the run while it was paused."""


class NodeLostError(RuntimeError):
    """A node's liveliness token disappeared (the run pauses until its devices are back)."""


@dataclass
class Outcome:
    status: records.RunStatus
    message: str
    n_shots: int
    scans: dict[str, records.ScanFit] = field(default_factory=dict)
    live_estimate: GEstimate | None = None


def _noop(_shots: int, _note: str | None) -> None:
    return None


class Sequencer:
    """Runs one plan; ``progress(new_shots, note)`` is called after every shot and with notes
    (scan results, running estimate)."""

    def __init__(
        self,
        session: zenoh.Session,
        plan: CampaignPlan,
        cfg: ApparatusConfig,
        predictions: Predictions,
        stop: threading.Event,
        progress: Callable[[int, str | None], None] = _noop,
    ) -> None:
        self.session = session
        self.plan = plan
        self.cfg = cfg
        self.predictions = predictions
        self.rig = RigClient(session, plan.rig)
        self._stop = stop
        self.progress = progress
        self._rec: Recorder | None = None
        self._acks: dict[str, Message] = {}
        self._requested: dict[str, Message] = {}
        self._lost: list[str] = []
        # Shot ids increase across runs too (a driver refuses an id not above its last one):
        # start at the Unix time in microseconds, faster than any shot rate.
        self._next_shot = time.time_ns() // 1000
        self._block_index = 0
        self._n_shots = 0
        self.blocks = schedule.scan_blocks(plan) + schedule.measurement_blocks(plan)

    @property
    def n_shots(self) -> int:
        """Shots received and logged so far."""
        return self._n_shots

    # ---------------------------------------------------------------- before the run
    def prepare(self, timeout_s: float = 30.0) -> schedule.PlanCost:
        """Wait for the devices, fetch limits, check the plan (PlanError lists every problem)."""
        self.rig.wait_ready(timeout_s=timeout_s)
        limits = schedule.RigLimits(
            raman=self.rig.limits("raman", RamanLimits),
            source_mass=self.rig.limits("source_mass", SourceMassLimits),
            coils=self.rig.limits("coils", CoilLimits),
        )
        positions = {b.position for b in self.blocks}
        predicted = {p: self.predictions.delta_nu0_hz(p) for p in sorted(positions)}
        problems = schedule.check_plan(self.plan, self.cfg, limits, predicted)
        if problems:
            raise PlanError("plan refused by the rig's limits: " + "; ".join(problems))
        return schedule.cost(self.plan, self.blocks)

    # ---------------------------------------------------------------- the run
    def run(self, recorder: Recorder) -> Outcome:
        self._rec = recorder
        outcome = Outcome("completed", "", 0)
        state_sub = self.session.declare_subscriber(state_wildcard(self.plan.rig), self._on_state)
        node_sub = self.session.liveliness().declare_subscriber(
            node_wildcard(self.plan.rig), self._on_node, history=True
        )
        try:
            self._execute(outcome)
        except (FaultError, RequestError, BadReplyError, NoReplyError, FitError) as exc:
            outcome.status, outcome.message = "fault", str(exc)
            self._event("fault", str(exc))
        except _StoppedError:
            pass  # reported as interrupted below
        finally:
            node_sub.undeclare()
            state_sub.undeclare()
        if outcome.status == "completed" and self._stop.is_set():
            outcome.status, outcome.message = "interrupted", "stopped by the operator"
            self._event("interrupt", outcome.message)
        outcome.n_shots = self._n_shots
        return outcome

    def _execute(self, outcome: Outcome) -> None:
        scans: dict[str, list[tuple[float, Phase]]] = {}
        live: list[BlockPhase] = []
        pattern_len = len(self.plan.measurement.pattern)
        n_measure = 0
        for spec in self.blocks:
            if self._stop.is_set():
                return
            if spec.kind == "scan":
                dnu0 = self.predictions.delta_nu0_hz(spec.position, spec.k_sign)
                detuning = dnu0 + spec.offset_hz
            else:
                fit = outcome.scans.get(spec.position)
                dnu0 = fit.delta_nu0_hz if fit else self.predictions.delta_nu0_hz(spec.position)
                detuning = dnu0 * (1.0 + self.plan.measurement.detuning_offset_rel)
            ack, shots = self._block_resuming(spec, detuning)
            if len(shots) < spec.n_shots:
                return  # stopped inside the block
            k = np.array([s.k_sign for s in shots])
            p_u = np.array([s.p_upper for s in shots])
            p_l = np.array([s.p_lower for s in shots])
            if spec.kind == "scan":
                where = f"scan {spec.position} at {ack.detuning_hz:.6g} Hz"
                scans.setdefault(spec.position, []).append(
                    (ack.detuning_hz, ellipse_phase(p_l, p_u, where))
                )
                if len(scans[spec.position]) == len(self.plan.scan.offsets_hz):
                    outcome.scans[spec.position] = self._fit_scan(spec.position, scans)
                continue
            try:
                coils = self._acks["coils"]
                assert isinstance(coils, CoilSettings)
                live += block_phases(
                    n_measure, spec.position, ack.detuning_hz, coils, k, p_u, p_l, self.predictions
                )
                outcome.live_estimate = combine(live, pattern_len, self.predictions)
            except FitError as exc:
                self._event("info", f"live estimate skipped a block: {exc}")
            n_measure += 1
            if outcome.live_estimate is not None:
                self.progress(0, f"G/G0={outcome.live_estimate.ratio_to_nominal:.6f}")

    def _fit_scan(
        self, position: str, scans: dict[str, list[tuple[float, Phase]]]
    ) -> records.ScanFit:
        k = self.plan.scan.k_sign
        coils = self._acks["coils"]
        assert isinstance(coils, CoilSettings)
        points = scans[position]
        fit = fit_scan(
            position,
            k,
            [d for d, _ in points],
            [p for _, p in points],
            self.predictions.phi_b_rad(coils, k),
            self.predictions.delta_nu0_hz(position, k),
        )
        self._write(records.SCAN, fit)
        self.progress(0, f"Dnu0 {position} = {fit.delta_nu0_hz / 1e6:.4f} MHz")
        return fit

    def _block_resuming(
        self, spec: schedule.BlockSpec, detuning_hz: float
    ) -> tuple[RamanSettings, list[ShotResult]]:
        """Run a block; if the rig stops answering, pause, wait for it, re-command every
        setting and run the whole block again (its partial shots stay logged)."""
        while True:
            try:
                return self._block(spec, detuning_hz)
            except (NoReplyError, NodeLostError) as exc:
                self._pause(str(exc))

    def _pause(self, reason: str) -> None:
        """Wait up to plan.resume_timeout_s for every device; FaultError if they stay away."""
        timeout_s = self.plan.resume_timeout_s
        if timeout_s <= 0:
            raise FaultError(reason)
        self._event("pause", f"{reason}; waiting up to {timeout_s:g} s for the rig")
        self.progress(0, "paused: rig not answering")
        deadline = time.monotonic() + timeout_s
        while not self._stop.is_set():
            try:
                self.rig.wait_ready(timeout_s=min(1.0, max(deadline - time.monotonic(), 0.0)))
                break
            except NoReplyError:
                if time.monotonic() >= deadline:
                    raise FaultError(f"{reason}; rig not back after {timeout_s:g} s") from None
        if self._stop.is_set():
            raise _StoppedError
        self._lost.clear()
        self._requested.clear()  # a restarted driver may hold other settings
        self._event("resume", "rig answering again; re-running the block")

    def _block(
        self, spec: schedule.BlockSpec, detuning_hz: float
    ) -> tuple[RamanSettings, list[ShotResult]]:
        coils = coil_settings(self.cfg.coils).model_copy(
            update={"pulse_enabled": spec.pulse_enabled}
        )
        self._ensure("coils", coils, CoilSettings)
        self._ensure("source_mass", SourceMassSettings(position=spec.position), SourceMassSettings)
        raman = RamanSettings(
            detuning_hz=detuning_hz,
            k_sign=spec.k_sign,
            T_s=self.cfg.interferometer.T_s,  # type: ignore[arg-type]
        )
        ack = self._ensure("raman", raman, RamanSettings)
        block = records.Block(
            index=self._block_index,
            kind=spec.kind,  # type: ignore[arg-type]
            position=spec.position,
            detuning_hz=ack.detuning_hz,
            k_sign=spec.k_sign,  # type: ignore[arg-type]
            k_reversal=spec.k_reversal,
            pulse_enabled=spec.pulse_enabled,
            first_shot_id=self._next_shot,
            n_shots=spec.n_shots,
        )
        self._write(records.BLOCKS, block)
        self._block_index += 1
        return ack, self._shots(spec, ack)

    def _shots(self, spec: schedule.BlockSpec, raman: RamanSettings) -> list[ShotResult]:
        pending: deque[Pending[ShotResult]] = deque()
        out: list[ShotResult] = []
        for i in range(spec.n_shots):
            if self._stop.is_set():
                break
            if self._lost:
                raise NodeLostError(f"node lost: {', '.join(self._lost)}")
            k = (spec.k_sign if i % 2 == 0 else -spec.k_sign) if spec.k_reversal else None
            trigger = ShotTrigger(shot_id=self._next_shot, k_sign=k)  # type: ignore[arg-type]
            pending.append(self.rig.request("shot", trigger, ShotResult))
            self._next_shot += 1
            if len(pending) >= self.plan.window:
                out.append(self._collect(pending.popleft(), spec, raman))
        while pending:
            out.append(self._collect(pending.popleft(), spec, raman))
        return out

    def _collect(
        self, pending: Pending[ShotResult], spec: schedule.BlockSpec, raman: RamanSettings
    ) -> ShotResult:
        shot = pending.result()
        self._write(records.SHOTS, shot, int(shot.timestamp_s * 1e9))
        self._n_shots += 1
        self.progress(1, None)
        if shot.mass_position != spec.position or shot.detuning_hz != raman.detuning_hz:
            raise FaultError(
                f"shot {shot.shot_id} taken at {shot.mass_position}, {shot.detuning_hz} Hz; "
                f"expected {spec.position}, {raman.detuning_hz} Hz"
            )
        return shot

    # ---------------------------------------------------------------- commands and records
    def _ensure(self, device: Device, settings: M, reply_type: type[M]) -> M:
        """Command ``settings`` unless they were the last ones commanded (and acknowledged)."""
        if self._requested.get(device) == settings:
            return self._acks[device]  # type: ignore[return-value]
        self._requested.pop(device, None)
        self._write(records.device_topic(device, "cmd"), settings)
        try:
            ack = self.rig.command(device, settings, reply_type)
        except RequestError as exc:
            self._command_error(device, settings, exc.error, str(exc))
            raise
        except NoReplyError as exc:
            self._command_error(device, settings, None, str(exc))
            raise
        self._write(records.device_topic(device, "ack"), ack)
        self._acks[device] = ack
        self._requested[device] = settings
        return ack

    def _command_error(self, device: str, settings: Message, error: object, message: str) -> None:
        self._write(
            records.ERRORS,
            records.CommandError(
                device=device,
                request=settings.model_dump_json(),
                error=error,  # type: ignore[arg-type]
                message=message,
            ),
        )

    def _write(self, topic: str, message: Message, publish_time_ns: int | None = None) -> None:
        assert self._rec is not None
        self._rec.write(topic, message, publish_time_ns)

    def _event(self, kind: records.EventKind, message: str) -> None:
        self._write(records.EVENTS, records.Event(kind=kind, message=message, t_unix_s=time.time()))

    def _on_state(self, sample: zenoh.Sample) -> None:
        device = str(sample.key_expr).split("/")[2]
        model = STATE_MODELS.get(device)
        if model is None:
            return
        try:
            state = model.model_validate_json(sample.payload.to_bytes())
        except ValidationError as exc:
            self._event("info", f"invalid {device} state publication: {exc.error_count()} errors")
            return
        self._write(records.device_topic(device, "state"), state)  # type: ignore[arg-type]

    def _on_node(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:
            self._lost.append(str(sample.key_expr))
