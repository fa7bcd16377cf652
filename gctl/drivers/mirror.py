"""Follow other devices' settings from their state publications (a split shot device uses it).

``StateMirror`` subscribes to ``gctl/<rig>/<device>/state`` of the devices it follows and keeps
the last valid settings of each. Until a device has been heard of, a background thread asks for
its readback (the ``/state`` query of the driver kit) every ``poll_s``, so a mirror started after
the device learns its state too; a node started (or restarted) later publishes its readback when
it starts serving. The device servers publish before they reply, so a setting acknowledged to
the sequencer has reached the mirror before the sequencer's next shot trigger does (both travel
the same links in order).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Mapping, Sequence

import zenoh
from pydantic import ValidationError

from gctl.protocol.keys import state_key
from gctl.protocol.messages import Empty, Message, oversized

log = logging.getLogger(__name__)


class StateMirror:
    """The last settings of each followed device; ``get(device)`` is None until known."""

    def __init__(
        self,
        session: zenoh.Session,
        rig: str,
        types: Mapping[str, type[Message]],
        poll_s: float = 0.2,
    ) -> None:
        self._session = session
        self._rig = rig
        self._types = dict(types)
        self._values: dict[str, Message] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._poll_s = poll_s
        self._subs = [
            session.declare_subscriber(state_key(rig, d), self._on_sample) for d in self._types
        ]
        self._thread = threading.Thread(target=self._poll, name="state-mirror", daemon=True)
        self._thread.start()

    def get(self, device: str) -> Message | None:
        with self._lock:
            return self._values.get(device)

    def missing(self) -> Sequence[str]:
        with self._lock:
            return [d for d in self._types if d not in self._values]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        for sub in self._subs:
            sub.undeclare()
        self._subs.clear()

    def _store(self, device: str, payload: bytes) -> None:
        try:
            value = self._types[device].model_validate_json(payload)
        except ValidationError as exc:
            log.warning("%s: invalid state ignored (%d errors)", device, exc.error_count())
            return
        with self._lock:
            self._values[device] = value

    def _on_sample(self, sample: zenoh.Sample) -> None:
        device = str(sample.key_expr).split("/")[2]
        too_large = oversized(len(sample.payload), f"{device} state publication")
        if too_large:
            log.warning("%s", too_large)
        elif device in self._types:
            self._store(device, sample.payload.to_bytes())

    def _poll(self) -> None:
        while not self._stop.is_set():
            for device in self.missing():
                replies = self._session.get(
                    state_key(self._rig, device), payload=Empty().model_dump_json(), timeout=1.0
                )
                for reply in replies:
                    if reply.ok is None or oversized(len(reply.ok.payload), device):
                        continue
                    if device not in self._values:
                        self._store(device, reply.ok.payload.to_bytes())
            self._stop.wait(self._poll_s)
