"""`gctl model requirements`: the tolerances that bring a design budget to a target total.

Registered by gctl.cli.model (``register(msub)``); heavy imports happen inside the command.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gctl.cli.common import (
    UserError,
    add_config_options,
    add_direction_option,
    add_json_option,
    apparatus_from_args,
    k_signs,
    print_json,
    writable_dir,
)

TOP = 20


def register(msub: argparse._SubParsersAction) -> None:
    req = msub.add_parser(
        "requirements",
        help="allocate the tolerances that reach a target G total at the design point",
        description="The design budget (gctl model budget), then for each term the stated "
        "sigma, the sigma needed for --target-ppm (equal allocation among the terms above the "
        "allowance, iterated), the factor, and whether today's metrology reaches it "
        "(analysis/budget/requirements.py, docs/budget-correlations.md).",
    )
    add_config_options(req)
    add_json_option(req)
    req.add_argument("--target-ppm", type=float, default=10.0, help="systematic total (10)")
    req.add_argument("--model-atoms", type=int, default=4000, help="atoms per cloud (default 4000)")
    req.add_argument("--top", type=int, default=TOP, help=f"terms printed (default {TOP})")
    req.add_argument("--plots", metavar="DIR", help="write requirements.png into DIR")
    add_direction_option(req)
    req.set_defaults(func=cmd_requirements)


def cmd_requirements(args: argparse.Namespace) -> int:
    from analysis.budget.requirements import allocate
    from analysis.budget_studies.design import design_budget
    from analysis.gvalue import AnalysisSettings

    cfg = apparatus_from_args(args)
    if not args.target_ppm > 0 or args.model_atoms < 100 or args.top < 1:
        raise UserError("--target-ppm must be > 0, --model-atoms >= 100 and --top >= 1")
    out = Path(args.plots) if args.plots else None
    if out is not None:
        writable_dir(out, "--plots")
    atoms = args.model_atoms - args.model_atoms % 2
    settings = AnalysisSettings(model_atoms=atoms, budget_atoms=min(atoms, 4000))
    g = design_budget(cfg, settings, k_signs=k_signs(args))
    if g.budget is None:
        raise UserError("the design budget has no terms (systematics off)")
    alloc = allocate(g.budget, args.target_ppm * 1e-6)
    written = []
    if out is not None:
        from analysis.plots_requirements import plot_requirements

        written.append(str(plot_requirements(alloc, out / "requirements.png", args.top)))
    if args.json:
        print_json(
            {
                "preset": cfg.name,
                "z0_m": cfg.interferometer.z0_m,
                "k_signs": list(k_signs(args)),
                **alloc.as_json(),
                "plots": written,
            }
        )
        return 0
    print(
        f"requirements of {cfg.name} for {args.target_ppm:g} ppm "
        f"({'one k_eff direction' if args.one_direction else 'k_eff reversed'}): stated total "
        f"{alloc.stated_rel * 1e6:.2f} ppm, allowance {alloc.allowance_rel * 1e6:.2f} ppm a "
        f"term, allocated total {alloc.allocated_rel * 1e6:.2f} ppm, every term at today's "
        f"metrology {alloc.floor_rel * 1e6:.2f} ppm"
    )
    print(
        f"  {'term':42s} {'stated':>10s} {'needed':>10s} {'unit':5s} {'factor':>7s} "
        f"{'today':>9s}  status"
    )
    for r in alloc.requirements[: args.top]:
        cap = "" if r.capability is None else f"{r.capability.sigma:9.2g}"
        print(
            f"  {r.term.name[:42]:42s} {r.term.sigma:10.3g} {r.needed_sigma:10.3g} "
            f"{r.term.unit:5s} {r.factor:7.2f} {cap:>9s}  {r.status}"
        )
    print(f"  target reachable with today's metrology: {'yes' if alloc.feasible else 'no'}")
    for r in alloc.requirements[: args.top]:
        if r.capability is not None and r.factor > 1:
            print(f"    {r.term.name}: today {r.capability.source}")
    if written:
        print("plots: " + ", ".join(written))
    return 0
