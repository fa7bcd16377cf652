"""Process helpers shared by tests in several folders (imported as a top-level module: pytest
puts tests/ on sys.path for its conftest.py)."""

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
