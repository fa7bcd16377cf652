"""Options and output helpers shared by every gctl subcommand."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gctl.config.loader import ConfigError, load_apparatus
from gctl.config.schema import ApparatusConfig
from gctl.errors import UserError

if TYPE_CHECKING:
    from gctl.record.logfile import CampaignLog


PAPER_PRESET = "config1"
DESIGN_PRESET = "config1-design"
PRESETS_HELP = (
    "a shipped preset: {default} (default); config1, config2: the paper's apparatus as printed "
    "(far position removed, Table 1's z0: for the paper's tables); config1-design, "
    "config2-design: the design point (the mass lifted 2 m far, z0 stationary for it; "
    "docs/physics.md)"
)


class HelpFormatter(argparse.HelpFormatter):
    """argparse's, wrapping at spaces only: a path or a preset name (``config1-design``) is
    never broken at its hyphen, nor a long word cut."""

    @staticmethod
    def _wrap(text: str, width: int, indent: str = "") -> list[str]:
        return textwrap.wrap(
            " ".join(text.split()),
            max(width, 11),
            initial_indent=indent,
            subsequent_indent=indent,
            break_on_hyphens=False,
            break_long_words=False,
        )

    def _split_lines(self, text: str, width: int) -> list[str]:
        return self._wrap(text, width)

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        return "\n".join(self._wrap(text, width, indent))


class Parser(argparse.ArgumentParser):
    """gctl's parsers: no abbreviated options (``--shot`` is not taken for ``--shots``), help
    wrapped at spaces only (HelpFormatter), and an unknown argument reported with the usage of
    the subcommand it was given to. Every
    subparser is one too (``add_subparsers`` makes its parsers of the parser's class)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs["allow_abbrev"] = False
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def parse_known_args(  # type: ignore[override]
        self, args: Any = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        parsed, extras = super().parse_known_args(args, namespace)
        if extras:  # here, not at the top, so the error shows this subcommand's usage
            self.error(f"unrecognized arguments: {' '.join(extras)}")
        return parsed, extras


def add_config_options(parser: argparse.ArgumentParser, default: str = PAPER_PRESET) -> None:
    """--preset / --config / --set, the same on every command that needs an apparatus;
    ``default``: the preset without --preset or --config (the measurement commands, campaign
    run, model budget and backend serve, default to the design point)."""
    g = parser.add_argument_group("apparatus config")
    g.add_argument("--preset", help=PRESETS_HELP.format(default=default))
    parser.set_defaults(default_preset=default)
    g.add_argument("--config", metavar="FILE", help="a TOML apparatus config file")
    g.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a field, e.g. --set interferometer.T_s=0.2 (repeatable)",
    )


def plain(text: str | None) -> str | None:
    """A docstring as help text: without the backticks of its code markup."""
    return text.replace("`", "") if text else text


def add_json_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="machine-readable JSON output")


def add_direction_option(parser: argparse._ActionsContainer) -> None:
    """``--one-direction``: a design budget of k_eff up alone (``k_signs(args)``)."""
    parser.add_argument(
        "--one-direction",
        action="store_true",
        help="the budget of one k_eff direction (k up), where the magnetic terms do not cancel "
        "(default: k_eff reversed, both directions weighing the same, as the default plan "
        "measures; docs/budget.md)",
    )


def k_signs(args: argparse.Namespace) -> tuple[int, ...]:
    """The k_eff directions of a design budget: (1,) with ``--one-direction``, else (1, -1)."""
    return (1,) if args.one_direction else (1, -1)


def apparatus_from_args(args: argparse.Namespace) -> ApparatusConfig:
    try:
        preset = args.preset
        if preset is None and args.config is None:
            preset = getattr(args, "default_preset", PAPER_PRESET)
        return load_apparatus(preset, args.config, args.overrides)
    except ConfigError as exc:
        raise UserError(str(exc)) from None


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


def print_json(data: Any) -> None:
    """JSON to stdout (non-finite floats become null)."""
    json.dump(_clean(data), sys.stdout, indent=2, sort_keys=False)
    sys.stdout.write("\n")


def read_campaign_log(path: Path) -> CampaignLog:
    """The log at ``path`` (gctl.record.logfile.read_log); UserError if it is missing or
    unreadable."""
    from gctl.record.logfile import LogError, read_log

    if not path.is_file():
        raise UserError(f"no such log file: {path}" + (" (a directory)" if path.is_dir() else ""))
    try:
        return read_log(path)
    except (OSError, LogError) as exc:
        raise UserError(f"{path}: {exc}") from None


def writable_dir(path: Path, option: str) -> None:
    """UserError unless ``path`` is (or can be made) a writable directory; checked before any
    computation."""
    if path.exists() and not path.is_dir():
        raise UserError(f"{option} {path}: exists and is not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{option} {path}: cannot create it: {exc.strerror}") from None
    if not os.access(path, os.W_OK):
        raise UserError(f"{option} {path}: directory is not writable")


def add_catalog_options(parser: argparse.ArgumentParser, what: str) -> None:
    """--logs / --run: find a running campaign's endpoint in a catalog instead of --connect."""
    parser.add_argument(
        "--logs",
        metavar="DIR",
        default=".",
        help=f"directory of the running campaign's log, for its endpoint and {what} (default: .)",
    )
    parser.add_argument(
        "--run", metavar="RUN", help="which running campaign of --logs (run id or prefix)"
    )


def running_campaign(logs: Path, run: str | None) -> tuple[str, Path]:
    """(endpoint, log path) of the one campaign still running in the catalog of ``logs``
    (gctl.record.catalog); its credentials files sit beside the log (LOG.operator.json5, ...)."""
    from gctl.record import catalog

    if not logs.is_dir():
        raise UserError(f"--logs {logs}: no such directory")
    going = catalog.running(logs)
    if run is not None:
        going = [e for e in going if e.run_id.startswith(run)]
    if not going:
        which = f" matching --run {run}" if run else ""
        raise UserError(f"no campaign running{which} in the catalog of {logs}: give --connect")
    if len(going) > 1:
        ids = ", ".join(e.run_id for e in going)
        raise UserError(f"{len(going)} campaigns running in {logs} ({ids}): choose with --run")
    return going[0].endpoint, logs / going[0].file


def beside(log: Path, role: str) -> str | None:
    """The ``role`` credentials file an embedded run writes beside ``log``, if it is there."""
    creds = log.parent / f"{log.name}.{role}.json5"
    return str(creds) if creds.is_file() else None
