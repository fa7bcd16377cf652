"""`gctl study blind ...`: blind validation of the G budget against the full-physics rig."""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import asdict
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gctl.cli.common import DESIGN_PRESET, UserError, add_json_option, plain, print_json
from gctl.cli.execution import add_executor_options, executor_from_args, progress_bar

if TYPE_CHECKING:
    from gctl.studies.redteam import RedTeam


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "study", help="validation studies of the analysis", description=plain(__doc__)
    )
    ssub = p.add_subparsers(dest="study_cmd", metavar="SUBCOMMAND", required=True)
    b = ssub.add_parser(
        "blind",
        help="N campaigns on engine=full, each with a fresh hidden truth: pulls of G",
        description="Each campaign draws a hidden truth (G within +-500 ppm of CODATA, clouds "
        "and optics within their stated uncertainties, the source mass from a truth seed), runs "
        "gctl campaign run --sim-set engine=full, is analysed from its log alone, and only then "
        "is its sealed truth opened for the pull (G_fit - G_true) / sigma_total "
        "(docs/analysis.md, blind validation). With --red-team, the truths go beyond the "
        "budget's assumptions as each file says (one study per file, the same seeds).",
    )
    b.add_argument(
        "--campaigns", type=int, required=True, metavar="N", help="campaigns, each a fresh truth"
    )
    b.add_argument(
        "--preset",
        default=DESIGN_PRESET,
        help=f"apparatus preset of every campaign (default {DESIGN_PRESET}, the design point; "
        "config1, config2: the paper's apparatus as printed)",
    )
    b.add_argument("--shots", type=int, required=True, metavar="S", help="measurement shots")
    b.add_argument("--seed", type=int, required=True, metavar="X", help="the study's seed")
    b.add_argument("--out", metavar="DIR", help="logs and figures (default blind-PRESET-X)")
    b.add_argument(
        "--red-team",
        action="append",
        default=[],
        metavar="FILE",
        help="red-team file (TOML, docs/redteam/): truths beyond the budget; repeatable, one "
        "study each, in DIR/NAME",
    )
    b.add_argument("--atoms", type=int, default=10_000, help="rig atoms per cloud (10000)")
    b.add_argument(
        "--jacobian-atoms", type=int, default=1000, help="rig atoms of the jitter Jacobian"
    )
    b.add_argument("--analysis-atoms", type=int, default=20_000, help="model atoms of the analysis")
    b.add_argument(
        "--timeout", type=float, default=3600.0, help="seconds allowed per campaign (3600)"
    )
    b.add_argument(
        "--batch",
        action="store_true",
        help="run each campaign in its executor job on the batch path (the full rig in "
        "process, each block's shots at once; the same records as the Zenoh path: "
        "docs/fullsim.md) instead of a gctl campaign run with its own rig over Zenoh",
    )
    add_executor_options(b)
    add_json_option(b)
    b.set_defaults(func=cmd_blind)


def _red_teams(files: list[str]) -> list[RedTeam]:
    from gctl.studies.redteam import load_red_team

    teams = [load_red_team(f) for f in files]
    names = [t.name for t in teams]
    if len(set(names)) != len(names):
        raise UserError(f"--red-team files must have distinct names (got {names})")
    return teams


def _study(args: argparse.Namespace, out: Path, red_team: RedTeam | None) -> dict[str, Any]:
    """One study (a red team's or the budget's own); its results, printed unless --json."""
    from analysis.blind_stats import drawn_part, plot_pulls, pull_stats
    from gctl.studies.blind import STOP_FILE, dominant_terms, plan_study, run_campaign

    if out.exists() and any(out.glob("blind-*.mcap")):
        raise UserError(f"{out}: holds blind-study logs already (logs are never overwritten)")
    specs = plan_study(
        args.campaigns,
        args.preset,
        args.shots,
        args.seed,
        out,
        args.atoms,
        args.jacobian_atoms,
        args.analysis_atoms,
        args.timeout,
        red_team,
    )
    out.mkdir(parents=True, exist_ok=True)
    label = f"red team {red_team.name}" if red_team is not None else "blind campaigns"
    t0 = time.monotonic()
    if args.batch:
        from analysis.model.cache import ModelCache
        from gctl.studies.batch import run_batch_campaign

        models = ModelCache()  # each worker builds the analyst's model once
        jobs = [partial(run_batch_campaign, s, models) for s in specs]
    else:
        jobs = [partial(run_campaign, s) for s in specs]
    with executor_from_args(args) as executor:
        _print_estimate(args, executor.workers)
        try:
            with progress_bar(label) as bar:
                pulls = executor.map(jobs, bar)
        except KeyboardInterrupt:
            print("\ngctl: study blind: stopping the running campaigns...", file=sys.stderr)
            (out / STOP_FILE).touch()  # every running job stops its campaign, and waits
            stopping = True
        else:
            stopping = False
    if stopping:
        sys.exit(_stopped(out))
    wall = time.monotonic() - t0
    st = pull_stats([p.pull for p in pulls])
    title = f"blind study {args.preset}" + (f", red team {red_team.name}" if red_team else "")
    drawn = drawn_part(
        [p.pull for p in pulls],
        [p.undrawn_ppm for p in pulls],
        [p.sigma_total_rel * 1e6 for p in pulls],
    )
    figure = plot_pulls(
        [p.pull for p in pulls],
        f"{title}: {st.n} campaigns of {args.shots} shots, mean {st.mean:+.2f}, std {st.std:.2f}",
        out / "pulls.png",
        drawn.expected_spread,
    )
    dominant = dominant_terms(pulls)
    result = {
        "preset": args.preset,
        "red_team": red_team.name if red_team is not None else None,
        "campaigns": [asdict(p) for p in pulls],
        "stats": asdict(st) | {"passed": st.passed},
        "drawn_part": asdict(drawn) | {"passed": drawn.passed},
        "dominant_terms_ppm": dominant,
        "wall_s": wall,
        "plot": str(figure),
    }
    if not args.json:
        if red_team is not None:
            print(f"== red team {red_team.name}: {red_team.description}")
        for p in pulls:
            print(
                f"campaign {p.index:3d}: G_fit - G_true = {(p.G_fit / p.G_true - 1) * 1e6:+8.1f} "
                f"ppm, sigma {p.sigma_total_rel * 1e6:6.1f} ppm (stat {p.stat_ppm:.1f}, sys "
                f"{p.sys_ppm:.1f}), pull {p.pull:+.2f}  [{p.wall_s:.0f} s]"
            )
        print("\n".join(st.lines()))
        print(drawn.line())
        print("dominant terms (mean ppm): " + ", ".join(f"{n} {v:.1f}" for n, v in dominant))
        print(f"wall time {wall:.0f} s; plot: {figure}")
    return result


def cmd_blind(args: argparse.Namespace) -> int:
    out = Path(args.out or f"blind-{args.preset}-{args.seed}")
    if args.atoms < 12 or args.atoms % 2 or args.jacobian_atoms < 2:
        raise UserError("--atoms must be even and >= 12, --jacobian-atoms >= 2")
    teams = _red_teams(args.red_team)
    if not teams:
        result = _study(args, out, None)
        if args.json:
            print_json(result)
        return 0 if result["stats"]["passed"] else 1
    results = [_study(args, out / t.name, t) for t in teams]
    if args.json:
        print_json({"preset": args.preset, "red_teams": results})
    else:
        for r in results:
            verdict = "pulls pass" if r["stats"]["passed"] else "FLAGGED"
            s = r["stats"]
            print(
                f"red team {r['red_team']}: {verdict} (mean {s['mean']:+.2f}, std "
                f"{s['std']:.2f}, p_t {s['t_p']:.2g}, p_chi2 {s['chi2_p']:.2g})"
            )
    return 0 if all(r["stats"]["passed"] for r in results) else 1


def _print_estimate(args: argparse.Namespace, workers: int) -> None:
    """The study's rough duration, first (gctl.studies.blind.estimate_s), with the load."""
    import os

    from gctl.sequencer.plan import load_plan
    from gctl.studies.blind import estimate_s

    directions = 2 if load_plan(None)[0].measurement.k_reversal else 1  # the study's plan
    seconds = estimate_s(
        args.campaigns, args.shots, args.atoms, args.jacobian_atoms, workers, args.batch, directions
    )
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else 0.0
    busy = (
        f"; the load is {load:.1f} on {os.cpu_count()} CPUs: slower"
        if load > (os.cpu_count() or 1)
        else ""
    )
    print(
        f"study blind: {args.campaigns} campaigns of {args.shots} shots at {args.atoms} atoms "
        f"on {workers} worker(s): about {_duration(seconds)} (a rough model of a quiet 2-vCPU "
        f"machine{busy}; Ctrl-C stops the campaigns, their logs kept)",
        file=sys.stderr,
        flush=True,
    )


def _duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min"


def _stopped(out: Path) -> int:
    """After Ctrl-C: every campaign has ended; which logs there are; exit 130."""
    from gctl.record.logfile import read_log
    from gctl.studies.blind import STOP_FILE

    (out / STOP_FILE).unlink(missing_ok=True)
    status = {}
    for log in sorted(out.glob("blind-*.mcap")):
        stop = read_log(log).run_stop
        status[log.name] = stop.status if stop is not None else "no run-stop record"
    listed = ", ".join(f"{name} {s}" for name, s in status.items()) or "none"
    print(f"gctl: study blind: stopped; logs in {out}: {listed}", file=sys.stderr)
    return 130
