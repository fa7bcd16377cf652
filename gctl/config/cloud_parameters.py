"""The cloud parameters of the model, in one table: what the Monte Carlo varies, what the
sensitivity tables list and what the G budget differentiates.

One row per parameter (``CloudParameter``): its name (as in the paper's Tables 2 and 3), the
``Clouds`` fields it moves (dotted paths: x, y, v_x, v_y, v_z and the widths apply to both
clouds, z_dw to the lower and z_up to the upper; r and v_r are offsets along x, since config II's
cylindrical symmetry makes the direction irrelevant, and so are aliases of x and v_x), its
display unit, the default of its stated 1-sigma error, the grid a sensitivity study varies it
over and the finite-difference step of the G budget.

Why in gctl.config: the stated errors are configuration (``ParameterErrors``, which the Monte
Carlo settings and the analysis settings carry and a TOML file overrides, is generated from
this table), and the rows name fields of the config schema; the config is the leaf layer, so a
table it needs cannot live in analysis. Nothing here computes, and nothing else of the project
is imported.

Stated errors. The paper states one: 3 mm/s on sigma_vr (Prevedelli et al. 2014). For the others
it states none; the default is one step of the grid, an ASSUMPTION to be replaced by measured
errors.

Grids: the paper's Tables 2 and 3, as printed, in the display unit: offsets from the nominal
barycentre for positions and velocities ("z0 - 0.2" is -0.2), absolute widths for the sigmas,
with the printed centre; a study applies ``values - centre`` as steps from the config's own value
(``grid_steps_si``). Which parameters form Table 2 and which Table 3 is the paper's business
(analysis.paper.printed).

Finite-difference steps: small against the scale of the phase's curvature, large against
round-off (phases ~1 rad, resolved to ~1e-13): 10 um for lengths, 0.1 mm/s for speeds.
"""

from __future__ import annotations

from dataclasses import dataclass

# Display unit -> (SI value of one display unit, suffix of the SI field names).
UNITS: dict[str, tuple[float, str]] = {"mm": (1e-3, "m"), "mm/s": (1e-3, "m_s")}
LENGTH_STEP_M = 1e-5
SPEED_STEP_M_S = 1e-4


@dataclass(frozen=True)
class CloudParameter:
    """One cloud parameter; SI values in ``_si`` fields, grid values in ``unit``."""

    name: str
    description: str
    targets: tuple[str, ...]  # dotted paths into gctl.config.schema.Clouds
    unit: str  # display unit: "mm" or "mm/s"
    error_si: float  # default stated 1-sigma error
    error_source: str  # where the default comes from
    grid: tuple[float, ...]  # the paper's five values, in ``unit``
    grid_centre: float  # the paper's printed centre value, in ``unit``
    fd_step_si: float  # finite-difference step of the G budget's derivatives
    alias_of: str | None = None  # moves the same fields as that parameter

    @property
    def unit_si(self) -> float:
        """SI value of one display unit."""
        return UNITS[self.unit][0]

    @property
    def error_key(self) -> str:
        """Its field in ParameterErrors: the name with its SI unit ("sigma_vr_m_s")."""
        return f"{self.name}_{UNITS[self.unit][1]}"

    @property
    def grid_steps_si(self) -> tuple[float, ...]:
        """The grid as steps from the centre, SI: (value - centre) * unit."""
        return tuple((v - self.grid_centre) * self.unit_si for v in self.grid)


_OFFSETS_1 = (-1.0, -0.5, 0.0, 0.5, 1.0)
_OFFSETS_02 = (-0.2, -0.1, 0.0, 0.1, 0.2)
_RADIAL = (0.0, 0.5, 1.0, 1.5, 2.0)
_SIGMA_R = (2.6, 2.8, 3.0, 3.2, 3.4)
_SIGMA_3 = (2.8, 2.9, 3.0, 3.1, 3.2)
_SIGMA_VR = (14.0, 17.0, 20.0, 23.0, 26.0)
_STEP = "one grid step"
_BOTH_X = ("upper.x_m", "lower.x_m")
_BOTH_VX = ("upper.vx_m_s", "lower.vx_m_s")


def _row(
    name: str,
    description: str,
    targets: tuple[str, ...],
    unit: str,
    error_si: float,
    grid: tuple[float, ...],
    grid_centre: float = 0.0,
    error_source: str = _STEP,
    alias_of: str | None = None,
) -> CloudParameter:
    step = LENGTH_STEP_M if unit == "mm" else SPEED_STEP_M_S
    return CloudParameter(
        name, description, targets, unit, error_si, error_source, grid, grid_centre, step, alias_of
    )


CLOUD_PARAMETERS: tuple[CloudParameter, ...] = (
    _row("x", "barycentre x (both clouds)", _BOTH_X, "mm", 0.5e-3, _OFFSETS_1),
    _row("y", "barycentre y (both clouds)", ("upper.y_m", "lower.y_m"), "mm", 0.5e-3, _OFFSETS_1),
    _row("r", "radial barycentre offset", _BOTH_X, "mm", 0.5e-3, _RADIAL, alias_of="x"),
    _row("z_dw", "lower-cloud start height", ("lower.z_m",), "mm", 0.1e-3, _OFFSETS_02),
    _row("z_up", "upper-cloud start height", ("upper.z_m",), "mm", 0.1e-3, _OFFSETS_02),
    _row("v_x", "barycentre v_x", _BOTH_VX, "mm/s", 0.5e-3, _OFFSETS_1),
    _row("v_y", "barycentre v_y", ("upper.vy_m_s", "lower.vy_m_s"), "mm/s", 0.5e-3, _OFFSETS_1),
    _row("v_r", "radial barycentre velocity", _BOTH_VX, "mm/s", 0.5e-3, _RADIAL, alias_of="v_x"),
    _row(
        "v_z",
        "launch velocity (both clouds)",
        ("upper.vz_m_s", "lower.vz_m_s"),
        "mm/s",
        0.1e-3,
        _OFFSETS_02,
        error_source="one step",
    ),
    _row("sigma_r", "radial width", ("sigma_r_m",), "mm", 0.2e-3, _SIGMA_R, 3.0),
    _row("sigma_z", "vertical width", ("sigma_z_m",), "mm", 0.1e-3, _SIGMA_3, 3.0),
    _row(
        "sigma_vr",
        "radial velocity width",
        ("sigma_vr_m_s",),
        "mm/s",
        3e-3,
        _SIGMA_VR,
        20.0,
        error_source="the paper's",
    ),
    _row(
        "sigma_vz",
        "vertical velocity width",
        ("sigma_vz_m_s",),
        "mm/s",
        0.1e-3,
        _SIGMA_3,
        3.0,
        error_source="one step",
    ),
)
BY_NAME: dict[str, CloudParameter] = {p.name: p for p in CLOUD_PARAMETERS}
# The independent parameters (aliases left out): the G budget's, in table order.
INDEPENDENT: tuple[CloudParameter, ...] = tuple(p for p in CLOUD_PARAMETERS if p.alias_of is None)


def cloud_parameter(name: str) -> CloudParameter:
    """The row of ``name`` ("sigma_vr", "z_dw", ...)."""
    try:
        return BY_NAME[name]
    except KeyError:
        raise KeyError(f"no cloud parameter {name!r} (known: {', '.join(BY_NAME)})") from None
