"""Helpers for the reliability tests: real processes on loopback, always reaped."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import IO

from gctl.backend_process import BackendProcess

GCTL = [sys.executable, "-m", "gctl"]
# Small phase tables and analysis model: the tests check the plumbing, not the Monte Carlo.
FAST_SIM = ["--sim-set", "table.n_atoms=300", "--sim-set", "table.n_atoms_magnetic=20"]
PLAN = """
name = "reliability"
model_atoms = 300
[scan]
offsets_hz = [-2.0e6, 0.0, 2.0e6]
shots_per_point = 150
[measurement]
shots_per_block = 100
total_shots = {total}
"""


def client_config(tmp: Path, user: str, password: str) -> Path:
    """A Zenoh JSON5 file with ``user``'s usrpwd credentials."""
    path = tmp / f"{user}-{password}.json5"
    auth = {"user": user, "password": password}
    path.write_text(json.dumps({"transport": {"auth": {"usrpwd": auth}}}))
    return path


def write_plan(tmp_path: Path, total: int = 1600, extra: str = "") -> Path:
    path = tmp_path / "plan.toml"
    path.write_text(extra + PLAN.format(total=total))
    return path


def backend(endpoint: str, *extra: str, stderr: IO[str] | None = None) -> BackendProcess:
    """A started, serving simulated backend (stop() it)."""
    b = BackendProcess(["--rig", "sim", "--listen", endpoint, *FAST_SIM, *extra], stderr=stderr)
    b.start()
    try:
        b.wait_ready()
    except BaseException:
        b.stop()
        raise
    return b


def gctl(args: Sequence[str], timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*GCTL, *args], capture_output=True, text=True, timeout=timeout)
