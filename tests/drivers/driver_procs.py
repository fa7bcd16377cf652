"""Driver processes on a loopback rig: a hub node that listens (a Zenoh router) and driver nodes
that join it, each a real ``gctl`` process, always reaped."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

from gctl.backend_process import READY

FAST_SIM = ["--sim-set", "table.n_atoms=100", "--sim-set", "table.n_atoms_magnetic=12"]
SCPI_SIM = ["--driver-set", "visa_library=@sim"]
COIL_DRIVERS = {"sim": ["sim:coils"], "scpi": ["scpi-coils", *SCPI_SIM]}


class Node:
    """A ``gctl`` node process; ``stop()`` terminates and reaps it (SIGKILL after 10 s)."""

    def __init__(self, argv: Sequence[str]) -> None:
        cmd = [sys.executable, "-m", "gctl", *argv, "--exit-on-stdin-eof"]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line.startswith(READY):
            self.stop()
            raise RuntimeError(f"{' '.join(argv)}: not ready ({line!r})")

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        for stream in (self.proc.stdin, self.proc.stdout):
            if stream is not None:
                stream.close()
        return self.proc.wait()


@contextmanager
def nodes(*argvs: Sequence[str]) -> Iterator[list[Node]]:
    """Start the nodes in order (the first usually listens); stop them all in reverse."""
    started: list[Node] = []
    try:
        for argv in argvs:
            started.append(Node(argv))
        yield started
    finally:
        for node in reversed(started):
            node.stop()


def driver(spec: Sequence[str], endpoint: str, rig: str = "sim") -> list[str]:
    return ["driver", "serve", *spec, "--connect", endpoint, "--rig", rig, *FAST_SIM]
