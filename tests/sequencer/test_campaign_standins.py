"""The Campaign object and the sequencer in process, behind stand-in ports: what is
commanded, what is logged (every planned shot once, the run-start and run-stop records), and
how a failed scan fit, a shot that does not echo its settings and an existing log end."""

from __future__ import annotations

from pathlib import Path

import pytest
from standins import FixedPredictor, RecordingLive, StandInRig

from gctl.config import load_apparatus
from gctl.errors import UserError
from gctl.protocol.messages import ShotResult
from gctl.record.logfile import read_log
from gctl.sequencer.campaign import Campaign
from gctl.sequencer.plan import load_plan
from gctl.sequencer.ports import Ports
from gctl.sequencer.runspec import ExternalRig, RunSpec

PLAN = [
    "rig=standin",
    "scan.offsets_hz=[-1e6, 0.0, 1e6]",
    "scan.shots_per_point=12",
    "measurement.shots_per_block=20",
    "measurement.k_reversal=false",  # one k_eff direction (the default plan reverses it)
    "measurement.total_shots=160",  # 8 blocks: FCCF FCCF
]
PREDICTED = {"close": -17e6, "far": 53e6}
FITTED = {"close": -16.9e6, "far": 53.1e6}


def campaign(rig: StandInRig, live: RecordingLive, plan_overrides: list[str] = ()) -> Campaign:
    plan, text = load_plan(None, [*PLAN, *plan_overrides])
    spec = RunSpec.new(plan, load_apparatus(None), plan_text=text, embedded=False, run_id="run-1")
    ports = Ports(FixedPredictor(PREDICTED), live)
    return Campaign.from_spec(spec, rig, ports, ExternalRig("tcp/127.0.0.1:1"))


def test_scans_then_measurement_at_the_fitted_detunings(tmp_path: Path) -> None:
    rig, live = StandInRig(), RecordingLive(FITTED)
    c = campaign(rig, live)
    assert c.prepare().n_shots == 2 * 3 * 12 + 160
    assert live.warmed
    outcome = c.run(tmp_path / "run.mcap")
    assert outcome.status == "completed", outcome.message
    for position in ("close", "far"):
        scan = [PREDICTED[position] + off for off in (-1e6, 0.0, 1e6)]
        measured = rig.detunings(position)
        assert measured[:3] == pytest.approx(scan)
        assert measured[3:] == pytest.approx([FITTED[position]] * (len(measured) - 3))
    assert [p for _, p, _ in live.scan_points] == ["close"] * 3 + ["far"] * 3
    letters = {"close": "C", "far": "F"}
    assert "".join(letters[p] for _, p, _ in live.blocks) == "FCCFFCCF"
    assert [n for _, _, n in live.blocks] == [20] * 8
    log = read_log(tmp_path / "run.mcap")
    assert log.run_start is not None and log.run_start.run_id == "run-1"
    assert log.run_start.backend.kind == "external"
    assert log.run_stop is not None and log.run_stop.status == "completed"
    assert log.n_shots == 232 == len(set(log.shots["shot_id"].tolist()))
    assert [s.delta_nu0_hz for s in log.scans] == [FITTED["close"], FITTED["far"]]


def test_a_failed_scan_fit_faults_before_the_measurement(tmp_path: Path) -> None:
    rig, live = StandInRig(), RecordingLive(FITTED, fail_scan=True)
    c = campaign(rig, live)
    c.prepare()
    outcome = c.run(tmp_path / "run.mcap")
    assert outcome.status == "fault" and "stand-in refuses" in outcome.message
    assert live.blocks == []
    log = read_log(tmp_path / "run.mcap")
    assert log.run_stop is not None and log.run_stop.status == "fault"
    assert log.n_shots == 3 * 12  # the close scan only


def test_shots_that_keep_reporting_other_settings_fault(tmp_path: Path) -> None:
    def far_always(shot: ShotResult) -> ShotResult:
        return shot.model_copy(update={"mass_position": "far"})

    c = campaign(StandInRig(far_always), RecordingLive(FITTED))
    c.prepare()
    outcome = c.run(tmp_path / "run.mcap")
    assert outcome.status == "fault"
    assert "mass_position 'far' but source_mass.position 'close'" in outcome.message
    assert "the rig does not keep the commanded settings" in outcome.message


def test_a_tampered_stretch_is_rejected_and_the_run_completes_verified(tmp_path: Path) -> None:
    """Someone switches the pulse off for 5 shots: they are rejected, the run pauses, every
    setting is commanded again, and the block is completed with verified shots only."""
    rig = StandInRig()
    tampered = set(range(85, 90))  # inside the first measurement block (triggers 73-92)

    def pulse_off(shot: ShotResult) -> ShotResult:
        if len(rig.triggers) in tampered:
            return shot.model_copy(update={"pulse_enabled": False})
        return shot

    rig.tamper = pulse_off
    c = campaign(rig, RecordingLive(FITTED))
    c.prepare()
    outcome = c.run(tmp_path / "run.mcap")
    assert outcome.status == "completed", outcome.message
    log = read_log(tmp_path / "run.mcap")
    assert log.n_shots == 232 and bool(log.shots["pulse_enabled"].all())
    assert len(log.rejected) == len(tampered)  # all in flight together, then one pause
    assert all("pulse_enabled False but coils.pulse_enabled True" in r.reason for r in log.rejected)
    assert [e.kind for e in log.events].count("pause") == 1
    assert [n for _, _, n in c.sequencer.live.blocks] == [20] * 8  # type: ignore[attr-defined]


def test_an_existing_log_is_never_overwritten(tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    out.write_bytes(b"an earlier campaign")
    c = campaign(StandInRig(), RecordingLive(FITTED))
    c.prepare()
    with pytest.raises(UserError, match="never overwritten"):
        c.run(out)
    assert out.read_bytes() == b"an earlier campaign"


def test_a_blinded_campaign_needs_a_blinded_live_analysis(tmp_path: Path) -> None:
    """The run-start record's blinding and the live analysis's agree (else its running G
    would be shown unmarked), and the blinding is logged as given."""
    from nacl.public import PrivateKey

    from gctl.record.blind_seal import blind

    blinded = blind(load_apparatus(None), PrivateKey.generate().public_key, "run-1")
    plan, _text = load_plan(None, PLAN)

    def make(live: RecordingLive) -> Campaign:
        ports = Ports(FixedPredictor(PREDICTED), live)
        spec = RunSpec(plan, blinded.cfg, "run-1", "external", blinding=blinded.record)
        return Campaign.from_spec(spec, StandInRig(), ports, ExternalRig("tcp/127.0.0.1:1"))

    with pytest.raises(ValueError, match="the campaign is blinded, its live analysis is not"):
        make(RecordingLive(FITTED))
    c = make(RecordingLive(FITTED, blinded=True))
    c.prepare()
    assert c.run(tmp_path / "run.mcap").status == "completed"
    start = read_log(tmp_path / "run.mcap").run_start
    assert start is not None and start.blinding == blinded.record
    assert start.apparatus == blinded.cfg.model_dump(mode="json")
