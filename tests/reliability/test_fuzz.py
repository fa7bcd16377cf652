"""Bad messages, fuzzed with hypothesis: random bytes, wrong schema versions, missing and extra
fields, wrong types, NaN, infinities, huge numbers and replayed shot ids are refused with an
error reply by a real backend process (which logs the refusal) and the node keeps serving; every
decoder refuses them with a ValidationError (protocol messages, log records) or a clear LogError
(log files). Default: a few hundred cases; the slow variant over 10^4."""

from __future__ import annotations

import contextlib
import json
import math
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError
from reliability_procs import backend

from gctl import records
from gctl.logfile import LogError, read_log
from gctl.protocol.keys import cmd_key, limits_key
from gctl.protocol.messages import (
    CoilSettings,
    Empty,
    ErrorReply,
    Message,
    RamanSettings,
    ShotResult,
    ShotTrigger,
    SourceMassSettings,
)
from gctl.protocol.transport import free_tcp_endpoint, open_session

VALID: dict[str, dict[str, Any]] = {
    "raman": {"schema_version": 1, "detuning_hz": 1.0e6, "k_sign": 1, "T_s": 0.22},
    "source_mass": {"schema_version": 1, "position": "far"},
    "coils": {
        "schema_version": 1,
        "bias_current_a": 0.01,
        "short_current_a": 0.02,
        "pulse_start_after_pi_s": 0.0,
        "pulse_duration_s": 0.004,
        "pulse_enabled": True,
    },
    "shot": {"schema_version": 1, "shot_id": 0, "k_sign": None},
}
# Fields without a default (dropping one makes the message invalid).
REQUIRED = {d: [k for k in v if k not in ("schema_version", "k_sign")] for d, v in VALID.items()}
BAD_VALUES = [
    math.nan,
    math.inf,
    -math.inf,
    1e308 * 10,
    10**400,
    -(10**30),
    2**63,
    "yes",
    "1.0",
    None,
    [],
    {},
    True,
    1.5,
    "x" * 100,
]


def _mutations(device: str) -> st.SearchStrategy[bytes]:
    """Payloads that no device may accept (each strategy breaks the message one way)."""
    base = VALID[device]
    fields = [k for k in base if k != "schema_version"]

    def dump(d: dict[str, Any]) -> bytes:
        return json.dumps(d).encode()  # NaN and Infinity are written as the bare tokens

    def with_field(k: str, v: Any) -> bytes:
        return dump({**base, k: v})

    def bad_value(k: str, v: Any) -> bytes | None:
        msg = {**base, k: v}
        try:
            MODELS[device].model_validate(msg)  # still a valid message (then not a case)?
        except ValidationError:
            return dump(msg)
        return None

    return st.one_of(
        st.binary(max_size=200),
        st.text(max_size=100).map(str.encode),
        st.integers().filter(lambda v: v != 1).map(lambda v: with_field("schema_version", v)),
        st.sampled_from(REQUIRED[device]).map(
            lambda k: dump({f: v for f, v in base.items() if f != k})
        ),
        st.text(min_size=1, max_size=20)
        .filter(lambda k: k not in base)
        .map(lambda k: with_field(k, 0)),
        st.tuples(st.sampled_from(fields), st.sampled_from(BAD_VALUES))
        .map(lambda kv: bad_value(*kv))
        .filter(lambda b: b is not None),
        st.recursive(
            st.none() | st.booleans() | st.floats() | st.text(max_size=10),
            lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner),
            max_leaves=10,
        ).map(lambda v: json.dumps(v).encode()),
    ).filter(lambda b: b is not None)  # type: ignore[return-value]


MODELS: dict[str, type[Message]] = {
    "raman": RamanSettings,
    "source_mass": SourceMassSettings,
    "coils": CoilSettings,
    "shot": ShotTrigger,
}


class Rig:
    """A session on a real backend: send raw payloads, check the replies."""

    def __init__(self, session: zenoh.Session) -> None:
        self.session = session
        self.shot_id = time.time_ns() // 1000

    def ask(self, key: str, payload: bytes) -> zenoh.Reply:
        replies = list(self.session.get(key, payload=payload, timeout=10.0))
        assert len(replies) == 1
        return replies[0]

    def refused(self, key: str, payload: bytes) -> ErrorReply:
        reply = self.ask(key, payload)
        assert reply.err is not None, f"accepted: {payload!r}"
        return ErrorReply.model_validate_json(reply.err.payload.to_bytes())

    def still_serves(self, device: str) -> None:
        msg = dict(VALID[device])
        if device == "shot":
            self.shot_id += 1
            msg["shot_id"] = self.shot_id
        reply = self.ask(cmd_key("sim", device), json.dumps(msg).encode())
        assert reply.ok is not None, reply.err.payload.to_bytes() if reply.err else None


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Rig, Path]]:
    """A backend whose stderr (its log) goes to a file."""
    endpoint = free_tcp_endpoint()
    err = tmp_path_factory.mktemp("fuzz") / "backend.stderr"
    with err.open("w") as stderr:
        b = backend(endpoint, "--seed", "5", stderr=stderr)
        try:
            with open_session(connect=[endpoint]) as session:
                yield Rig(session), err
        finally:
            b.stop()


def _fuzz_node(rig: tuple[Rig, Path], n: int) -> None:
    r, err = rig
    counts = dict.fromkeys(MODELS, 0)

    @settings(
        max_examples=n,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
        database=None,
    )
    @given(st.sampled_from(list(MODELS)).flatmap(lambda d: st.tuples(st.just(d), _mutations(d))))
    def one(case: tuple[str, bytes]) -> None:
        device, payload = case
        error = r.refused(cmd_key("sim", device), payload)
        assert error.code in ("invalid", "limit"), (payload, error)
        if error.code == "limit":
            assert error.limit and error.limit.startswith(device)
        r.still_serves(device)
        counts[device] += 1

    one()
    assert all(counts.values()), counts
    # Limits queries take an empty message only.
    for device in ("raman", "source_mass", "coils"):
        assert r.refused(limits_key("sim", device), b'{"schema_version": 2}').code == "invalid"
    # A replayed shot id is refused by the shot device (code "state").
    r.still_serves("shot")
    replay = json.dumps({**VALID["shot"], "shot_id": r.shot_id}).encode()
    assert r.refused(cmd_key("sim", "shot"), replay).code == "state"
    r.still_serves("shot")
    time.sleep(0.2)
    logged = err.read_text()
    assert logged.count("refused (invalid)") >= sum(counts.values()) * 0.5
    assert "shot: refused (state)" in logged


def test_fuzz_node(rig: tuple[Rig, Path]) -> None:
    _fuzz_node(rig, 300)


@pytest.mark.slow
def test_fuzz_node_long(rig: tuple[Rig, Path]) -> None:
    _fuzz_node(rig, 10_000)


DECODERS: list[type[Message]] = [
    *MODELS.values(),
    ShotResult,
    ErrorReply,
    Empty,
    records.RunStart,
    records.RunStop,
    records.Block,
    records.ScanFit,
    records.Event,
    records.Transition,
    records.CommandError,
]


def _fuzz_decoders(n: int) -> None:
    @settings(max_examples=n, deadline=None, database=None)
    @given(
        st.sampled_from(DECODERS),
        st.one_of(st.binary(max_size=300), *(_mutations(d) for d in MODELS)),
    )
    def one(model: type[Message], payload: bytes) -> None:
        with contextlib.suppress(ValidationError):  # the one way to refuse
            model.model_validate_json(payload)

    one()


def test_fuzz_decoders() -> None:
    _fuzz_decoders(300)


@pytest.mark.slow
def test_fuzz_decoders_long() -> None:
    _fuzz_decoders(10_000)


@settings(max_examples=150, deadline=None, database=None)
@given(st.binary(max_size=400))
def test_fuzz_log_files(tmp_path_factory: pytest.TempPathFactory, data: bytes) -> None:
    path = tmp_path_factory.mktemp("log") / "f.mcap"
    path.write_bytes(b"\x89MCAP0\r\n" + data)
    with pytest.raises(LogError):
        read_log(path)
