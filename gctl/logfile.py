"""Read a campaign log (MCAP) back: run records, shots as columns, blocks, scans, events, and
the readings of read-only sensors as columns per device (generically: no registry needed).

Reads the records in file order (never the summary or indexes), so a file whose writer was killed
(no summary, no footer, a torn last chunk) reads up to its last complete chunk; ``truncated`` then
says so. Chunks are CRC-checked; messages are parsed directly from the decompressed chunks and the
shots decoded in one JSON call. Imports neither the simulator nor the analysis.
"""

from __future__ import annotations

import os
import struct
import types
import typing
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, get_args, get_origin

import lz4.frame
import numpy as np
import pydantic_core
import zstandard
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from numpy.typing import NDArray

from gctl import records
from gctl.errors import UserError
from gctl.protocol.messages import SCHEMA_VERSION, ShotResult

Columns = dict[str, NDArray[Any]]
_RECORD_HEADER = struct.Struct("<BQ")  # opcode, record length


def _dtype(annotation: Any) -> type[np.generic]:
    if get_origin(annotation) is typing.Literal:
        return np.int8
    args = [a for a in get_args(annotation) if a is not type(None)]
    base = args[0] if get_origin(annotation) in (typing.Union, types.UnionType) else annotation
    if get_origin(base) is typing.Annotated:
        base = get_args(base)[0]
    return {bool: np.bool_, int: np.int64, float: np.float64, str: np.str_}[base]


SHOT_COLUMNS: dict[str, type[np.generic]] = {
    name: _dtype(f.annotation)
    for name, f in ShotResult.model_fields.items()
    if name != "schema_version"
}


@dataclass(frozen=True)
class CampaignLog:
    """A campaign log in memory. ``shots`` holds one array per ShotResult field (in shot order)
    plus ``block`` (index of the Block the shot belongs to, -1 if none). ``blocks`` has one
    entry per block index (its first record); ``segments`` every Block record: a block that was
    interrupted and resumed goes on in a new segment (same index, fresh shot ids).
    ``readings``: per sensor (``/<device>/reading`` topics), one array per reading field plus
    ``t_unix_s`` (when it was logged), ``block`` (the block being run, -1 before the first) and
    ``after_shot_id`` (the last shot logged before it, -1 if none: a per-shot reading follows
    its shot)."""

    path: Path
    run_start: records.RunStart | None
    run_stop: records.RunStop | None
    shots: Columns
    blocks: list[records.Block] = field(default_factory=list)
    segments: list[records.Block] = field(default_factory=list)
    scans: list[records.ScanFit] = field(default_factory=list)
    events: list[records.Event] = field(default_factory=list)
    errors: list[records.CommandError] = field(default_factory=list)
    transitions: list[records.Transition] = field(default_factory=list)
    rejected: list[records.RejectedShot] = field(default_factory=list)
    readings: dict[str, Columns] = field(default_factory=dict)
    truncated: bool = False
    truncation_message: str = ""

    @property
    def n_shots(self) -> int:
        return int(self.shots["shot_id"].shape[0])

    def summary_lines(self) -> list[str]:
        start = self.run_start
        lines = [f"log {self.path}: {self.n_shots} shots, {len(self.blocks)} blocks"]
        if start is not None:
            lines.append(f"campaign {start.campaign!r} on rig {start.rig!r}, seeds {start.seeds}")
        if self.run_stop is not None:
            why = f" ({self.run_stop.message})" if self.run_stop.message else ""
            lines.append(f"stopped: {self.run_stop.status}{why}, {self.run_stop.n_shots} shots")
        if self.truncated:
            lines.append(
                f"TRUNCATED (writer did not finish): recovered {self.n_shots} shots "
                f"up to the last complete chunk ({self.truncation_message})"
            )
        for device, columns in self.readings.items():
            lines.append(f"readings: {device} {columns['t_unix_s'].shape[0]}")
        if self.rejected:
            lines.append(
                f"REJECTED: {len(self.rejected)} shots did not report their commanded settings "
                f"(kept out of the analysis; first: {self.rejected[0].reason})"
            )
        lines.extend(f"event {e.kind}: {e.message}" for e in self.events)
        return lines


class LogError(UserError, ValueError):
    """A file that is not a readable gctl campaign log (the message says why)."""


def _columns(rows: list[Any]) -> Columns:
    """One array per shot field, dtype from the ShotResult annotations."""
    if not all(isinstance(r, dict) for r in rows):
        raise LogError("a /shots message is not a JSON object")
    bad = [r.get("schema_version") for r in rows if r.get("schema_version") != SCHEMA_VERSION]
    if bad:
        raise LogError(f"{len(bad)} shots with unknown schema_version {bad[0]!r}")
    for name in SHOT_COLUMNS:
        missing = sum(name not in r for r in rows)
        if missing:
            raise LogError(f"{missing} shots without the field {name!r}")
    try:
        return {
            name: np.array([r[name] for r in rows], dtype=dtype)
            for name, dtype in SHOT_COLUMNS.items()
        }
    except (TypeError, ValueError) as exc:
        raise LogError(f"a /shots field has the wrong type: {exc}") from None


READING_CONTEXT = ("t_unix_s", "block", "after_shot_id")


@dataclass
class _Readings:
    """One sensor's reading payloads in file order, with where each one was logged."""

    payloads: list[bytes] = field(default_factory=list)
    log_time_ns: list[int] = field(default_factory=list)
    block: list[int] = field(default_factory=list)
    shot_index: list[int] = field(default_factory=list)  # into the shots, -1: none before

    def columns(self, device: str, shot_id: NDArray[np.int64]) -> Columns:
        """One array per reading field (dtype as the JSON values), plus READING_CONTEXT."""
        try:
            rows = pydantic_core.from_json(b"[" + b",".join(self.payloads) + b"]")
        except ValueError as exc:
            raise LogError(f"a /{device}/reading message is not valid JSON: {exc}") from None
        if not all(isinstance(r, dict) for r in rows):
            raise LogError(f"a /{device}/reading message is not a JSON object")
        names = [k for k in rows[0] if k != "schema_version"]
        if any(set(r) - {"schema_version"} != set(names) for r in rows):
            raise LogError(f"/{device}/reading: readings with different fields")
        if set(names) & set(READING_CONTEXT):
            raise LogError(f"/{device}/reading: a field named like {READING_CONTEXT}")
        columns = {name: np.array([r[name] for r in rows]) for name in names}
        index = np.array(self.shot_index, dtype=np.int64)
        return {
            **columns,
            "t_unix_s": np.array(self.log_time_ns, dtype=np.float64) / 1e9,
            "block": np.array(self.block, dtype=np.int64),
            "after_shot_id": np.where(index >= 0, shot_id[np.maximum(index, 0)], -1),
        }


def _block_column(shot_id: NDArray[np.int64], blocks: list[records.Block]) -> NDArray[np.int64]:
    out = np.full(shot_id.shape, -1, dtype=np.int64)
    if not blocks:
        return out
    ordered = sorted(blocks, key=lambda b: b.first_shot_id)
    first = np.array([b.first_shot_id for b in ordered], dtype=np.int64)
    end = first + np.array([b.n_shots for b in ordered], dtype=np.int64)
    index = np.array([b.index for b in ordered], dtype=np.int64)
    i = np.searchsorted(first, shot_id, side="right") - 1
    inside = (i >= 0) & (shot_id < end[np.maximum(i, 0)])
    out[inside] = index[i[inside]]
    return out


_MODELS: dict[str, type[records.Message]] = {
    records.BLOCKS: records.Block,
    records.SCAN: records.ScanFit,
    records.EVENTS: records.Event,
    records.ERRORS: records.CommandError,
    records.RUN_STATE: records.Transition,
    records.REJECTED: records.RejectedShot,
}


_READING = "/reading"  # the end of records.device_topic(device, "reading")
_MESSAGE_HEADER = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time


_MAGIC = b"\x89MCAP0\r\n"
_CHUNK_HEADER = struct.Struct("<QQQI")  # start time, end time, uncompressed size, crc


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "zstd":
        return zstandard.decompress(data, size)
    if compression == "lz4":
        return bytes(lz4.frame.decompress(data))
    if compression == "":
        return data
    raise McapError(f"unsupported chunk compression {compression!r}")


def _read_chunk(body: bytes) -> bytes:
    """The uncompressed, CRC-checked records of a Chunk record body."""
    _t0, _t1, size, crc = _CHUNK_HEADER.unpack_from(body, 0)
    pos = _CHUNK_HEADER.size
    (name_len,) = struct.unpack_from("<I", body, pos)
    compression = body[pos + 4 : pos + 4 + name_len].decode()
    pos += 4 + name_len
    (data_len,) = struct.unpack_from("<Q", body, pos)
    data = _decompress(compression, body[pos + 8 : pos + 8 + data_len], size)
    if crc != 0 and zlib.crc32(data) != crc:
        raise McapError("chunk CRC mismatch")
    return data


def _records(data: bytes, topics: dict[int, str]) -> Iterator[tuple[str, bytes, int, int]]:
    """(topic, payload, log time, publish time) of the Message records in ``data``,
    registering Channel records."""
    pos, end = 0, len(data)
    while pos < end:
        opcode, length = _RECORD_HEADER.unpack_from(data, pos)
        body = pos + _RECORD_HEADER.size
        pos = body + length
        if pos > end:
            raise McapError("record runs past the end of its chunk")
        if opcode == Opcode.MESSAGE:
            channel_id, _seq, log_time, publish_time = _MESSAGE_HEADER.unpack_from(data, body)
            yield (
                topics[channel_id],
                data[body + _MESSAGE_HEADER.size : pos],
                log_time,
                publish_time,
            )
        elif opcode == Opcode.CHANNEL:
            channel_id, _schema_id, topic_len = struct.unpack_from("<HHI", data, body)
            topics[channel_id] = data[body + 8 : body + 8 + topic_len].decode()


def check_magic(f: BinaryIO) -> None:
    """LogError unless ``f`` starts with the MCAP magic (an empty file is named as such)."""
    head = f.read(len(_MAGIC))
    if not head:
        raise LogError("empty file (zero length), not an MCAP log")
    if head != _MAGIC:
        raise LogError("not an MCAP file (bad magic)")


def iter_log(f: BinaryIO) -> Iterator[tuple[str, bytes, int, int]]:
    """(topic, payload, log time, publish time) in file order up to the data end (the summary
    repeats what came before). Parsed directly: mcap's record objects cost ~15 us per message
    and index entry."""
    check_magic(f)
    size = os.fstat(f.fileno()).st_size
    topics: dict[int, str] = {}
    while True:
        head = f.read(_RECORD_HEADER.size)
        if not head:
            raise EOFError("file ends before the data-end record")
        if len(head) < _RECORD_HEADER.size:
            raise EOFError("file ends inside a record header")
        opcode, length = _RECORD_HEADER.unpack(head)
        if length > size - f.tell():  # a torn or corrupt length: never read past the end
            raise EOFError(f"file ends inside a record ({length} bytes announced)")
        body = f.read(length)
        if len(body) < length:
            raise EOFError("file ends inside a record")
        if opcode == Opcode.CHUNK:
            yield from _records(_read_chunk(body), topics)
        elif opcode in (Opcode.MESSAGE, Opcode.CHANNEL):
            yield from _records(head + body, topics)
        elif opcode in (Opcode.DATA_END, Opcode.FOOTER):
            return


def read_log(path: Path | str) -> CampaignLog:
    """Read a whole campaign log; works on finished files and on files of killed writers
    (everything up to the last complete chunk)."""
    path = Path(path)
    shot_payloads: list[bytes] = []
    lists: dict[str, list[Any]] = {topic: [] for topic in _MODELS}
    readings: dict[str, _Readings] = {}
    start: records.RunStart | None = None
    stop: records.RunStop | None = None
    truncated, message = False, ""
    with path.open("rb") as f:
        check_magic(f)
        f.seek(0)
        try:
            for topic, data, t_log, _t_pub in iter_log(f):
                if topic == records.SHOTS:
                    shot_payloads.append(data)
                elif topic.endswith(_READING) and topic.count("/") == 2:
                    r = readings.setdefault(topic[1 : -len(_READING)], _Readings())
                    r.payloads.append(data)
                    r.log_time_ns.append(t_log)
                    r.block.append(lists[records.BLOCKS][-1].index if lists[records.BLOCKS] else -1)
                    r.shot_index.append(len(shot_payloads) - 1)
                elif topic in _MODELS:
                    lists[topic].append(records.decode(_MODELS[topic], data))
                elif topic == records.RUN_START:
                    start = records.decode(records.RunStart, data)
                elif topic == records.RUN_STOP:
                    stop = records.decode(records.RunStop, data)
        except (McapError, EOFError, ValueError, KeyError, struct.error) as exc:
            truncated, message = True, f"{type(exc).__name__}: {exc}"
    if start is None and not shot_payloads:
        why = f" ({message})" if truncated else ""
        raise LogError(f"not a gctl campaign log: no /run/start record and no shots{why}")
    try:
        rows = pydantic_core.from_json(b"[" + b",".join(shot_payloads) + b"]", cache_strings="keys")
    except ValueError as exc:
        raise LogError(f"a /shots message is not valid JSON: {exc}") from None
    shots = _columns(rows)
    segments = lists[records.BLOCKS]
    shots["block"] = _block_column(shots["shot_id"], segments)
    first: dict[int, records.Block] = {}
    for b in segments:
        first.setdefault(b.index, b)
    blocks = list(first.values())
    return CampaignLog(
        path=path,
        run_start=start,
        run_stop=stop,
        shots=shots,
        blocks=blocks,
        segments=segments,
        scans=lists[records.SCAN],
        events=lists[records.EVENTS],
        errors=lists[records.ERRORS],
        transitions=lists[records.RUN_STATE],
        rejected=lists[records.REJECTED],
        readings={d: r.columns(d, shots["shot_id"]) for d, r in readings.items()},
        truncated=truncated,
        truncation_message=message,
    )
