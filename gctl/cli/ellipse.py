"""`gctl ellipse ...`: the ellipse-fit estimators of the differential phase.

`gctl ellipse bias` simulates seeded gradiometer ellipses over a grid of true phases and noise
levels (sigma / B on each output), fits them with each method and reports the bias and spread of
the fitted phase next to the Cramer-Rao expectation. It writes ellipse_bias.csv, ellipse_bias.md
and ellipse_bias.png into --out. See docs/ellipse.md.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import asdict
from pathlib import Path

from gctl.cli.common import UserError, add_json_option, print_json

FILE_STEM = "ellipse_bias"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "ellipse",
        help="ellipse-fit estimators of the differential phase",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    esub = p.add_subparsers(dest="ellipse_cmd", metavar="SUBCOMMAND", required=True)
    bias = esub.add_parser(
        "bias",
        help="bias and spread of each estimator vs true phase and noise",
        description="Bias characterization of the ellipse estimators (docs/ellipse.md).",
    )
    bias.add_argument(
        "--methods",
        default="direct,geometric,bayesian",
        help="comma-separated estimators (default: all three)",
    )
    bias.add_argument("--trials", type=int, default=100, help="data sets per grid point")
    bias.add_argument("--points", type=int, default=360, help="shots per data set")
    bias.add_argument("--seed", type=int, default=0, help="seed of the SeedSequence")
    bias.add_argument(
        "--phases",
        metavar="RAD,...",
        help="true phases in (0, pi), rad (default: 10 from 0.05 to pi - 0.05)",
    )
    bias.add_argument(
        "--noise",
        metavar="REL,...",
        help="noise sigma / B on each output (default: 0.005,0.01,0.03,0.05)",
    )
    bias.add_argument(
        "--out",
        type=Path,
        default=Path(FILE_STEM),
        help="directory for the CSV, Markdown and PNG (default: ./ellipse_bias)",
    )
    add_json_option(bias)
    bias.set_defaults(func=cmd_bias)


def _floats(text: str | None, option: str) -> list[float] | None:
    if text is None:
        return None
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise UserError(f"{option} takes comma-separated numbers, got {text!r}") from None


def cmd_bias(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from analysis import ellipse_bias as eb
    from analysis.ellipse import METHODS

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = sorted(set(methods) - set(METHODS))
    if unknown or not methods:
        raise UserError(f"--methods: unknown {unknown}; choose from {', '.join(METHODS)}")
    phases = _floats(args.phases, "--phases") or list(eb.DEFAULT_PHASES_RAD)
    noise = _floats(args.noise, "--noise") or list(eb.DEFAULT_NOISE_REL)
    if args.trials < 2 or args.points < 6:
        raise UserError("--trials must be >= 2 and --points >= 6")
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create --out {args.out}: {exc}") from None
    total = len(methods) * len(phases) * len(noise) * args.trials
    with tqdm(total=total, desc="ellipse bias", unit="fit", file=sys.stderr) as bar:
        try:
            rows = eb.run_bias_study(
                methods, phases, noise, args.trials, args.points, args.seed, progress=bar.update
            )
        except ValueError as exc:
            raise UserError(str(exc)) from None
    files = {kind: args.out / f"{FILE_STEM}.{kind}" for kind in ("csv", "md", "png")}
    eb.write_csv(rows, files["csv"])
    files["md"].write_text(eb.markdown_table(rows))
    eb.plot_bias(rows, files["png"])
    if args.json:
        print_json(
            {
                "n_points": args.points,
                "n_trials": args.trials,
                "seed": args.seed,
                "rows": [asdict(r) for r in rows],
                "files": {kind: str(path) for kind, path in files.items()},
            }
        )
    else:
        print(eb.markdown_table(rows), end="")
        print(f"wrote {', '.join(str(p) for p in files.values())}")
    return 0
