"""Device commands of a run, each one logged: the request, then the acknowledgement or the error.

``DeviceCommands.ensure`` commands settings unless they are the last ones the device
acknowledged (blocks that keep the mass, detuning or coils send nothing); ``forget()`` makes the
next ``ensure`` command everything again (after a pause: a restarted driver holds defaults).
A refused command (``RequestError``) or one nobody answered (``NoReplyError``) is logged on
/errors as a ``CommandError`` and raised.
"""

from __future__ import annotations

from collections.abc import Callable

from gctl import records
from gctl.protocol.client import NoReplyError, RequestError
from gctl.protocol.keys import Device
from gctl.protocol.messages import M, Message
from gctl.sequencer.ports import Rig

Write = Callable[[str, Message], None]  # (topic, message): into the run's log


class DeviceCommands:
    """The commands sent to one rig and the acknowledgements it gave."""

    def __init__(self, rig: Rig, write: Write) -> None:
        self.rig = rig
        self._write = write
        self._acks: dict[str, Message] = {}
        self._requested: dict[str, Message] = {}

    def ensure(self, device: Device, settings: M, reply_type: type[M]) -> M:
        """Command ``settings`` unless they were the last ones commanded (and acknowledged)."""
        if self._requested.get(device) == settings:
            return self._acks[device]  # type: ignore[return-value]
        self._requested.pop(device, None)
        self._write(records.device_topic(device, "cmd"), settings)
        try:
            ack = self.rig.command(device, settings, reply_type)
        except RequestError as exc:
            self.log_error(device, settings, exc.error, str(exc))
            raise
        except NoReplyError as exc:
            self.log_error(device, settings, None, str(exc))
            raise
        self._write(records.device_topic(device, "ack"), ack)
        self._acks[device] = ack
        self._requested[device] = settings
        return ack

    def forget(self) -> None:
        """The device state is unknown: command every setting again."""
        self._requested.clear()

    def log_error(self, device: str, request: Message, error: object, message: str) -> None:
        """A command (or shot trigger) that failed, on /errors."""
        self._write(
            records.ERRORS,
            records.CommandError(
                device=device,
                request=request.model_dump_json(),
                error=error,  # type: ignore[arg-type]
                message=message,
            ),
        )
