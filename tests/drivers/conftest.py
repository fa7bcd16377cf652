"""The split simulated rig the driver tests add their coil drivers to."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from driver_procs import FAST_SIM, driver, nodes

from gctl.protocol.transport import free_tcp_endpoint


@pytest.fixture(scope="module")
def split_rig() -> Iterator[str]:
    """Shot, raman and source_mass as three simulated processes (no coils: tests add one)."""
    endpoint = free_tcp_endpoint()
    hub = ["backend", "serve", "--devices", "shot", "--listen", endpoint, *FAST_SIM]
    with nodes(hub, driver(["sim:raman"], endpoint), driver(["sim:source_mass"], endpoint)):
        yield endpoint
