"""Acceptance tests of devices per rig: a lab adds a read-only source-mass thermometer, or a
settings device (a tilt stage), as ONE registry entry plus a driver, both written here (no
project file knows them), and names it in the campaign plan's ``devices``. Served by the driver
kit next to the simulated instrument, a sensor is read per block or per shot as its spec says
and its readings come back from the log; a settings device is commanded with the plan's
``device_settings`` and its acknowledgement logged; the conformance suite checks both. A
device of the plan that no node serves stops the run before anything is commanded, and one
that is only installed (registered, as an entry point is) but not named leaves a campaign on the
simulated rig, which does not serve it, untouched."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import zenoh
from proc_utils import node_in_thread
from pydantic import Field

from gctl.config import load_apparatus
from gctl.drivers.conformance import check_device, check_rig
from gctl.drivers.kit import DriverNode, SensorDriver, SettingsDriver
from gctl.protocol.devices import BUILTIN_NAMES, DeviceSpec, ReadEvery, register, unregister
from gctl.protocol.limits import LimitError
from gctl.protocol.messages import Finite, Message
from gctl.record.logfile import read_log
from gctl.sequencer.campaign import Campaign
from gctl.sequencer.plan import load_plan
from gctl.sequencer.runner import PlanError
from gctl.sequencer.runspec import ExternalRig, RunSpec
from gctl.transport.backend_process import BackendProcess
from gctl.transport.client import NoReplyError
from gctl.transport.session import open_session
from gctl.wiring import analysis_ports, zenoh_rig

PLAN = [
    "scan.enabled=false",
    "measurement.shots_per_block=20",
    "measurement.k_reversal=false",  # one k_eff direction (the default plan reverses it)
    "measurement.total_shots=80",  # 4 blocks, FCCF: no G (a calibration run)
    "calibration=true",
    "model_atoms=200",
]


class SourceMassTemperature(Message):
    """The source-mass temperature."""

    temperature_K: Finite = Field(gt=0)


def thermometer_spec(read_every: ReadEvery) -> DeviceSpec[Message, SourceMassTemperature, Message]:
    """The one registry entry of the new device."""
    return DeviceSpec(
        "source_mass_thermometer", SourceMassTemperature, read_every=read_every, timeout_s=2.0
    )


class Thermometer(SensorDriver[SourceMassTemperature]):
    """A thermometer warming by 1 mK per reading."""

    def __init__(self, spec: DeviceSpec[Message, SourceMassTemperature, Message]) -> None:
        self.spec = spec  # type: ignore[misc]
        self.readings = 0

    def read(self) -> SourceMassTemperature:
        self.readings += 1
        return SourceMassTemperature(temperature_K=293.15 + 1e-3 * self.readings)


@pytest.fixture(params=["block", "shot"])
def thermometer(
    request: pytest.FixtureRequest, backend: tuple[str, BackendProcess]
) -> Iterator[tuple[DeviceSpec[Message, SourceMassTemperature, Message], Thermometer]]:
    """The thermometer registered in this process and served by a driver-kit node that joins the
    simulated rig; unregistered afterwards."""
    endpoint, _ = backend
    spec = register(thermometer_spec(request.param))
    driver = Thermometer(spec)
    node = DriverNode("sim", "thermometer", [driver])
    try:
        with node_in_thread(node, [], [endpoint]):
            yield spec, driver
    finally:
        unregister(spec.name)


def devices_override(*extra: str) -> str:
    """``--set devices=[...]``: the built-ins and ``extra``."""
    names = ", ".join(f'"{n}"' for n in (*BUILTIN_NAMES, *extra))
    return f"devices=[{names}]"


def campaign(session: zenoh.Session, endpoint: str, *overrides: str) -> Campaign:
    cfg = load_apparatus(None, None, [])
    plan, plan_text = load_plan(None, [*PLAN, *overrides])
    spec = RunSpec.new(plan, cfg, plan_text=plan_text, embedded=False)
    rig = zenoh_rig(session, plan)
    return Campaign.from_spec(spec, rig, analysis_ports(plan, cfg), ExternalRig(endpoint))


def test_a_new_sensor_is_read_logged_and_checked(
    backend: tuple[str, BackendProcess],
    thermometer: tuple[DeviceSpec[Message, SourceMassTemperature, Message], Thermometer],
    tmp_path: Path,
) -> None:
    endpoint, _ = backend
    spec, driver = thermometer
    with open_session(connect=[endpoint]) as session:
        c = campaign(session, endpoint, devices_override(spec.name))
        c.prepare(timeout_s=10)
        outcome = c.run(tmp_path / "thermo.mcap")
    assert outcome.status == "completed", outcome.message
    log = read_log(tmp_path / "thermo.mcap")
    assert log.run_start is not None
    assert [d.read_every for d in log.run_start.devices if d.name == spec.name] == [spec.read_every]
    readings = log.readings[spec.name]
    temperature_K = readings["temperature_K"]
    assert temperature_K.dtype == np.float64 and np.all(np.diff(temperature_K) > 0)
    if spec.read_every == "block":
        assert readings["block"].tolist() == [b.index for b in log.blocks] == [0, 1, 2, 3]
    else:
        assert readings["after_shot_id"].tolist() == log.shots["shot_id"].tolist()
        assert readings["block"].tolist() == log.shots["block"].tolist()
    assert driver.readings >= temperature_K.shape[0]  # plus the one published at start
    assert f"readings: {spec.name} {temperature_K.shape[0]}" in log.summary_lines()
    with open_session(connect=[endpoint]) as session:
        device_checks = check_device(session, "sim", spec)
        rig_checks = check_rig(session, "sim", devices=c.plan.rig_devices())
    assert [c.name for c in device_checks if c.passed] == [
        f"{spec.name} served",
        "rig lease followed",
        "liveliness token",
        "invalid message refused",
        "unknown schema_version refused",
        "reading validates",
    ]
    assert [c for c in rig_checks if not c.passed] == []
    assert rig_checks[-1].name == f"{spec.name} reading validates"
    assert "temperature_K" in rig_checks[-1].detail


def test_a_registered_device_nobody_serves_stops_the_run_first(
    backend: tuple[str, BackendProcess],
) -> None:
    endpoint, _ = backend
    spec = register(thermometer_spec("block"))
    try:
        with open_session(connect=[endpoint]) as session:
            c = campaign(session, endpoint, devices_override(spec.name))
            with pytest.raises(NoReplyError, match=f"no node serves {spec.name}$"):
                c.prepare(timeout_s=0.5)
            assert c.sequencer.state == "failed"
    finally:
        unregister(spec.name)


def test_an_installed_device_the_rig_does_not_have_is_not_waited_for(
    backend: tuple[str, BackendProcess], tmp_path: Path
) -> None:
    """A lab's device registered in the process (as its entry point is, on every run) but not
    named by the plan: the simulated rig does not serve it, and the campaign runs as ever."""
    endpoint, _ = backend
    spec = register(thermometer_spec("block"))
    try:
        with open_session(connect=[endpoint]) as session:
            c = campaign(session, endpoint)
            c.prepare(timeout_s=10)
            outcome = c.run(tmp_path / "plain.mcap")
        assert outcome.status == "completed", outcome.message
        log = read_log(tmp_path / "plain.mcap")
        assert log.run_start is not None
        assert [d.name for d in log.run_start.devices] == list(BUILTIN_NAMES)
        assert spec.name not in log.readings
    finally:
        unregister(spec.name)


class TiltSettings(Message):
    """A tilt stage under the tube: the two tilt angles it holds."""

    tilt_x_rad: Finite
    tilt_y_rad: Finite


class TiltLimits(Message):
    """What the stage can reach, each axis."""

    max_tilt_rad: Finite = Field(gt=0)

    def check(self, settings: TiltSettings, /) -> None:
        for axis in ("tilt_x_rad", "tilt_y_rad"):
            if abs(getattr(settings, axis)) > self.max_tilt_rad:
                raise LimitError(f"tilt_stage.{axis}", f"beyond +-{self.max_tilt_rad:g} rad")


TILT = DeviceSpec("tilt_stage", TiltSettings, TiltSettings, TiltLimits, timeout_s=2.0)


class TiltStage(SettingsDriver[TiltSettings]):
    """The stage, holding what it was told (to 1 nrad, as a real encoder would read it)."""

    def __init__(self, spec: DeviceSpec[TiltSettings, TiltSettings, TiltLimits]) -> None:
        self.spec = spec  # type: ignore[misc]
        self.limits = TiltLimits(max_tilt_rad=1e-3)
        self.held = TiltSettings(tilt_x_rad=0.0, tilt_y_rad=0.0)
        self.applied: list[TiltSettings] = []

    def apply(self, settings: TiltSettings) -> TiltSettings:
        self.held = TiltSettings(
            tilt_x_rad=round(settings.tilt_x_rad, 9), tilt_y_rad=round(settings.tilt_y_rad, 9)
        )
        self.applied.append(self.held)
        return self.held

    def read(self) -> TiltSettings:
        return self.held


def test_a_new_settings_device_is_commanded_with_the_plans_settings(
    backend: tuple[str, BackendProcess], tmp_path: Path
) -> None:
    """One registry entry (TILT) plus a driver (TiltStage), named in the plan with its settings:
    checked against its limits before the run, commanded before the first block (once: the
    settings do not change), acknowledged in the log; a setting beyond its limit is refused
    by the plan check, naming the limit, before anything is commanded."""
    endpoint, _ = backend
    spec = register(TILT)
    driver = TiltStage(spec)
    node = DriverNode("sim", "tilt", [driver])
    try:
        with node_in_thread(node, [], [endpoint]):
            settings = "device_settings.tilt_stage={tilt_x_rad = 2.5e-6, tilt_y_rad = -1.25e-6}"
            with open_session(connect=[endpoint]) as session:
                too_far = campaign(
                    session,
                    endpoint,
                    devices_override(spec.name),
                    "device_settings.tilt_stage={tilt_x_rad = 2e-3, tilt_y_rad = 0.0}",
                )
                with pytest.raises(PlanError, match=r"tilt_stage\.tilt_x_rad: beyond"):
                    too_far.prepare(timeout_s=10)
                assert driver.applied == []
                c = campaign(session, endpoint, devices_override(spec.name), settings)
                c.prepare(timeout_s=10)
                outcome = c.run(tmp_path / "tilt.mcap")
            assert outcome.status == "completed", outcome.message
            assert driver.applied == [TiltSettings(tilt_x_rad=2.5e-6, tilt_y_rad=-1.25e-6)]
            log = read_log(tmp_path / "tilt.mcap")
            assert log.run_start is not None
            assert [d.name for d in log.run_start.devices] == [*BUILTIN_NAMES, spec.name]
            assert [i.device for i in log.run_start.instruments][-1] == spec.name
            with open_session(connect=[endpoint]) as session:
                checks = check_rig(session, "sim", devices=c.plan.rig_devices())
            assert [x for x in checks if not x.passed] == []
    finally:
        unregister(spec.name)
