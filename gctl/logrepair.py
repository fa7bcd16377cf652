"""Rewrite the readable part of a campaign log whose writer was killed into a finished MCAP
file (summary and footer included), so that mcap tools and Foxglove open it.

The recipe of NOTES-zenoh-mcap.md: ``NonSeekingReader(log_time_order=False)`` up to the end
error, every schema, channel and message written again in file order. ``copy_log`` copies the
readable records of a log into a running Recorder (``gctl campaign run --resume``).
"""

from __future__ import annotations

import struct
from collections.abc import Collection
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader
from mcap.writer import CompressionType, Writer

from gctl.logfile import check_magic, iter_log
from gctl.recorder import PROFILE, Recorder
from gctl.records import topic_model


def copy_log(src: Path | str, recorder: Recorder, skip: Collection[str] = ()) -> int:
    """Copy every readable gctl record of ``src`` (up to a torn end) into ``recorder``, times
    kept; topics in ``skip`` and unknown topics are left out. Returns the records copied."""
    copied = 0
    with Path(src).open("rb") as f:
        try:
            for topic, data, log_time, publish_time in iter_log(f):
                model = topic_model(topic)
                if model is not None and topic not in skip:
                    recorder.write_json(topic, model, data, publish_time, log_time)
                    copied += 1
        except (McapError, EOFError, KeyError, struct.error):
            pass  # a killed writer's torn end: read_log reports it
    return copied


def recover(src: Path | str, dst: Path | str) -> tuple[int, str]:
    """(messages copied, why reading stopped: '' if the source was complete). LogError (and
    nothing written) if ``src`` is not an MCAP file."""
    with Path(src).open("rb") as f_in:
        check_magic(f_in)
    copied, stopped = 0, ""
    schemas: dict[int, int] = {}
    channels: dict[int, int] = {}
    with Path(src).open("rb") as f_in, Path(dst).open("wb") as f_out:
        writer = Writer(f_out, compression=CompressionType.ZSTD)
        writer.start(profile=PROFILE, library="gctl.logrepair")
        try:
            for schema, channel, message in NonSeekingReader(f_in).iter_messages(
                log_time_order=False
            ):
                if schema is not None and schema.id not in schemas:
                    schemas[schema.id] = writer.register_schema(
                        schema.name, schema.encoding, schema.data
                    )
                if channel.id not in channels:
                    channels[channel.id] = writer.register_channel(
                        channel.topic,
                        channel.message_encoding,
                        schemas.get(channel.schema_id, 0),
                        channel.metadata,
                    )
                writer.add_message(
                    channels[channel.id],
                    message.log_time,
                    message.data,
                    message.publish_time,
                    message.sequence,
                )
                copied += 1
        except (McapError, EOFError, ValueError) as exc:
            stopped = f"{type(exc).__name__}: {exc}"
        writer.finish()
    return copied, stopped
