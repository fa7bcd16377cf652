"""Helpers shared by tests in several folders: processes, a fast simulator, small plans
(imported as a top-level module: pytest puts tests/ on sys.path for its conftest.py)."""

from __future__ import annotations

from pathlib import Path


def children(pid: int) -> list[int]:
    """PIDs of the direct children of ``pid`` (from /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry.name))
    return out


# Small phase tables for the simulator: the tests check the plumbing, not the Monte Carlo.
FAST_SIM = ["--sim-set", "table.n_atoms=300", "--sim-set", "table.n_atoms_magnetic=20"]


def small_plan(name: str, shots_per_point: int = 100, total_shots: int | None = 800) -> str:
    """A campaign plan (TOML) with a 3-point scan, 100-shot blocks and a small model; without
    ``total_shots``, the default measurement length."""
    total = "" if total_shots is None else f"total_shots = {total_shots}\n"
    return f"""
name = "{name}"
model_atoms = 300
[scan]
offsets_hz = [-2.0e6, 0.0, 2.0e6]
shots_per_point = {shots_per_point}
[measurement]
shots_per_block = 100
{total}"""
