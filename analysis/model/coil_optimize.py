"""Short-coil design: radius for Phi_B = pi/2, length and position optimizers (paper, Table 4).

All runs are single-particle and on axis, at the nominal cloud starts of the given config
(``nominal_magnetic_phase_rad``). Coil-frame heights throughout.

Position derivatives are central differences with step ``FD_STEP_M``. Error analysis: Phi_B varies
on the coil scale l_c ~ a ~ 0.03 m, so the truncation error is ~ h^2 |Phi'''| / 6 ~
h^2 Phi / (6 l_c^3); Phi_B itself is a difference of ~10 rad half-sequence integrals, so its
rounding error is delta ~ 1e-14 rad and the rounding error of the difference is ~ delta / h. The sum
is smallest near h = (3 delta l_c^3 / Phi)^(1/3) ~ 1e-6 m, where both are ~ 1e-8 rad/m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from scipy.optimize import brentq, minimize_scalar

from analysis.model.apparatus import coil_system, timing_of
from analysis.model.magnetic import gradiometer_magnetic_phase_rad
from analysis.model.trajectories import Atoms
from gctl.config.schema import ApparatusConfig, Coils

FD_STEP_M = 1e-6
PAPER_SHORT_LENGTH_M = 0.230  # Table 4
PAPER_Z_B_M = -1.373  # Table 4
TARGET_PHI_B_RAD = 0.5 * math.pi


def nominal_atoms(
    cfg: ApparatusConfig, dz_upper_m: float = 0.0, dz_lower_m: float = 0.0
) -> tuple[Atoms, Atoms]:
    """Single on-axis atoms at the nominal cloud starts (source-mass frame): lower at z0, upper
    at z0 + d, both with v0 (cfg.v0_m_s); optional start-height shifts."""
    z0 = cfg.interferometer.z0_m
    upper = Atoms.single(z0 + cfg.interferometer.d_m + dz_upper_m, cfg.v0_m_s)
    lower = Atoms.single(z0 + dz_lower_m, cfg.v0_m_s)
    return upper, lower


def nominal_magnetic_phase_rad(
    cfg: ApparatusConfig,
    coils: Coils | None = None,
    dz_upper_m: float = 0.0,
    dz_lower_m: float = 0.0,
) -> float:
    """Single-particle on-axis Phi_B (rad) at the nominal cloud starts; ``coils`` overrides
    cfg.coils (coil studies), ``dz_*`` shift the start heights."""
    upper, lower = nominal_atoms(cfg, dz_upper_m, dz_lower_m)
    coils = coils if coils is not None else cfg.coils
    return gradiometer_magnetic_phase_rad(
        upper,
        lower,
        timing_of(cfg),
        coil_system(coils),
        cfg.constants.zeeman_alpha_hz_g2,
        coils.source_frame_origin_z_m,
        cfg.interferometer.quadrature_nodes,
    )


def with_short(coils: Coils, **changes: float) -> Coils:
    """A copy of ``coils`` with fields of the short coil replaced (length_m, radius_m, ...)."""
    return coils.model_copy(update={"short": coils.short.model_copy(update=changes)})


def upper_apogee_z_m(cfg: ApparatusConfig) -> float:
    """Apogee of the nominal upper cloud in the coil frame: z0 + d + v0^2 / (2 g) + origin."""
    i = cfg.interferometer
    z_src = i.z0_m + i.d_m + cfg.v0_m_s**2 / (2.0 * cfg.environment.g_m_s2)
    return z_src + cfg.coils.source_frame_origin_z_m


def solve_short_radius_m(
    cfg: ApparatusConfig,
    target_rad: float = TARGET_PHI_B_RAD,
    bracket_m: tuple[float, float] = (0.005, 0.2),
) -> float:
    """Short-coil radius giving the nominal Phi_B = target with the config's currents (brentq)."""
    return float(
        brentq(
            lambda r: (
                nominal_magnetic_phase_rad(cfg, with_short(cfg.coils, radius_m=r)) - target_rad
            ),
            *bracket_m,
            xtol=1e-12,
            rtol=1e-14,
        )
    )


def solve_short_current_a(
    cfg: ApparatusConfig,
    coils: Coils,
    target_rad: float = TARGET_PHI_B_RAD,
    bracket_a: tuple[float, float] = (0.0, 1.0),
) -> float:
    """Short-coil current giving the nominal Phi_B = target for the given coils (brentq)."""
    return float(
        brentq(
            lambda i: nominal_magnetic_phase_rad(cfg, with_short(coils, current_a=i)) - target_rad,
            *bracket_a,
            xtol=1e-15,
            rtol=1e-14,
        )
    )


def position_sensitivity_rad_m(
    cfg: ApparatusConfig, coils: Coils, step_m: float = FD_STEP_M
) -> tuple[float, float]:
    """(dPhi_B/dz_up, dPhi_B/dz_dw) (rad/m) at the nominal starts, central differences."""

    def diff(du: float, dl: float) -> float:
        plus = nominal_magnetic_phase_rad(cfg, coils, du * step_m, dl * step_m)
        minus = nominal_magnetic_phase_rad(cfg, coils, -du * step_m, -dl * step_m)
        return (plus - minus) / (2.0 * step_m)

    return diff(1.0, 0.0), diff(0.0, 1.0)


def coil_position_derivative_rad_m(
    cfg: ApparatusConfig, coils: Coils, step_m: float = FD_STEP_M
) -> float:
    """dPhi_B/dz_B (rad/m) for the short-coil centre z_B, central differences."""
    z_b = coils.short.center_z_m
    plus = nominal_magnetic_phase_rad(cfg, with_short(coils, center_z_m=z_b + step_m))
    minus = nominal_magnetic_phase_rad(cfg, with_short(coils, center_z_m=z_b - step_m))
    return (plus - minus) / (2.0 * step_m)


@dataclass(frozen=True)
class LengthDesign:
    """One short-coil length with its current re-solved for Phi_B = pi/2."""

    length_m: float
    current_a: float
    dphi_dz_up_rad_m: float
    dphi_dz_dw_rad_m: float

    @property
    def chi_rad_m(self) -> float:
        """chi(l) = sqrt((dPhi_B/dz_up)^2 + (dPhi_B/dz_dw)^2), paper's Eq. for chi."""
        return math.hypot(self.dphi_dz_up_rad_m, self.dphi_dz_dw_rad_m)


def length_design(cfg: ApparatusConfig, length_m: float) -> LengthDesign:
    """Short coil of the given length centred at the upper apogee (config radius), with the
    current that gives Phi_B = pi/2, and its position sensitivities."""
    coils = with_short(cfg.coils, length_m=length_m, center_z_m=upper_apogee_z_m(cfg))
    current = solve_short_current_a(cfg, coils)
    d_up, d_dw = position_sensitivity_rad_m(cfg, with_short(coils, current_a=current))
    return LengthDesign(length_m, current, d_up, d_dw)


@dataclass(frozen=True)
class LengthOptimum:
    """Minimum of chi(l) (Table 4 length optimizer) and the same at the paper's l."""

    best: LengthDesign
    paper: LengthDesign


def optimize_short_length(
    cfg: ApparatusConfig, bounds_m: tuple[float, float] = (0.1, 0.4)
) -> LengthOptimum:
    """Minimize chi(l) over the short-coil length (bounded Brent), Phi_B = pi/2 at each l."""
    res = minimize_scalar(
        lambda l_m: length_design(cfg, l_m).chi_rad_m,
        bounds=bounds_m,
        method="bounded",
        options={"xatol": 1e-6},
    )
    if not res.success:
        raise RuntimeError(f"short-coil length optimization failed: {res.message}")
    return LengthOptimum(
        best=length_design(cfg, float(res.x)),
        paper=length_design(cfg, PAPER_SHORT_LENGTH_M),
    )


@dataclass(frozen=True)
class PositionOptimum:
    """Extremum of Phi_B in the short-coil centre z_B, with Phi_B and dPhi_B/dz_B at the
    paper's z_B (config currents and length)."""

    z_b_m: float
    phi_b_rad: float
    paper_z_b_m: float
    paper_phi_b_rad: float
    paper_dphi_dz_b_rad_m: float


def optimize_short_position(cfg: ApparatusConfig, half_width_m: float = 0.05) -> PositionOptimum:
    """Root of dPhi_B/dz_B = 0 (brentq) within +- half_width_m of the upper apogee."""
    apogee = upper_apogee_z_m(cfg)

    def derivative(z_b: float) -> float:
        return coil_position_derivative_rad_m(cfg, with_short(cfg.coils, center_z_m=z_b))

    z_b = float(brentq(derivative, apogee - half_width_m, apogee + half_width_m, xtol=1e-9))
    paper = with_short(cfg.coils, center_z_m=PAPER_Z_B_M)
    return PositionOptimum(
        z_b_m=z_b,
        phi_b_rad=nominal_magnetic_phase_rad(cfg, with_short(cfg.coils, center_z_m=z_b)),
        paper_z_b_m=PAPER_Z_B_M,
        paper_phi_b_rad=nominal_magnetic_phase_rad(cfg, paper),
        paper_dphi_dz_b_rad_m=coil_position_derivative_rad_m(cfg, paper),
    )
