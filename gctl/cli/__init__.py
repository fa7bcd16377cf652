"""The ``gctl`` command line: one entry point, one module per subcommand group."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from gctl.cli.common import UserError

# Subcommand groups, each a module of gctl.cli with ``register(subparsers)``.
GROUPS = ("model", "campaign", "analyze", "backend", "log", "ellipse", "driver", "router")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gctl",
        description="Experiment control and analysis for measuring G by atom interferometry.",
    )
    sub = parser.add_subparsers(dest="group", metavar="COMMAND", required=True)
    for name in GROUPS:
        try:
            module = importlib.import_module(f"gctl.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"gctl.cli.{name}":
                raise
            continue
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"gctl: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("gctl: interrupted", file=sys.stderr)
        return 130
