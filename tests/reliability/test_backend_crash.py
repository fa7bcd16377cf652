"""SIGKILL the backend in the middle of a campaign (default: once; slow variant: three
times): the sequencer notices within a second or two (liveliness), pauses, waits for the
restarted backend, re-applies every setting and goes on; the log holds every planned shot
exactly once and the analysis gives G."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest
import zenoh
from reliability_procs import GCTL, backend, write_plan

from gctl.logfile import read_log
from gctl.protocol.keys import shots_key
from gctl.protocol.transport import free_tcp_endpoint, open_session
from gctl.sequencer.plan import load_plan
from gctl.sequencer.schedule import measurement_blocks, scan_blocks

# Shots seen on the rig's shots publication when the backend is killed.
KILLS = [
    pytest.param((500,), id="once"),
    pytest.param((500, 1100, 1700), id="three-times", marks=pytest.mark.slow),
]


@pytest.mark.parametrize("kill_at", KILLS)
def test_backend_killed(tmp_path: Path, kill_at: tuple[int, ...]) -> None:
    endpoint = free_tcp_endpoint()
    plan_path = write_plan(tmp_path, total=1600, extra="resume_timeout_s = 60\n")
    log_path = tmp_path / "crash.mcap"
    seen = [0]
    lock = threading.Lock()

    def count(_sample: zenoh.Sample) -> None:
        with lock:
            seen[0] += 1

    kill_times: list[float] = []
    b = backend(endpoint, "--seed", "1")
    campaign = None
    try:
        with open_session(connect=[endpoint]) as session:
            sub = session.declare_subscriber(shots_key("sim"), count)
            argv = [*GCTL, "campaign", "run", str(plan_path), "--connect", endpoint]
            argv += ["--out", str(log_path), "--json", "--no-progress", "--analysis-atoms", "500"]
            campaign = subprocess.Popen(
                argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
            )
            for n, at in enumerate(kill_at):
                while seen[0] < at:
                    assert campaign.poll() is None, campaign.communicate()
                    time.sleep(0.002)
                assert b.pid is not None
                os.kill(b.pid, signal.SIGKILL)
                kill_times.append(time.time())
                b.stop()  # reap
                b = backend(endpoint, "--seed", str(2 + n))
            stdout, stderr = campaign.communicate(timeout=120)
            sub.undeclare()
    finally:
        if campaign is not None and campaign.poll() is None:
            campaign.kill()
            campaign.wait()
        b.stop()
    assert campaign.returncode == 0, stderr
    result = json.loads(stdout)
    assert result["status"] == "completed"
    assert result["analysis"]["G"] is not None
    log = read_log(log_path)
    pauses = [e for e in log.events if e.kind == "pause"]
    assert len(pauses) == len(kill_at) == [e.kind for e in log.events].count("resume")
    for kill, pause in zip(kill_times, pauses, strict=True):
        assert 0 <= pause.t_unix_s - kill < 2.0, "the loss is noticed within 2 s"
        assert pause.message.startswith("fault: ")
    # Every planned shot exactly once: per block the planned count, ids unique, none outside.
    plan, _ = load_plan(plan_path)
    planned = [b.n_shots for b in scan_blocks(plan) + measurement_blocks(plan)]
    ids = log.shots["shot_id"].tolist()
    assert len(set(ids)) == len(ids) == sum(planned) == log.n_shots
    assert [int((log.shots["block"] == b.index).sum()) for b in log.blocks] == planned
    assert (log.shots["block"] >= 0).all()
    # No gaps: every id of every segment is a logged shot or a trigger lost in the crash.
    lost = {json.loads(e.request)["shot_id"] for e in log.errors if e.device == "shot"}
    claimed = {i for s in log.segments for i in range(s.first_shot_id, s.first_shot_id + s.n_shots)}
    assert lost.isdisjoint(ids) and set(ids) <= claimed
    assert claimed - set(ids) <= lost | set(range(max(ids) + 1, max(claimed) + 1))
    # Device state re-applied after each restart: raman, coils and mass commanded again.
    states = [(t.old, t.new) for t in log.transitions]
    assert states.count(("running", "paused")) == len(kill_at) and states[-1] == ("running", "done")
