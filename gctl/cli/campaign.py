"""``gctl campaign run``: a campaign end to end (plan -> rig -> MCAP log -> G).

The end-of-run analysis is analysis.campaign (the same as ``gctl analyze LOG``); the progress
bar's running estimate is the same reduction on the blocks so far (gctl.sequencer.estimate).

Without ``--connect`` it starts the simulated instrument as a child process on a free loopback
port and stops it on every exit path. Ctrl-C stops after the shots in flight and closes the log.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from contextlib import ExitStack
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gctl.cli.common import (
    UserError,
    add_config_options,
    add_json_option,
    apparatus_from_args,
    print_json,
)
from gctl.config.loader import ConfigError

if TYPE_CHECKING:
    from analysis.gvalue import AnalysisSettings
    from gctl.config.schema import ApparatusConfig
    from gctl.logfile import CampaignLog
    from gctl.records import Event, RunStart, RunStop
    from gctl.sequencer.plan import CampaignPlan
    from gctl.sequencer.runner import Outcome


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("campaign", help="run measurement campaigns")
    sub = parser.add_subparsers(dest="campaign_command", metavar="ACTION", required=True)
    run = sub.add_parser(
        "run",
        help="run a campaign plan and print G",
        description="Run PLAN (default: the shipped default plan) against a rig. Without "
        "--connect, a simulated instrument is started as a child process.",
    )
    run.add_argument("plan", nargs="?", metavar="PLAN.toml", help="campaign plan (TOML)")
    add_config_options(run)
    run.add_argument("--out", metavar="LOG.mcap", help="log file (default campaign-<time>.mcap)")
    run.add_argument("--connect", metavar="ENDPOINT", help="use a rig already running there")
    run.add_argument(
        "--zenoh-config",
        metavar="FILE.json5",
        help="Zenoh config of the sequencer's session (e.g. usrpwd credentials, access control; "
        "docs/reliability.md); endpoints and scouting stay as gctl sets them",
    )
    run.add_argument("--shots", type=int, metavar="N", help="measurement shots (plan override)")
    run.add_argument("--seed", type=int, metavar="S", help="embedded simulator's noise seed")
    run.add_argument(
        "--plan-set", action="append", default=[], metavar="KEY=VALUE", help="plan override"
    )
    run.add_argument(
        "--truth-set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="embedded simulator only: truth override, e.g. constants.G_m3_kg_s2=6.676e-11",
    )
    run.add_argument(
        "--sim-set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="embedded simulator only: simulator config override",
    )
    run.add_argument(
        "--analysis-atoms",
        type=int,
        metavar="N",
        help="atoms per cloud for the end-of-run analysis model (default: the analysis default)",
    )
    run.add_argument(
        "--resume",
        metavar="LOG.mcap",
        help="continue the campaign of LOG (crashed, stopped or faulted): same plan and config "
        "(from its run-start record); the new log (--out, default LOG-resumed.mcap) starts with "
        "a copy of LOG's records and ends up with every planned shot exactly once",
    )
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_json_option(run)
    run.set_defaults(func=run_campaign)
    show = sub.add_parser("default-plan", help="print the shipped default plan (TOML)")
    show.set_defaults(func=lambda _args: print(_default_plan(), end="") or 0)


def _default_plan() -> str:
    from gctl.sequencer.plan import default_plan_text

    return default_plan_text()


def _serve_args(args: argparse.Namespace, rig: str, endpoint: str, seed: int) -> list[str]:
    out = ["--rig", rig, "--listen", endpoint, "--seed", str(seed)]
    if args.preset:
        out += ["--preset", args.preset]
    if args.config:
        out += ["--config", args.config]
    for flag, values in (("--set", args.overrides), ("--truth-set", args.truth_set)):
        for v in values:
            out += [flag, v]
    for v in args.sim_set:
        out += ["--sim-set", v]
    return out


class _StopOnSigint:
    """First Ctrl-C: set ``stop`` (the run ends after the shots in flight); second: abort."""

    def __init__(self, stop: threading.Event) -> None:
        self.stop = stop
        self._old: Any = None

    def __enter__(self) -> _StopOnSigint:
        self._old = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, _sig: int, _frame: object) -> None:
        if self.stop.is_set():
            raise KeyboardInterrupt
        self.stop.set()
        print("\ngctl: stopping after the shots in flight (Ctrl-C again aborts)", file=sys.stderr)

    def __exit__(self, *_exc: object) -> None:
        signal.signal(signal.SIGINT, self._old)


def _run_start(
    plan: CampaignPlan, plan_text: str, cfg: ApparatusConfig, endpoint: str, embedded: bool
) -> RunStart:
    from gctl import provenance
    from gctl.records import RunStart

    return RunStart(
        campaign=plan.name,
        rig=plan.rig,
        endpoint=endpoint,
        plan_toml=plan_text,
        plan=plan.model_dump(mode="json"),
        apparatus=cfg.model_dump(mode="json"),
        seeds={"backend": plan.backend_seed if embedded else None, "model": plan.model_seed},
        versions=provenance.versions(),
        git_revision=provenance.git_revision(),
        argv=sys.argv,
        started_unix_s=time.time(),
    )


def _resume_source(
    args: argparse.Namespace,
) -> tuple[CampaignLog, CampaignPlan, str, ApparatusConfig, argparse.Namespace, int]:
    """(log, plan, plan text, apparatus, simulator options, backend seed) of a run to resume:
    everything from the log's run-start record (the original command line for the embedded
    simulator's truth), the seed shifted so the resumed shots get fresh noise."""
    from gctl.cli import build_parser
    from gctl.config.schema import ApparatusConfig
    from gctl.logfile import LogError, read_log
    from gctl.sequencer.plan import CampaignPlan

    given = [args.plan, args.shots, args.seed, args.preset, args.config]
    if any(v is not None for v in given) or args.plan_set or args.overrides:
        raise UserError(
            "--resume takes the plan and config from the log: give neither a plan "
            "nor --shots/--seed/--plan-set/--preset/--config/--set"
        )
    path = Path(args.resume)
    if not path.is_file():
        raise UserError(f"no such log file: {path}")
    try:
        log = read_log(path)
    except (OSError, LogError) as exc:
        raise UserError(f"{path}: {exc}") from None
    start = log.run_start
    if start is None:
        raise UserError(f"{path}: no /run/start record, nothing to resume")
    if log.run_stop is not None and log.run_stop.status == "completed":
        raise UserError(f"{path}: the campaign completed; nothing to resume")
    try:
        plan = CampaignPlan.model_validate(start.plan)
        cfg = ApparatusConfig.model_validate(start.apparatus)
        original = build_parser().parse_args(start.argv[1:])
    except (ValueError, SystemExit) as exc:
        raise UserError(f"{path}: its run-start record cannot be reused: {exc}") from None
    original.truth_set += args.truth_set
    original.sim_set += args.sim_set
    n_resumed = sum(e.message.startswith("resumed from ") for e in log.events)
    return log, plan, start.plan_toml, cfg, original, plan.backend_seed + 1 + n_resumed


def _resume_event(log: CampaignLog, copied: int, seed: int) -> Event:
    from gctl.records import Event

    how = f"truncated: {log.truncation_message}" if log.truncated else "finished file"
    return Event(
        kind="info",
        message=f"resumed from {log.path}: {copied} records copied, {log.n_shots} shots "
        f"({how}); backend seed {seed}",
        t_unix_s=time.time(),
    )


def _run_stop(outcome: Outcome) -> RunStop:
    from gctl.records import RunStop

    return RunStop(
        status=outcome.status,
        message=outcome.message,
        n_shots=outcome.n_shots,
        stopped_unix_s=time.time(),
    )


def run_campaign(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from gctl import records
    from gctl.backend_process import BackendError, BackendProcess
    from gctl.logrepair import copy_log
    from gctl.protocol.client import NoReplyError
    from gctl.protocol.transport import check_endpoint, free_tcp_endpoint, open_session
    from gctl.recorder import Recorder
    from gctl.sequencer.plan import SHOT_TIMEOUT_MARGIN_S, load_plan
    from gctl.sequencer.predict import Predictions
    from gctl.sequencer.runner import Outcome, PlanError, Sequencer

    if args.connect and (args.truth_set or args.sim_set or args.seed is not None):
        raise UserError("--truth-set, --sim-set and --seed apply to the embedded simulator only")
    try:
        endpoint = check_endpoint(args.connect) if args.connect else free_tcp_endpoint()
    except ValueError as exc:
        raise UserError(str(exc)) from None
    resumed: CampaignLog | None = None
    if args.resume:
        resumed, plan, plan_text, cfg, sim_args, seed = _resume_source(args)
        out = Path(
            args.out or Path(args.resume).with_name(Path(args.resume).stem + "-resumed.mcap")
        )
        if out.resolve() == Path(args.resume).resolve():
            raise UserError("--out must differ from the log given to --resume")
    else:
        overrides = list(args.plan_set)
        if args.shots is not None:
            overrides.append(f"measurement.total_shots={args.shots}")
        if args.seed is not None:
            overrides.append(f"backend_seed={args.seed}")
        try:
            plan, plan_text = load_plan(args.plan, overrides)
        except ConfigError as exc:
            raise UserError(str(exc)) from None
        cfg = apparatus_from_args(args)
        sim_args, seed = args, plan.backend_seed
        out = Path(args.out or time.strftime("campaign-%Y%m%d-%H%M%S.mcap"))
    if not args.connect:
        # An embedded simulator that stops answering will not come back, and it answers as fast
        # as it can (timing describes a real rig): Zenoh holds every query until its timeout.
        shot_s = plan.shot_timeout_s or SHOT_TIMEOUT_MARGIN_S
        plan = plan.model_copy(update={"resume_timeout_s": 0.0, "shot_timeout_s": shot_s})
    stop = threading.Event()
    with ExitStack() as stack:
        backend = None
        if not args.connect:
            backend = BackendProcess(_serve_args(sim_args, plan.rig, endpoint, seed))
            backend.start()
            stack.callback(backend.stop)
        predictions = Predictions(cfg, plan.model_atoms, plan.model_seed)
        for position in ("close", "far"):  # build the model while the backend warms up
            predictions.delta_nu0_hz(position)
        if backend is not None:
            try:
                backend.wait_ready()
            except BackendError as exc:
                raise UserError(str(exc)) from None
        try:
            session = stack.enter_context(
                open_session(connect=[endpoint], config_file=args.zenoh_config)
            )
        except ValueError as exc:
            raise UserError(str(exc)) from None
        settings = _analysis_settings(args)
        seq = Sequencer(
            session, plan, cfg, predictions, stop, resume_from=resumed, analysis=settings
        )
        try:
            plan_cost = seq.prepare()
        except (PlanError, NoReplyError) as exc:
            raise UserError(str(exc)) from None
        for line in plan_cost.summary_lines():
            print(line, file=sys.stderr)
        bar = tqdm(
            total=plan_cost.n_shots,
            initial=seq.n_shots,
            unit="shot",
            file=sys.stderr,
            disable=args.no_progress,
            dynamic_ncols=True,
        )
        stack.callback(bar.close)

        def progress(n: int, note: str | None) -> None:
            if n:
                bar.update(n)
            if note:
                bar.set_postfix_str(note, refresh=False)

        seq.progress = progress
        with Recorder(out) as rec:
            if resumed is not None:
                copied = copy_log(resumed.path, rec, skip={records.RUN_STOP})
                rec.write(records.EVENTS, _resume_event(resumed, copied, seed))
            else:
                rec.write(
                    records.RUN_START,
                    _run_start(plan, plan_text, cfg, endpoint, backend is not None),
                )
            try:
                with _StopOnSigint(stop):
                    outcome = seq.run(rec)
            except BaseException as exc:  # a second Ctrl-C, or a bug: still close the run
                status = "interrupted" if isinstance(exc, KeyboardInterrupt) else "fault"
                message = f"aborted: {type(exc).__name__}: {exc}"
                rec.write(records.RUN_STOP, _run_stop(Outcome(status, message, seq.n_shots)))
                raise
            rec.write(records.RUN_STOP, _run_stop(outcome))
        bar.close()
    return _report(args, out, outcome, settings)


def _analysis_settings(args: argparse.Namespace) -> AnalysisSettings:
    """End-of-run analysis settings (``--analysis-atoms``), shared by the running estimate."""
    from analysis.gvalue import AnalysisSettings

    atoms = args.analysis_atoms
    if not atoms:
        return AnalysisSettings()
    return AnalysisSettings(model_atoms=atoms, budget_atoms=min(atoms, 4000))


def _report(
    args: argparse.Namespace, out: Path, outcome: Outcome, settings: AnalysisSettings
) -> int:
    """Analyse the log (analysis.campaign), print; the exit status follows the run status."""
    from analysis.campaign import AnalysisError, analyze
    from gctl.cli.analyze import result_json
    from gctl.logfile import read_log

    log = read_log(out)
    result, problem = None, ""
    if outcome.status != "fault":
        try:
            result = analyze(log, "direct", settings)
        except AnalysisError as exc:
            problem = str(exc)
    if args.json:
        print_json(
            {
                "log": str(out),
                "status": outcome.status,
                "message": outcome.message,
                "n_shots": log.n_shots,
                "analysis": result_json(result) if result is not None else None,
                "analysis_problem": problem or None,
            }
        )
    else:
        if result is not None:
            print("\n".join(result.summary_lines()))
        elif problem:
            print(f"no analysis: {problem}")
        print(f"log: {out} ({log.n_shots} shots, {outcome.status})")
    if outcome.status == "fault":
        print(f"gctl: fault: {outcome.message}", file=sys.stderr)
        return 1
    return 130 if outcome.status == "interrupted" else 0
