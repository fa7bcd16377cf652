"""MCAP recorder: one file per campaign, one JSON-schema channel per topic.

Chunks are zstd-compressed and closed (written and flushed to the OS) when they reach
``chunk_size`` bytes or every ``flush_interval_s``, whichever comes first: a crash loses at most
the messages of the last interval. Thread-safe (device state arrives on Zenoh threads).
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from types import TracebackType

from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer
from pydantic import BaseModel

from gctl.errors import UserError

PROFILE = "gctl"


class LogExistsError(UserError, FileExistsError):
    """The log file exists: logs are never overwritten."""


class Recorder:
    """Writes pydantic messages to a new MCAP file (LogExistsError if it exists: a log is never
    overwritten); ``close()`` (or the with-block) finishes it."""

    def __init__(
        self, path: Path | str, flush_interval_s: float = 1.0, chunk_size: int = 1 << 20
    ) -> None:
        self.path = Path(path)
        try:
            self._file = self.path.open("xb")
        except FileExistsError:
            raise LogExistsError(f"{self.path} exists; a log is never overwritten") from None
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library="gctl.recorder")
        self._schemas: dict[type[BaseModel], int] = {}
        self._channels: dict[str, int] = {}
        self._lock = threading.Lock()
        self._dirty = False
        self._closed = False
        self._stop = threading.Event()
        self._flusher = threading.Thread(
            target=self._flush_loop, args=(flush_interval_s,), name="mcap-flush", daemon=True
        )
        self._flusher.start()

    def _channel(self, topic: str, model: type[BaseModel]) -> int:
        channel = self._channels.get(topic)
        if channel is None:
            schema = self._schemas.get(model)
            if schema is None:
                data = json.dumps(model.model_json_schema()).encode()
                schema = self._writer.register_schema(
                    model.__name__, SchemaEncoding.JSONSchema, data
                )
                self._schemas[model] = schema
            channel = self._writer.register_channel(topic, MessageEncoding.JSON, schema)
            self._channels[topic] = channel
        return channel

    def write(self, topic: str, message: BaseModel, publish_time_ns: int | None = None) -> None:
        """Log one message now; ``publish_time_ns`` (default: now) e.g. the instrument time."""
        self.write_json(topic, type(message), message.model_dump_json().encode(), publish_time_ns)

    def write_json(
        self,
        topic: str,
        model: type[BaseModel],
        data: bytes,
        publish_time_ns: int | None = None,
        log_time_ns: int | None = None,
    ) -> None:
        """Log an already serialized ``model`` message (e.g. copied from another log)."""
        now = time.time_ns()
        with self._lock:
            if self._closed:
                raise ValueError(f"recorder {self.path} is closed")
            channel = self._channel(topic, model)
            self._writer.add_message(
                channel,
                log_time=log_time_ns or now,
                data=data,
                publish_time=publish_time_ns or now,
            )
            self._dirty = True

    def flush(self) -> None:
        """Close the open chunk and hand everything to the OS."""
        with self._lock:
            if self._dirty and not self._closed:
                self._writer.flush()
                self._dirty = False

    def _flush_loop(self, interval_s: float) -> None:
        while not self._stop.wait(interval_s):
            self.flush()

    def close(self) -> None:
        """Write the summary and footer; idempotent."""
        self._stop.set()
        if self._flusher.is_alive() and self._flusher is not threading.current_thread():
            self._flusher.join()
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._writer.finish()
            self._file.close()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
