"""Sequencer side of the protocol: request/reply with timeouts, pipelined when wanted.

Every command is a Zenoh query with a timeout; an error reply raises ``RequestError`` (carrying the
device's ``ErrorReply``), a missing or late reply raises ``NoReplyError``, a reply that does not
validate raises ``BadReplyError``. ``request`` returns a
``Pending`` at once so that several shot triggers can be in flight. Devices are ``DeviceSpec``s
(gctl.protocol.devices): a request is typed by its spec, ``command(RAMAN, settings)`` returns
``RamanSettings``; timeouts are the specs' ``timeout_s``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping
from typing import Any, Generic

import zenoh
from pydantic import ValidationError

from gctl.config.loader import format_validation_error
from gctl.errors import RigError
from gctl.protocol.devices import REGISTRY, DeviceSpec, L, R, S
from gctl.protocol.keys import (
    PREFIX,
    check_name,
    limits_key,
    node_wildcard,
    state_key,
    state_wildcard,
)
from gctl.protocol.messages import Empty, ErrorReply, M

MAX_QUOTE = 300  # characters of a bad reply quoted in an error message


class NoReplyError(RigError, RuntimeError):
    """Nobody answered in time (device not running, hung, or unreachable)."""


class BadReplyError(RigError, RuntimeError):
    """The device answered with a message that does not validate."""


class RequestError(RigError, RuntimeError):
    """The device refused the command; ``error`` is its ErrorReply."""

    def __init__(self, device: str, error: ErrorReply) -> None:
        where = f" (limit {error.limit})" if error.limit else ""
        super().__init__(f"{device} refused: {error.code}{where}: {error.message}")
        self.device = device
        self.error = error


class Pending(Generic[M]):
    """A query in flight; ``result()`` waits for its reply."""

    def __init__(self, device: str, handler: zenoh.Handler[zenoh.Reply], reply_type: type[M]):
        self._device = device
        self._handler = handler
        self._reply_type = reply_type

    def result(self) -> M:
        try:
            reply = self._handler.recv()
        except zenoh.ZError:
            raise NoReplyError(f"{self._device}: no device answered") from None
        if reply.ok is not None:
            try:
                return self._reply_type.model_validate_json(reply.ok.payload.to_bytes())
            except ValidationError as exc:
                name = self._reply_type.__name__
                why = format_validation_error(exc, self._reply_type)[:MAX_QUOTE]
                raise BadReplyError(f"{self._device}: invalid {name} reply: {why}") from None
        assert reply.err is not None
        text = reply.err.payload.to_bytes()
        try:
            error = ErrorReply.model_validate_json(text)
        except ValidationError:
            quoted = text[:MAX_QUOTE].decode(errors="replace")
            raise NoReplyError(f"{self._device}: {quoted}") from None
        raise RequestError(self._device, error)


def request_key(rig: str, spec: DeviceSpec[Any, Any, Any]) -> str:
    """Where a request to ``spec`` goes: its ``cmd`` key, or a sensor's ``state`` (readback)."""
    return f"{PREFIX}/{check_name(rig)}/{spec.name}/{spec.request_leaf}"


class RigClient:
    """Queries the devices of one rig: every device registered when it is made (or
    ``devices``). Holds one querier per device (declared once); ``timeouts_s`` overrides the
    specs' timeouts by device name (e.g. the sequencer's shot timeout)."""

    def __init__(
        self,
        session: zenoh.Session,
        rig: str,
        timeouts_s: Mapping[str, float] | None = None,
        devices: Iterable[DeviceSpec[Any, Any, Any]] | None = None,
    ) -> None:
        self.rig = rig
        self._session = session
        self.devices = tuple(REGISTRY if devices is None else devices)
        timeouts_s = timeouts_s or {}
        block = zenoh.CongestionControl.BLOCK
        self._queriers = {
            d.name: session.declare_querier(
                request_key(rig, d),
                timeout=timeouts_s.get(d.name, d.timeout_s),
                congestion_control=block,
            )
            for d in self.devices
        }

    def request(self, spec: DeviceSpec[S, R, L], message: S) -> Pending[R]:
        """Send a command (or a sensor's readback query, ``message`` = Empty()) at once."""
        handler = self._queriers[spec.name].get(payload=message.model_dump_json())
        return Pending(spec.name, handler, spec.readback)

    def command(self, spec: DeviceSpec[S, R, L], message: S) -> R:
        """Send a command and wait for the acknowledgement (the applied settings)."""
        return self.request(spec, message).result()

    def read(self, spec: DeviceSpec[S, R, L]) -> R:
        """The device's readback: the settings it holds, or a sensor's reading now."""
        if spec.kind == "sensor":
            handler = self._queriers[spec.name].get(payload=Empty().model_dump_json())
            return Pending(spec.name, handler, spec.readback).result()
        return self._get(spec.name, state_key(self.rig, spec.name), spec.timeout_s, spec.readback)

    def limits(self, spec: DeviceSpec[S, R, L], timeout_s: float = 5.0) -> L:
        assert spec.limits is not None, f"{spec.name} has no limits"
        return self._get(spec.name, limits_key(self.rig, spec.name), timeout_s, spec.limits)

    def _get(self, device: str, key: str, timeout_s: float, reply_type: type[M]) -> M:
        handler = self._session.get(
            key,
            payload=Empty().model_dump_json(),
            timeout=timeout_s,
            congestion_control=zenoh.CongestionControl.BLOCK,
        )
        return Pending(device, handler, reply_type).result()

    def _matching(self, device: str) -> bool:
        """Whether a queryable serves ``device``'s command key now."""
        status = self._queriers[device].matching_status
        return bool(status.matching)  # type: ignore[attr-defined]  # the stub says bool; it is a MatchingStatus

    def wait_ready(
        self, devices: Iterable[DeviceSpec[Any, Any, Any]] | None = None, timeout_s: float = 10.0
    ) -> None:
        """Wait until every device (default: all of this client's) is served; NoReplyError
        names the ones no node serves."""
        deadline = time.monotonic() + timeout_s
        missing = [d.name for d in (self.devices if devices is None else devices)]
        while missing:
            missing = [d for d in missing if not self._matching(d)]
            if missing and time.monotonic() > deadline:
                raise NoReplyError(f"rig {self.rig!r}: no node serves {', '.join(missing)}")
            if missing:
                time.sleep(0.02)

    def subscribe_states(self, on_state: Callable[[str, bytes], None]) -> zenoh.Subscriber[None]:
        """``on_state(device, payload)`` for every device state publication of the rig."""

        def handler(sample: zenoh.Sample) -> None:
            on_state(str(sample.key_expr).split("/")[2], sample.payload.to_bytes())

        return self._session.declare_subscriber(state_wildcard(self.rig), handler)

    def watch_nodes(self, on_lost: Callable[[str], None]) -> zenoh.Subscriber[None]:
        """``on_lost(token key)`` whenever a node's liveliness token of the rig goes away."""

        def handler(sample: zenoh.Sample) -> None:
            if sample.kind == zenoh.SampleKind.DELETE:
                on_lost(str(sample.key_expr))

        return self._session.liveliness().declare_subscriber(
            node_wildcard(self.rig), handler, history=True
        )
