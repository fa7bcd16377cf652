"""The budget objective (analysis.budget_studies.optimize; model optimize --objective budget)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from analysis.budget.terms import Budget
from analysis.budget_studies.design import design_budget
from analysis.budget_studies.optimize import (
    BudgetOptimum,
    PointError,
    at_point,
    optimize_budget,
    parabola_vertex,
)
from analysis.gvalue import AnalysisSettings
from analysis.model.apparatus import ApparatusModel
from gctl.config import load_apparatus

FAR_DZ_M = (1.0, 2.0, 3.0)  # config1-design's mass spans 0.84 m in z: 1 m clears the close one
SETTINGS = AnalysisSettings(model_atoms=200, budget_atoms=200)


def test_parabola_vertex_is_the_closed_form() -> None:
    """y = 3 (x - 0.7)^2 + 2 through three uneven points: the vertex at 0.7."""
    xs = [0.1, 0.5, 1.3]
    assert parabola_vertex(xs, [3 * (x - 0.7) ** 2 + 2 for x in xs]) == pytest.approx(0.7)


def test_a_point_moves_the_mass_not_the_clouds() -> None:
    """z0 + 10 mm: the clouds' coil-frame start (z0 + the source frame's origin) is kept, the
    gravity signal changes; T is replaced."""
    cfg = load_apparatus("config1-design")
    moved = at_point(cfg, cfg.interferometer.z0_m + 0.01, 0.2)
    coil = [c.interferometer.z0_m + c.coils.source_frame_origin_z_m for c in (cfg, moved)]
    assert coil[1] == pytest.approx(coil[0], abs=1e-12)
    assert moved.interferometer.T_s == 0.2
    a, b = (ApparatusModel(c).gradiometer_source_phase_rad("close") for c in (cfg, moved))
    assert a != pytest.approx(b, rel=1e-3)


@pytest.mark.slow
def test_budget_objective_cli() -> None:
    """Through the real CLI on a 3-point z0 grid at one T: the best point is no worse than the
    start, the grid extended past an edge minimum and refined; without --far-dz-m and
    --delta-t-ms every point has the config's far dz (2 m) and Delta_t (1 ms)."""
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "gctl",
            "model",
            "optimize",
            "--objective",
            "budget",
            "--preset",
            "config2-design",
            "--z0-points",
            "3",
            "--z0-span-mm",
            "10",
            "--T-ms",
            "263",
            "--model-atoms",
            "200",
            "--json",
        ],
        capture_output=True,
        text=True,
        check=True,
        timeout=1200,
    )
    doc = json.loads(out.stdout)
    assert doc["best"]["sys_ppm"] <= doc["start"]["sys_ppm"]
    assert 3 <= len(doc["grid"]) <= 3 + 4 + 1  # the grid, edge steps, the parabola
    assert {(p["far_dz_m"], p["delta_t_s"]) for p in [doc["best"], *doc["grid"]]} == {(2.0, 0.001)}


@pytest.fixture(scope="module")
def far_axis() -> tuple[BudgetOptimum, dict[float, Budget], dict[float, float]]:
    """The optimizer on config1-design at its z0 and T over FAR_DZ_M, and each far dz's design
    budget (and systematic total, ppm) from the config built independently by ``--set``."""
    cfg = load_apparatus("config1-design")
    result = optimize_budget(
        cfg, [0.0], [cfg.interferometer.T_s], SETTINGS, far_dz_values_m=FAR_DZ_M
    )
    budgets, totals = {}, {}
    for dz in FAR_DZ_M:
        g = design_budget(
            load_apparatus("config1-design", overrides=[f"source_mass.positions.far.dz_m={dz}"]),
            SETTINGS,
            k_signs=(1, -1),  # the optimizer's default: k_eff reversed, as the default plan
        )
        assert g.budget is not None
        budgets[dz], totals[dz] = g.budget, g.sys_rel * 1e6
    return result, budgets, totals


def test_the_far_axis_is_the_budget_at_each_far_position(
    far_axis: tuple[BudgetOptimum, dict[float, Budget], dict[float, float]],
) -> None:
    """Each grid point's total is design_budget on the config with that far dz (``--set``)."""
    result, _, totals = far_axis
    assert [p.far_dz_m for p in result.grid] == list(FAR_DZ_M)
    for p in result.grid:
        assert p.sys_ppm == pytest.approx(totals[p.far_dz_m], rel=1e-9)
    assert result.start.far_dz_m == 2.0  # the config's


def test_the_best_point_is_the_grid_minimum(
    far_axis: tuple[BudgetOptimum, dict[float, Budget], dict[float, float]],
) -> None:
    """The best point is the smallest total evaluated (start and grid), at the far dz of the
    smallest independent total: the far axis is searched, not only z0 and T (k_eff reversed,
    the config's 2 m is the best of 1, 2, 3 m at its own stationary z0: 67.9, 65.4, 66.3 ppm)."""
    result, _, totals = far_axis
    assert result.best == min([result.start, *result.grid], key=lambda p: p.sys_ppm)
    assert result.best.sys_ppm == pytest.approx(min(totals.values()), rel=1e-9)
    assert result.best.far_dz_m == min(totals, key=lambda dz: totals[dz])
    assert max(totals.values()) - min(totals.values()) > 1.0  # the far place matters (ppm)


def test_the_far_terms_shrink_as_the_far_mass_goes_farther(
    far_axis: tuple[BudgetOptimum, dict[float, Budget], dict[float, float]],
) -> None:
    """The far terms are the far mass's field slope (stroke, repeatability) or curvature
    (placement across the axis) at the atoms over S0 (analysis.budget.far_position): a field
    falling off with distance, so each shrinks strictly as the lift grows from 1 to 3 m."""
    _, budgets, _ = far_axis
    for name in ("far position: stroke z", "far position: placement x"):
        ppm = [abs(budgets[dz].term(name).contribution_rel) for dz in FAR_DZ_M]
        assert ppm[0] > ppm[1] > ppm[2] > 0, (name, ppm)


def test_a_far_dz_must_clear_the_close_mass_and_the_schema() -> None:
    """config1-design's mass spans 0.84 m in z: a 0.5 m lift overlaps it, 100.5 m is beyond
    the schema's 100 m; config1's far position is removed, so no far dz at all."""
    cfg = load_apparatus("config1-design")
    with pytest.raises(PointError, match="overlaps the close one"):
        at_point(cfg, cfg.interferometer.z0_m, 0.2, far_dz_m=0.5)
    with pytest.raises(PointError, match="less than or equal to 100"):
        at_point(cfg, cfg.interferometer.z0_m, 0.2, far_dz_m=100.5)
    assert (
        at_point(cfg, cfg.interferometer.z0_m, 0.2, far_dz_m=0.9).source_mass.positions.far.dz_m
        == 0.9
    )
    removed = load_apparatus("config1")
    with pytest.raises(PointError, match="far position is removed"):
        at_point(removed, removed.interferometer.z0_m, 0.2, far_dz_m=2.0)


def test_the_launch_is_delta_t() -> None:
    """Delta_t = 5 ms at T = 0.2 s: v0 = g (T + Delta_t); refused when the config gives v0."""
    cfg = load_apparatus("config1-design")
    moved = at_point(cfg, cfg.interferometer.z0_m, 0.2, delta_t_s=0.005)
    assert moved.v0_m_s == pytest.approx(cfg.environment.g_m_s2 * 0.205, rel=1e-15, abs=0)
    fixed = load_apparatus("config1-design", overrides=["interferometer.v0_m_s=2.0"])
    with pytest.raises(PointError, match="v0_m_s"):
        at_point(fixed, fixed.interferometer.z0_m, 0.2, delta_t_s=0.005)


def _refused(args: list[str], named: str) -> None:
    """``gctl model optimize --objective budget ARGS --model-atoms 200`` through the real CLI:
    one line naming ``named`` on stderr, nothing on stdout, exit 2."""
    out = subprocess.run(
        [
            *(sys.executable, "-m", "gctl", "model", "optimize", "--objective", "budget"),
            *args,
            *("--model-atoms", "200"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 2
    assert out.stdout == ""
    lines = out.stderr.splitlines()
    assert len(lines) == 1 and named in lines[0], out.stderr


def test_the_cli_refuses_a_far_dz_on_a_removed_far_position() -> None:
    """--far-dz-m on config1 (far position removed)."""
    _refused(["--preset", "config1", "--far-dz-m", "2.0"], "far position is removed")


def test_the_cli_refuses_a_launch_axis_on_a_given_v0() -> None:
    """--delta-t-ms on a config that gives v0 (interferometer.v0_m_s)."""
    _refused(
        ["--preset", "config1-design", "--set", "interferometer.v0_m_s=2.0", "--delta-t-ms", "5"],
        "v0_m_s",
    )


def test_every_row_with_an_edge_minimum_is_extended(monkeypatch: pytest.MonkeyPatch) -> None:
    """A synthetic budget (z0 offset in mm): at T = 0.2 s an interior minimum of 10 ppm at 0;
    at T = 0.3 s a minimum of 2 ppm at +5 mm, beyond the grid's +-2 mm, whose edge value (11
    ppm) is worse than 10. Extending only the best row never looks beyond T = 0.3 s's edge;
    every row's edge minimum extended finds it (steps to +3, +4, +5, +6 mm), and the
    parabola through +4, +5, +6 mm lands on +5 mm."""
    from analysis.budget_studies import optimize as opt

    cfg = load_apparatus("config1-design")
    z0 = cfg.interferometer.z0_m

    def fake(
        c: object,
        z0_m: float,
        T_s: float,
        s: object,
        far: object = None,
        dt: object = None,
        k_signs: object = (1, -1),
    ) -> opt.BudgetPoint:
        dz_mm = (z0_m - z0) * 1e3
        ppm = 10.0 + dz_mm**2 if T_s == 0.2 else 2.0 + (dz_mm - 5.0) ** 2
        return opt.BudgetPoint(z0_m, T_s, 2.0, 0.001, ppm, ())

    monkeypatch.setattr(opt, "evaluate", fake)
    result = opt.optimize_budget(cfg, [-0.002, 0.0, 0.002], [0.2, 0.3], SETTINGS)
    assert result.best.T_s == 0.3
    assert (result.best.z0_m - z0) * 1e3 == pytest.approx(5.0, abs=1e-9)
    assert result.best.sys_ppm == pytest.approx(2.0, abs=1e-9)
