"""The operating point that minimises the design budget's systematic total (``gctl model
optimize --objective budget``): a grid over z0, T, the launch and the far position, refined in
z0 by the parabola through the best grid point and its neighbours.

A point (z0, T, Delta_t, far dz) is the config with ``interferometer.z0_m``, ``T_s`` and
``delta_t_s`` and ``source_mass.positions.far.dz_m`` replaced, and the source mass moved, not
the clouds: the source-mass frame's origin in the coil frame shifts by -dz0
(``coils.source_frame_origin_z_m``, as the design presets do), so the clouds keep their place
in the coils.

The launch variable is Delta_t, the apogee time minus the pi-pulse time: the launch is
v0 = g (T + Delta_t) (``ApparatusConfig.v0_m_s``), so Delta_t is the launch velocity's offset
g Delta_t from the symmetric launch g T, and it moves the apogee (at t = T + Delta_t, height
v0^2 / 2g above the start) relative to the pulses; a grid in v0 itself would mix T's change of
the trajectory with the launch's. A config that gives ``v0_m_s`` fixes the launch: Delta_t does
not enter, and a Delta_t axis is refused.

The far dz is the whole mass's lift at the far position (the presets' far place moves only along
the tube, which passes through the mass). It is refused when the far position is removed, when
it is outside the schema's range (``MassPosition.dz_m``), or when the far mass's vertical extent
would overlap the close mass's (the tube passes through both, so an overlap in z is an overlap).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError

from analysis.budget_studies.design import design_budget
from analysis.gvalue import AnalysisSettings
from analysis.model.apparatus import cylinders_at
from gctl.config.schema import ApparatusConfig, Interferometer, MassPosition

MAX_EXTEND = 4  # grid steps added beyond an edge minimum


class PointError(ValueError):
    """A far dz or Delta_t the config cannot take (one line, for the CLI)."""


def _first_error(exc: ValidationError) -> str:
    first = exc.errors()[0]
    return f"{'.'.join(str(k) for k in first['loc'])}: {first['msg']}"


def far_at(cfg: ApparatusConfig, far_dz_m: float) -> MassPosition:
    """The config's far position lifted to ``far_dz_m`` (m); PointError if the far position is
    removed, the dz is outside the schema's range, or the far mass's z extent (its cylinders'
    lowest bottom to highest top) overlaps the close mass's."""
    sm = cfg.source_mass
    if sm.positions.far.removed:
        raise PointError(
            "the far position is removed (source_mass.positions.far.removed = true): "
            "no far dz to vary"
        )
    try:
        far = MassPosition.model_validate({**sm.positions.far.model_dump(), "dz_m": far_dz_m})
    except ValidationError as exc:
        raise PointError(f"far dz {far_dz_m:g} m: {_first_error(exc)}") from None
    (c_lo, c_hi), (f_lo, f_hi) = (
        (float((c.z_m - c.height_m / 2).min()), float((c.z_m + c.height_m / 2).max()))
        for c in (cylinders_at(sm, sm.positions.close), cylinders_at(sm, far))
    )
    if f_lo < c_hi and c_lo < f_hi:
        raise PointError(
            f"far dz {far_dz_m:g} m: the far mass (z {f_lo:.3f}..{f_hi:.3f} m) overlaps the "
            f"close one (z {c_lo:.3f}..{c_hi:.3f} m)"
        )
    return far


def launch_at(cfg: ApparatusConfig, delta_t_s: float) -> Interferometer:
    """The config's interferometer with Delta_t = ``delta_t_s``; PointError if the config gives
    v0 (Delta_t then does not set the launch) or Delta_t is outside the schema's range."""
    i = cfg.interferometer
    if i.v0_m_s is not None:
        raise PointError(
            f"the config gives interferometer.v0_m_s = {i.v0_m_s:g} m/s: Delta_t does not set "
            "the launch"
        )
    try:
        return Interferometer.model_validate({**i.model_dump(), "delta_t_s": delta_t_s})
    except ValidationError as exc:
        raise PointError(f"Delta_t {delta_t_s * 1e3:g} ms: {_first_error(exc)}") from None


def at_point(
    cfg: ApparatusConfig,
    z0_m: float,
    T_s: float,
    far_dz_m: float | None = None,
    delta_t_s: float | None = None,
) -> ApparatusConfig:
    """``cfg`` at (z0, T, far dz, Delta_t), the source mass moved (see the module docstring);
    a far dz or Delta_t of None keeps the config's."""
    dz = z0_m - cfg.interferometer.z0_m
    inter = cfg.interferometer if delta_t_s is None else launch_at(cfg, delta_t_s)
    inter = inter.model_copy(update={"z0_m": z0_m, "T_s": T_s})
    coils = cfg.coils.model_copy(
        update={"source_frame_origin_z_m": cfg.coils.source_frame_origin_z_m - dz}
    )
    update: dict[str, Any] = {"interferometer": inter, "coils": coils}
    if far_dz_m is not None:
        sm = cfg.source_mass
        positions = sm.positions.model_copy(update={"far": far_at(cfg, far_dz_m)})
        update["source_mass"] = sm.model_copy(update={"positions": positions})
    return cfg.model_copy(update=update)


def parabola_vertex(x: Sequence[float], y: Sequence[float]) -> float:
    """The abscissa of the parabola's vertex through three points (x sorted, distinct)."""
    (x0, x1, x2), (y0, y1, y2) = x, y
    num = (x1 - x0) ** 2 * (y1 - y2) - (x1 - x2) ** 2 * (y1 - y0)
    den = (x1 - x0) * (y1 - y2) - (x1 - x2) * (y1 - y0)
    if den == 0.0:
        return x1
    return x1 - 0.5 * num / den


@dataclass(frozen=True)
class BudgetPoint:
    z0_m: float
    T_s: float
    far_dz_m: float | None  # None: the far position removed
    delta_t_s: float | None  # None: the config gives v0 (Delta_t does not enter)
    sys_ppm: float
    top: tuple[tuple[str, float], ...]  # the largest terms, ppm

    @property
    def axes(self) -> tuple[float, float | None, float | None]:
        """The point's coordinates other than z0: (T, far dz, Delta_t)."""
        return (self.T_s, self.far_dz_m, self.delta_t_s)

    def as_json(self) -> dict[str, Any]:
        return {
            "z0_m": self.z0_m,
            "T_s": self.T_s,
            "far_dz_m": self.far_dz_m,
            "delta_t_s": self.delta_t_s,
            "sys_ppm": self.sys_ppm,
            "top_terms": [{"term": n, "ppm": p} for n, p in self.top],
        }


def evaluate(
    cfg: ApparatusConfig,
    z0_m: float,
    T_s: float,
    settings: AnalysisSettings,
    far_dz_m: float | None = None,
    delta_t_s: float | None = None,
    k_signs: Sequence[int] = (1, -1),
) -> BudgetPoint:
    """The design budget at the point (``at_point``), measured on the k_eff directions
    ``k_signs`` (default: reversed, as the default plan measures)."""
    point = at_point(cfg, z0_m, T_s, far_dz_m, delta_t_s)
    g = design_budget(point, settings, k_signs=k_signs)
    assert g.budget is not None  # systematics on: design_budget's settings
    top = tuple((t.name, t.contribution_rel * 1e6) for t in g.budget.sorted()[:3])
    far, inter = point.source_mass.positions.far, point.interferometer
    return BudgetPoint(
        z0_m,
        T_s,
        None if far.removed else far.dz_m,
        None if inter.v0_m_s is not None else inter.delta_t_s,
        g.sys_rel * 1e6,
        top,
    )


@dataclass(frozen=True)
class BudgetOptimum:
    start: BudgetPoint
    grid: list[BudgetPoint]
    best: BudgetPoint

    def as_json(self) -> dict[str, Any]:
        return {
            "start": self.start.as_json(),
            "best": self.best.as_json(),
            "grid": [p.as_json() for p in self.grid],
        }


def _extend_row(
    cfg: ApparatusConfig,
    row: list[BudgetPoint],
    axes: tuple[float, float | None, float | None],
    settings: AnalysisSettings,
    tick: Callable[[], None],
    k_signs: Sequence[int],
) -> list[BudgetPoint]:
    """The points added beyond the edge of ``row`` (sorted in z0) while its minimum is there,
    one grid step at a time, up to MAX_EXTEND (none for a one-point row)."""
    added: list[BudgetPoint] = []
    T_s, far_dz, dt = axes
    for _ in range(MAX_EXTEND if len(row) > 1 else 0):
        i = min(range(len(row)), key=lambda k: row[k].sys_ppm)
        if 0 < i < len(row) - 1:
            break
        step = row[1].z0_m - row[0].z0_m
        z = row[0].z0_m - step if i == 0 else row[-1].z0_m + step
        p = evaluate(cfg, z, T_s, settings, far_dz, dt, k_signs)
        tick()
        added.append(p)
        row = sorted([*row, p], key=lambda q: q.z0_m)
    return added


def optimize_budget(
    cfg: ApparatusConfig,
    z0_offsets_m: Sequence[float],
    T_values_s: Sequence[float],
    settings: AnalysisSettings,
    tick: Callable[[], None] = lambda: None,
    far_dz_values_m: Sequence[float] | None = None,
    delta_t_values_s: Sequence[float] | None = None,
    k_signs: Sequence[int] = (1, -1),
) -> BudgetOptimum:
    """The grid z0 + offsets x T x far dz x Delta_t (``tick`` after each budget; far dz and
    Delta_t None: the config's only, and a far dz list on a removed far position or a Delta_t
    list on a config that gives v0 is a PointError, raised before any budget), each (T, far dz,
    Delta_t) row extended in z0 (up to MAX_EXTEND steps) while its minimum is on an edge, then
    the parabola in z0 through the best point and its neighbours (evaluated; kept if better);
    every budget on the k_eff directions ``k_signs``."""
    fars: list[float | None] = [None] if far_dz_values_m is None else list(far_dz_values_m)
    dts: list[float | None] = [None] if delta_t_values_s is None else list(delta_t_values_s)
    for far_dz in fars:
        if far_dz is not None:
            far_at(cfg, far_dz)
    for dt in dts:
        if dt is not None:
            launch_at(cfg, dt)
    z0 = cfg.interferometer.z0_m
    start = evaluate(cfg, z0, cfg.interferometer.T_s, settings, k_signs=k_signs)
    tick()
    grid = []
    for T in T_values_s:
        for dt in dts:
            for far_dz in fars:
                for dz in sorted(z0_offsets_m):
                    grid.append(evaluate(cfg, z0 + dz, T, settings, far_dz, dt, k_signs))
                    tick()
    rows: dict[tuple[float, float | None, float | None], list[BudgetPoint]] = {}
    for p in grid:
        rows.setdefault(p.axes, []).append(p)
    for axes, row in rows.items():  # every row whose minimum is on an edge, not the best only
        row = sorted(row, key=lambda q: q.z0_m)
        grid += _extend_row(cfg, row, axes, settings, tick, k_signs)
    best = min([start, *grid], key=lambda p: p.sys_ppm)
    row = sorted((p for p in grid if p.axes == best.axes), key=lambda p: p.z0_m)
    i = row.index(best) if best in row else 0
    if 0 < i < len(row) - 1:
        trio = row[i - 1 : i + 2]
        zv = parabola_vertex([p.z0_m for p in trio], [p.sys_ppm for p in trio])
        T_best, far_best, dt_best = best.axes
        refined = evaluate(cfg, zv, T_best, settings, far_best, dt_best, k_signs)
        tick()
        grid.append(refined)
        best = min(best, refined, key=lambda p: p.sys_ppm)
    return BudgetOptimum(start, grid, best)
