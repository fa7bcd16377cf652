"""The simulated instrument as a Zenoh node: the four devices plus a liveliness token."""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence

from gctl.protocol.keys import node_key, shots_key
from gctl.protocol.messages import CoilSettings, RamanSettings, ShotTrigger, SourceMassSettings
from gctl.protocol.server import DeviceServer
from gctl.protocol.transport import open_session
from sim_backend.instrument import Instrument

LEASE_MS = 2000  # a hung backend loses its liveliness token after this


def serve(
    instrument: Instrument,
    rig: str,
    listen: Sequence[str],
    connect: Sequence[str],
    stop: threading.Event,
    on_ready: Callable[[], None],
    node: str = "sim_backend",
) -> None:
    """Serve the devices until ``stop`` is set; the session is closed on every exit path."""
    inst = instrument
    with open_session(listen, connect, lease_ms=LEASE_MS) as session:
        servers = [
            DeviceServer(session, rig, "raman", RamanSettings, inst.set_raman, inst.raman_limits),
            DeviceServer(
                session, rig, "source_mass", SourceMassSettings, inst.move_mass, inst.mass_limits
            ),
            DeviceServer(session, rig, "coils", CoilSettings, inst.set_coils, inst.coil_limits),
            DeviceServer(session, rig, "shot", ShotTrigger, inst.shoot, None, shots_key(rig)),
        ]
        token = session.liveliness().declare_token(node_key(rig, node))
        try:
            on_ready()
            while not stop.wait(0.2):
                pass
        finally:
            token.undeclare()
            servers.clear()
