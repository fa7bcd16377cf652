"""`gctl model optimize --objective budget`: the (z0, T, far dz, Delta_t) that minimises the
design budget's systematic total (analysis/budget_studies/optimize.py). Registered by
gctl.cli.model_studies."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from gctl.cli.common import (
    UserError,
    add_direction_option,
    apparatus_from_args,
    k_signs,
    print_json,
)
from gctl.cli.execution import progress_bar

if TYPE_CHECKING:
    from analysis.budget_studies.optimize import BudgetPoint


def add_options(opt: argparse.ArgumentParser) -> None:
    g = opt.add_argument_group("--objective budget")
    g.add_argument(
        "--z0-span-mm", type=float, default=20.0, help="z0 grid: +-span about the config's (20)"
    )
    g.add_argument("--z0-points", type=int, default=5, help="z0 grid points (odd, default 5)")
    g.add_argument(
        "--T-ms",
        type=float,
        action="append",
        default=None,
        help="a T of the grid, ms (repeat; default the config's T and +-10 ms)",
    )
    g.add_argument(
        "--far-dz-m",
        type=float,
        action="append",
        default=None,
        help="a far position of the grid: the whole mass's lift, m (repeat: --far-dz-m 1 "
        "--far-dz-m 3; default the config's source_mass.positions.far.dz_m; refused when the far "
        "position is removed or the far mass would overlap the close one)",
    )
    g.add_argument(
        "--delta-t-ms",
        type=float,
        action="append",
        default=None,
        help="a launch of the grid: Delta_t, apogee minus pi-pulse time, ms, v0 = g (T + "
        "Delta_t) (repeat, -100..100; default the config's interferometer.delta_t_s; refused "
        "when the config gives v0_m_s)",
    )
    g.add_argument("--model-atoms", type=int, default=2000, help="atoms per cloud (2000)")
    add_direction_option(g)


def cmd_budget_objective(args: argparse.Namespace) -> int:
    from analysis.budget_studies.optimize import PointError, optimize_budget
    from analysis.gvalue import AnalysisSettings

    cfg = apparatus_from_args(args)
    n = args.z0_points
    if n < 3 or n % 2 == 0 or not args.z0_span_mm > 0 or args.model_atoms < 100:
        raise UserError("--z0-points must be odd and >= 3, --z0-span-mm > 0, --model-atoms >= 100")
    span = args.z0_span_mm * 1e-3
    offsets = [span * (2 * k / (n - 1) - 1) for k in range(n)]
    T0 = cfg.interferometer.T_s
    Ts = [t * 1e-3 for t in args.T_ms] if args.T_ms else [T0 - 0.01, T0, T0 + 0.01]
    if any(not 0.01 < t < 2.0 for t in Ts):
        raise UserError("--T-ms must be within 10..2000 ms")
    atoms = args.model_atoms - args.model_atoms % 2
    settings = AnalysisSettings(model_atoms=atoms, budget_atoms=min(atoms, 4000))
    fars = args.far_dz_m
    dts = None if args.delta_t_ms is None else [t * 1e-3 for t in args.delta_t_ms]
    total = 2 + len(offsets) * len(Ts) * len(fars or [0]) * len(dts or [0])
    done = 0
    with progress_bar("budgets") as update:

        def tick() -> None:
            nonlocal done
            done += 1
            update(done, max(total, done + 1))

        try:
            result = optimize_budget(cfg, offsets, Ts, settings, tick, fars, dts, k_signs(args))
        except PointError as exc:
            raise UserError(f"--objective budget: {exc}") from None
        update(done, done)
    if args.json:
        directions = {"k_signs": list(k_signs(args))}
        print_json({"preset": cfg.name, "objective": "budget", **directions, **result.as_json()})
        return 0
    s, b = result.start, result.best
    measured = "one k_eff direction" if args.one_direction else "k_eff reversed"
    print(f"budget objective of {cfg.name} ({measured}; systematic total, ppm of G):")
    print(f"  start: {_where(s)}: {s.sys_ppm:.2f} ppm")
    print(f"  best:  {_where(b)}: {b.sys_ppm:.2f} ppm")
    print("  largest terms at the best point: " + ", ".join(f"{n} {p:.1f}" for n, p in b.top))
    for p in result.grid:
        print(f"    {_where(p)}  {p.sys_ppm:9.2f} ppm")
    return 0


def _where(p: BudgetPoint) -> str:
    """z0, T, the far dz (or "removed") and Delta_t (or "v0 given") of a point."""
    far = "removed" if p.far_dz_m is None else f"{p.far_dz_m:5.2f} m"
    dt = "v0 given" if p.delta_t_s is None else f"{p.delta_t_s * 1e3:+5.1f} ms"
    return f"z0 {p.z0_m * 1e3:8.2f} mm  T {p.T_s * 1e3:6.1f} ms  far dz {far}  Delta_t {dt}"
