"""Device side of the protocol: serve one device's command and limits keys.

A driver (the simulator or a real one) supplies a handler that applies a validated command and
returns the settings actually applied (or a shot result). ``DeviceServer`` parses, calls it, and
turns every failure into an ``ErrorReply``: ``invalid`` (bad message), ``limit`` (LimitError),
``state`` (DeviceStateError), ``internal`` (anything else). Applied settings are also published.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Generic

import zenoh
from pydantic import ValidationError

from gctl.config.loader import format_validation_error
from gctl.limits import LimitError
from gctl.protocol.keys import Device, cmd_key, limits_key, state_key
from gctl.protocol.messages import Empty, ErrorReply, M, Message

log = logging.getLogger(__name__)


class DeviceStateError(RuntimeError):
    """A command that is valid and within limits but not possible in the device's state."""


class DeviceServer(Generic[M]):
    """Serves ``gctl/<rig>/<device>/cmd`` (and ``/limits`` if given); keep a reference to it
    for as long as it should serve (queryables are undeclared when garbage-collected)."""

    def __init__(
        self,
        session: zenoh.Session,
        rig: str,
        device: Device,
        request_type: type[M],
        handler: Callable[[M], Message],
        limits: Message | None = None,
        publish_key: str | None = None,
    ) -> None:
        self.device = device
        self._request_type = request_type
        self._handler = handler
        self._publisher = session.declare_publisher(
            publish_key or state_key(rig, device),
            congestion_control=zenoh.CongestionControl.BLOCK,
        )
        self._cmd = session.declare_queryable(cmd_key(rig, device), self._on_command)
        self._limits_json = limits.model_dump_json() if limits is not None else None
        self._limits = (
            session.declare_queryable(limits_key(rig, device), self._on_limits)
            if limits is not None
            else None
        )

    def _on_command(self, query: zenoh.Query) -> None:
        payload = query.payload.to_bytes() if query.payload is not None else b""
        try:
            request = self._request_type.model_validate_json(payload)
        except ValidationError as exc:
            self._error(query, "invalid", format_validation_error(exc))
            return
        try:
            result = self._handler(request)
        except LimitError as exc:
            self._error(query, "limit", str(exc), exc.limit)
            return
        except DeviceStateError as exc:
            self._error(query, "state", str(exc))
            return
        except Exception as exc:
            log.exception("%s: command failed", self.device)
            self._error(query, "internal", f"{type(exc).__name__}: {exc}")
            return
        data = result.model_dump_json()
        query.reply(query.key_expr, data)
        self._publisher.put(data)

    def _on_limits(self, query: zenoh.Query) -> None:
        payload = query.payload.to_bytes() if query.payload is not None else b""
        try:
            Empty.model_validate_json(payload or b"{}")
        except ValidationError as exc:
            self._error(query, "invalid", format_validation_error(exc))
            return
        assert self._limits_json is not None
        query.reply(query.key_expr, self._limits_json)

    def _error(self, query: zenoh.Query, code: str, message: str, limit: str | None = None) -> None:
        reply = ErrorReply.model_validate({"code": code, "message": message, "limit": limit})
        query.reply_err(reply.model_dump_json())
