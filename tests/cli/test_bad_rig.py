"""A rig that answers wrongly is the user's problem to fix, not a gctl bug: a malformed limits
reply ends `gctl campaign run --connect` with one line naming the device, exit status 2, no
traceback, and nothing commanded (gctl.errors: RigError is a UserError)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from gctl.protocol.transport import free_tcp_endpoint, open_session

GCTL = [sys.executable, "-m", "gctl"]
RANGE = {"schema_version": 1, "min": -1.0, "max": 1.0}
LIMITS = {
    "raman": {"schema_version": 1, "detuning_hz": RANGE, "T_s": RANGE},
    "source_mass": {"schema_version": 1, "positions": ["close", "far"]},
    "coils": {"schema_version": 1, "bias_current_a": "lots"},  # the malformed reply
}


def test_a_malformed_limits_reply_is_one_line(tmp_path: Path) -> None:
    endpoint = free_tcp_endpoint()
    out = ["--out", str(tmp_path / "bad.mcap"), "--no-progress"]
    commands: list[str] = []

    def limits(device: str):
        return lambda query: query.reply(query.key_expr, json.dumps(LIMITS[device]))

    def command(query) -> None:
        commands.append(str(query.key_expr))

    with open_session(listen=[endpoint]) as session:
        keep = [session.declare_queryable(f"gctl/bad/{d}/cmd", command) for d in (*LIMITS, "shot")]
        keep += [session.declare_queryable(f"gctl/bad/{d}/limits", limits(d)) for d in LIMITS]
        done = subprocess.run(
            [*GCTL, "campaign", "run", "--connect", endpoint, "--plan-set", "rig=bad", *out],
            capture_output=True,
            text=True,
            timeout=120,
        )
        del keep
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gctl: error: coils: invalid"), done.stderr
    assert "bias_current_a" in lines[0]
    assert commands == []
    assert not (tmp_path / "bad.mcap").exists()
