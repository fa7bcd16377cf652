"""The running G estimate is the end-of-run reduction on the blocks so far: after the last block
it equals analysis.campaign's G on the finished log, per k_eff direction."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest

from analysis.campaign import analyze_log
from analysis.gvalue import AnalysisSettings
from gctl.backend_process import BackendProcess
from gctl.cli.campaign import _run_start, _run_stop
from gctl.config import load_apparatus
from gctl.protocol.transport import open_session
from gctl.recorder import Recorder
from gctl.records import RUN_START, RUN_STOP
from gctl.sequencer.plan import load_plan
from gctl.sequencer.predict import Predictions
from gctl.sequencer.runner import Sequencer

PLAN = [
    "scan.enabled=false",
    "measurement.shots_per_block=48",  # 24 per k_eff direction
    "measurement.total_shots=576",  # 12 blocks = 3 FCCF units
    "measurement.k_reversal=true",
    "model_atoms=200",
]


def test_running_estimate_is_the_end_of_run_g(
    backend: tuple[str, BackendProcess], tmp_path: Path
) -> None:
    endpoint, _ = backend
    cfg = load_apparatus(None, None, [])
    plan, plan_text = load_plan(None, PLAN)
    settings = AnalysisSettings(model_atoms=500, systematics=False)
    shots_at_first_g: list[int] = []
    n_shots = 0

    def progress(n: int, note: str | None) -> None:
        nonlocal n_shots
        n_shots += n
        if note and note.startswith("G/G0=") and not shots_at_first_g:
            shots_at_first_g.append(n_shots)

    out = tmp_path / "live.mcap"
    predictions = Predictions(cfg, plan.model_atoms, plan.model_seed)
    with open_session(connect=[endpoint]) as session:
        seq = Sequencer(
            session, plan, cfg, predictions, threading.Event(), progress, analysis=settings
        )
        seq.prepare()
        with Recorder(out) as rec:
            rec.write(RUN_START, _run_start(plan, plan_text, cfg, endpoint, True))
            outcome = seq.run(rec)
            rec.write(RUN_STOP, _run_stop(outcome))
    assert outcome.status == "completed", outcome.message
    assert shots_at_first_g == [8 * 48]  # shown from the second complete unit on
    live, final = outcome.live_estimate, analyze_log(out, settings=settings).g
    assert live is not None and final is not None
    assert live.per_k.keys() == {1, -1}
    assert live.G_m3_kg_s2 == pytest.approx(final.G_m3_kg_s2, rel=1e-12)
    assert live.stat_rel == pytest.approx(final.stat_rel, rel=1e-9)
    assert live.per_k == pytest.approx(final.per_k, rel=1e-12)
