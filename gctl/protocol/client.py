"""Sequencer side of the protocol: request/reply with timeouts, pipelined when wanted.

Every command is a Zenoh query with a timeout; an error reply raises ``RequestError`` (carrying the
device's ``ErrorReply``), a missing or late reply raises ``NoReplyError``, a reply that does not
validate raises ``BadReplyError``. ``request`` returns a
``Pending`` at once so that several shot triggers can be in flight.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping
from typing import Generic

import zenoh
from pydantic import ValidationError

from gctl.errors import RigError
from gctl.protocol.keys import (
    DEVICES,
    Device,
    cmd_key,
    limits_key,
    node_wildcard,
    state_wildcard,
)
from gctl.protocol.messages import Empty, ErrorReply, M, Message

DEFAULT_TIMEOUTS_S: Mapping[Device, float] = {
    "raman": 10.0,
    "source_mass": 300.0,  # a real move takes tens of seconds
    "coils": 10.0,
    "shot": 30.0,
}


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
                raise BadReplyError(f"{self._device}: invalid {name} reply: {exc}") from None
        assert reply.err is not None
        text = reply.err.payload.to_bytes()
        try:
            error = ErrorReply.model_validate_json(text)
        except ValidationError:
            raise NoReplyError(f"{self._device}: {text.decode(errors='replace')}") from None
        raise RequestError(self._device, error)


class RigClient:
    """Queries the devices of one rig. Holds one querier per device (declared once)."""

    def __init__(
        self,
        session: zenoh.Session,
        rig: str,
        timeouts_s: Mapping[Device, float] = DEFAULT_TIMEOUTS_S,
    ) -> None:
        self.rig = rig
        self._session = session
        block = zenoh.CongestionControl.BLOCK
        self._queriers = {
            d: session.declare_querier(
                cmd_key(rig, d), timeout=timeouts_s[d], congestion_control=block
            )
            for d in DEVICES
        }

    def request(self, device: Device, message: Message, reply_type: type[M]) -> Pending[M]:
        handler = self._queriers[device].get(payload=message.model_dump_json())
        return Pending(device, handler, reply_type)

    def command(self, device: Device, message: Message, reply_type: type[M]) -> M:
        """Send a command and wait for the acknowledgement (the applied settings)."""
        return self.request(device, message, reply_type).result()

    def limits(self, device: Device, limits_type: type[M], timeout_s: float = 5.0) -> M:
        handler = self._session.get(
            limits_key(self.rig, device),
            payload=Empty().model_dump_json(),
            timeout=timeout_s,
            congestion_control=zenoh.CongestionControl.BLOCK,
        )
        return Pending(device, handler, limits_type).result()

    def wait_ready(self, devices: Iterable[Device] = DEVICES, timeout_s: float = 10.0) -> None:
        """Wait until every device's command key is served; NoReplyError names the missing ones."""
        deadline = time.monotonic() + timeout_s
        missing = list(devices)
        while missing:
            missing = [d for d in missing if not self._queriers[d].matching_status.matching]
            if missing and time.monotonic() > deadline:
                raise NoReplyError(f"rig {self.rig!r}: no device serves {', '.join(missing)}")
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
