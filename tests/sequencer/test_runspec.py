"""A run's specification, new and resumed, with the Campaign in process behind stand-in ports:
the run id is kept, the resumption counted in the run-start record (not in a message's text),
the embedded simulator's noise fresh at every resumption (the first run's seed plus the count),
and a log of RunStart version 4, resumed before, still counted."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest
from standins import FixedPredictor, RecordingLive, StandInRig

from gctl.config import load_apparatus
from gctl.errors import UserError
from gctl.record import records
from gctl.record.logfile import read_log
from gctl.record.recorder import Recorder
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
    "measurement.total_shots=160",
    "backend_seed=40",
]
PREDICTED = {"close": -17e6, "far": 53e6}


class SimulatedRig(ExternalRig):
    """A stand-in for the embedded simulator's backend record (its noise seed is the spec's)."""

    def __init__(self, spec: RunSpec) -> None:
        super().__init__("tcp/127.0.0.1:1")
        object.__setattr__(self, "seed", spec.noise_seed)

    @property
    def info(self) -> records.BackendInfo:
        return records.BackendInfo(
            kind="embedded-simulator", endpoint=self.endpoint, noise_seed=self.seed
        )


def run(spec: RunSpec, out: Path, stop_after: int | None = None) -> None:
    """Run ``spec`` on a stand-in rig into ``out``; ``stop_after``: stop after so many shots."""
    stop = threading.Event()
    campaign = Campaign.from_spec(
        spec, StandInRig(), Ports(FixedPredictor(PREDICTED), RecordingLive(PREDICTED)),
        SimulatedRig(spec), stop,
    )  # fmt: skip
    if stop_after is not None:

        def progress(_n: int, _note: str | None) -> None:
            if campaign.sequencer.n_shots >= stop_after:
                stop.set()

        campaign.sequencer.progress = progress
    campaign.prepare()
    campaign.run(out)


def test_a_resumption_keeps_the_run_and_counts_itself(tmp_path: Path) -> None:
    plan, text = load_plan(None, PLAN)
    first = RunSpec.new(plan, load_apparatus(None), plan_text=text, run_id="run-7")
    assert first.noise_seed == 40 and first.resumed is None and first.embedded
    run(first, tmp_path / "a.mcap", stop_after=30)
    log = read_log(tmp_path / "a.mcap")
    assert log.run_stop is not None and log.run_stop.status == "interrupted"
    again = RunSpec.resume(log)
    assert (again.run_id, again.noise_seed, again.plan) == ("run-7", 41, first.plan)
    assert again.resumed is not None and again.resumed.count == 1
    assert again.resumed.shots_copied == log.n_shots
    run(again, tmp_path / "b.mcap", stop_after=80)
    b = read_log(tmp_path / "b.mcap")
    assert b.run_start is not None and b.run_start.resumed == again.resumed
    assert b.run_start.backend.noise_seed == 41 and b.run_start.run_id == "run-7"
    assert b.run_start.resumed.first_started_unix_s == pytest.approx(
        log.run_start.started_unix_s if log.run_start else 0.0, abs=0, rel=1e-15
    )
    third = RunSpec.resume(b)
    assert third.resumed is not None and third.resumed.count == 2 and third.noise_seed == 42
    run(third, tmp_path / "c.mcap")
    c = read_log(tmp_path / "c.mcap")
    assert c.run_stop is not None and c.run_stop.status == "completed"
    ids = c.shots["shot_id"].tolist()
    assert len(set(ids)) == len(ids) == 2 * 3 * 12 + 160  # every planned shot once
    with pytest.raises(UserError, match="the campaign completed; nothing to resume"):
        RunSpec.resume(c)


def test_a_version_4_log_resumed_before_is_counted(tmp_path: Path) -> None:
    """RunStart 4 copied the first run's record into a resumed log and said so in events only:
    resuming such a log (resumed twice) is its third resumption, noise seed first + 3."""
    plan, text = load_plan(None, PLAN)
    start = json.loads(
        records.RunStart(
            run_id="old",
            campaign=plan.name,
            rig=plan.rig,
            backend=records.BackendInfo(
                kind="embedded-simulator", endpoint="tcp/127.0.0.1:1", noise_seed=40
            ),
            plan_toml=text,
            plan=plan.model_dump(mode="json"),
            apparatus=load_apparatus(None).model_dump(mode="json"),
            seeds={"backend": 40, "model": 0},
            versions={},
            git_revision=None,
            started_unix_s=5.0,
        ).model_dump_json()
    )
    del start["resumed"]
    start["schema_version"] = 4
    path = tmp_path / "v4.mcap"
    with Recorder(path) as rec:
        rec.write_json(records.RUN_START, records.RunStart, json.dumps(start).encode())
        for n in (1, 2):
            message = f"resumed from old-{n}.mcap: 3 records copied, 0 shots (finished file)"
            rec.write(records.EVENTS, records.Event(kind="info", message=message, t_unix_s=6.0))
    spec = RunSpec.resume(read_log(path))
    assert spec.resumed is not None and spec.resumed.count == 3
    assert spec.noise_seed == 43 and spec.resumed.first_started_unix_s == 5.0


def test_a_resumed_run_stays_on_its_kind_of_rig(tmp_path: Path) -> None:
    plan, text = load_plan(None, PLAN)
    external = RunSpec.new(plan, load_apparatus(None), plan_text=text, embedded=False)
    assert external.noise_seed is None and external.plan == plan  # its timeouts as planned
    out = tmp_path / "ext.mcap"
    campaign = Campaign.from_spec(
        external, StandInRig(), Ports(FixedPredictor(PREDICTED), RecordingLive(PREDICTED)),
        ExternalRig("tcp/127.0.0.1:1"), threading.Event(),
    )  # fmt: skip
    campaign.stop.set()  # stopped at once: an unfinished log
    campaign.prepare()
    campaign.run(out)
    spec = RunSpec.resume(read_log(out))
    assert not spec.embedded and spec.noise_seed is None
    with pytest.raises(UserError, match="resume it with --connect"):
        spec.check_rig(None)
    spec.check_rig("tcp/127.0.0.1:1")
    with pytest.raises(UserError, match="--out must differ from the log given to --resume"):
        spec.check_log(out)
