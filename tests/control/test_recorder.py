"""The MCAP recorder and the log reader, on real files (finished and from a killed writer)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from proc_utils import example_shot

from gctl import records
from gctl.logfile import SHOT_COLUMNS, read_log
from gctl.protocol.messages import RamanSettings
from gctl.recorder import Recorder


def write_example(path: Path, n: int) -> None:
    with Recorder(path) as rec:
        rec.write(
            records.RUN_START,
            records.RunStart(
                run_id="test-run",
                campaign="t",
                rig="sim",
                backend=records.BackendInfo(kind="external", endpoint="tcp/127.0.0.1:1"),
                plan_toml="",
                plan={},
                apparatus={"name": "x"},
                seeds={"backend": 1},
                versions={"gctl": "0"},
                git_revision=None,
                started_unix_s=1.0,
            ),
        )
        raman = RamanSettings(detuning_hz=1e8, k_sign=1, T_s=0.22)
        rec.write(records.device_topic("raman", "cmd"), raman)
        rec.write(records.device_topic("raman", "ack"), raman)
        block = records.Block(
            index=0,
            kind="measure",
            position="far",
            detuning_hz=1e8,
            k_sign=1,
            k_reversal=False,
            pulse_enabled=True,
            first_shot_id=0,
            n_shots=n // 2,
        )
        rec.write(records.BLOCKS, block)
        for i in range(n):
            rec.write(
                records.SHOTS,
                example_shot(i),
                publish_time_ns=int(example_shot(i).timestamp_s * 1e9),
            )
        rec.write(records.EVENTS, records.Event(kind="info", message="done", t_unix_s=2.0))
        rec.write(
            records.RUN_STOP,
            records.RunStop(status="completed", message="", n_shots=n, stopped_unix_s=3.0),
        )


def test_standard_reader_sees_json_schema_channels(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    write_example(path, 50)
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == {
            "/run/start",
            "/raman/cmd",
            "/raman/ack",
            "/blocks",
            "/shots",
            "/events",
            "/run/stop",
        }
        for channel in topics.values():
            assert channel.message_encoding == "json"
            schema = summary.schemas[channel.schema_id]
            assert schema.encoding == "jsonschema"
            assert "properties" in json.loads(schema.data)
        assert summary.schemas[topics["/shots"].schema_id].name == "ShotResult"
        n = sum(1 for _ in reader.iter_messages(topics=["/shots"]))
    assert n == 50


def test_reader_columns(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    write_example(path, 40)
    log = read_log(path)
    assert not log.truncated
    assert log.n_shots == 40
    assert set(log.shots) == set(SHOT_COLUMNS) | {"block"}
    assert log.shots["shot_id"].tolist() == list(range(40))
    assert log.shots["k_sign"].dtype.kind == "i"
    assert log.shots["mass_position"][1] == "close"
    assert log.shots["block"].tolist() == [0] * 20 + [-1] * 20
    assert log.run_start is not None and log.run_start.seeds == {"backend": 1}
    assert log.run_stop is not None and log.run_stop.status == "completed"
    assert [e.message for e in log.events] == ["done"]


WRITER = textwrap.dedent(
    """
    import sys, time
    sys.path.insert(0, {tests!r})
    from proc_utils import example_shot
    from gctl import records
    from gctl.recorder import Recorder
    rec = Recorder({path!r}, flush_interval_s=0.05)
    i = 0
    while True:
        rec.write(records.SHOTS, example_shot(i))
        i += 1
        if i == 2000:
            print("written", flush=True)
        if i % 100 == 0:
            time.sleep(0.005)
    """
)


def test_killed_writer_is_recovered(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    script = WRITER.format(tests=str(Path(__file__).parents[1]), path=str(path))
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "written"
        time.sleep(0.3)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    log = read_log(path)
    assert log.truncated
    assert log.n_shots >= 2000
    assert log.shots["shot_id"].tolist() == list(range(log.n_shots))
    assert any("TRUNCATED" in line for line in log.summary_lines())
    info = subprocess.run(
        [sys.executable, "-m", "gctl", "log", "info", str(path)], capture_output=True, text=True
    )
    assert info.returncode == 0
    assert f"recovered {log.n_shots} shots" in info.stdout
    # The reference reader of NOTES-zenoh-mcap.md sees the same shots.
    with path.open("rb") as f:
        n_ref = 0
        with pytest.raises((McapError, EOFError, ValueError)):
            for _s, channel, _m in NonSeekingReader(f).iter_messages(log_time_order=False):
                n_ref += channel.topic == "/shots"
    assert n_ref == log.n_shots
    fixed = tmp_path / "fixed.mcap"
    done = subprocess.run(
        [sys.executable, "-m", "gctl", "log", "recover", str(path), str(fixed)],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0 and f"{log.n_shots} messages" in done.stdout
    with fixed.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == log.n_shots
    assert not read_log(fixed).truncated
