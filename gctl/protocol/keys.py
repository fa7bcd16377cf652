"""The Zenoh key space of a rig (docs/protocol.md).

gctl/<rig>/<device>/cmd      queryable: a command in, the applied settings or an error out
gctl/<rig>/<device>/limits   queryable: the device's limits (empty query payload)
gctl/<rig>/<device>/state    publication: the settings after every applied command
gctl/<rig>/shots             publication: every shot result
gctl/<rig>/node/<name>       liveliness token of each running node
"""

from __future__ import annotations

import re
from typing import Literal, get_args

PREFIX = "gctl"
Device = Literal["raman", "source_mass", "coils", "shot"]
DEVICES: tuple[Device, ...] = get_args(Device)
_NAME = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


def check_name(name: str, what: str = "rig name") -> str:
    """A rig or node name: 1-64 letters, digits, '_' or '-' (no Zenoh wildcards or '/')."""
    if not _NAME.match(name):
        raise ValueError(f"invalid {what} {name!r}: use 1-64 letters, digits, '_' or '-'")
    return name


def _device(rig: str, device: Device, leaf: str) -> str:
    if device not in DEVICES:
        raise ValueError(f"unknown device {device!r}; devices: {', '.join(DEVICES)}")
    return f"{PREFIX}/{check_name(rig)}/{device}/{leaf}"


def cmd_key(rig: str, device: Device) -> str:
    return _device(rig, device, "cmd")


def limits_key(rig: str, device: Device) -> str:
    return _device(rig, device, "limits")


def state_key(rig: str, device: Device) -> str:
    return _device(rig, device, "state")


def state_wildcard(rig: str) -> str:
    """Every device's state publications."""
    return f"{PREFIX}/{check_name(rig)}/*/state"


def shots_key(rig: str) -> str:
    return f"{PREFIX}/{check_name(rig)}/shots"


def node_key(rig: str, node: str) -> str:
    return f"{PREFIX}/{check_name(rig)}/node/{check_name(node, 'node name')}"


def node_wildcard(rig: str) -> str:
    """Every node token of a rig."""
    return f"{PREFIX}/{check_name(rig)}/node/*"
