"""Tables 1, 4, 5/6 and 7 as rows (dicts with units in the keys), ours beside the paper's.

G units: a phase divided by |Phi| (the single-particle source-mass signal); ``_ppm`` keys are
in 1e-6 G. Paper columns are None where the paper has no number (another preset, config II's
Table 7, or a value the paper does not print).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from analysis.model.coil_optimize import LengthOptimum, PositionOptimum
from analysis.model.gradiometer_optimize import GradiometerDesign, Z0Point
from analysis.model.sensitivity import Figures, SensitivityStudy
from analysis.paper import printed as paper
from gctl.config.schema import ApparatusConfig

Row = dict[str, Any]
PPM = 1e6
URAD = 1e6


def _pct(offset_rel: float) -> str:
    return f"{offset_rel * 100:g}pct"


def table1_rows(cfg: ApparatusConfig, design: GradiometerDesign) -> list[Row]:
    """Table 1: ours from L (T, d, v0, z0), z0 at the config's T and d, and the paper's."""
    p = paper.TABLE1.get(cfg.name, {})
    r = design.region
    rows = [
        ("z0", "mm", design.z0.z0_m * 1e3, design.z0_at_config.z0_m * 1e3, p.get("z0_m"), 1e3),
        ("T", "ms", design.T_s * 1e3, design.config_T_s * 1e3, p.get("T_s"), 1e3),
        ("d", "mm", design.d_m * 1e3, design.config_d_m * 1e3, p.get("d_m"), 1e3),
        ("v0", "m/s", design.v0_m_s, cfg.v0_m_s, p.get("v0_m_s"), 1.0),
        ("L (homogeneous region)", "mm", r.length_m * 1e3, None, None, 1e3),
        ("Phi at z0", "rad", design.z0.phi_rad, design.z0_at_config.phi_rad, None, 1.0),
    ]
    return [
        {
            "parameter": name,
            "unit": unit,
            "ours_from_L": ours,
            "ours_z0_at_config_T_d": at_cfg,
            "paper": None if pv is None else pv * scale,
        }
        for name, unit, ours, at_cfg, pv, scale in rows
    ]


def z0_point_row(label: str, pt: Z0Point) -> Row:
    return {
        "point": label,
        "z0_mm": pt.z0_m * 1e3,
        "phi_rad": pt.phi_rad,
        "dphi_dz0_rad_m": pt.dphi_dz0_rad_m,
        "dphi_dz0_paper_form_rad_m": pt.dphi_dz0_accel_rad_m,
        "gradient_spread_over_trajectories_pct": pt.trajectory_gradient_spread_rel * 100,
    }


def table1_points_rows(design: GradiometerDesign) -> list[Row]:
    """Phi and dPhi/dz0 at our stationary z0 and at the config's (the paper's) z0."""
    return [
        z0_point_row("stationary, config T and d", design.z0_at_config),
        z0_point_row("config z0 (paper Table 1 for the presets)", design.config_point),
        z0_point_row("stationary, T and d from L", design.z0),
    ]


def table1_far_rows(design: GradiometerDesign) -> list[Row]:
    """Stationary z0 of Phi(close) - Phi(far) for each far position."""
    ref = design.far_cases[0].point.z0_m
    return [
        {
            "far_position": "removed" if c.far.removed else f"lifted {c.far.dz_m:g} m",
            "far_dz_m": None if c.far.removed else c.far.dz_m,
            "z0_mm": c.point.z0_m * 1e3,
            "shift_from_first_mm": (c.point.z0_m - ref) * 1e3,
            "phi_fc_rad": c.point.phi_rad,
        }
        for c in design.far_cases
    ]


def table4_rows(
    cfg: ApparatusConfig, length: LengthOptimum, position: PositionOptimum
) -> list[Row]:
    """Table 4: the two optimizers (chi(l) minimum, Phi_B extremum in z_B) and the fixed values."""
    p = paper.TABLE4 if cfg.name == "config1" else {}
    c = cfg.coils
    z0_coil = cfg.interferometer.z0_m + c.source_frame_origin_z_m

    def row(name: str, unit: str, ours: float, key: str, note: str = "") -> Row:
        return {"parameter": name, "unit": unit, "ours": ours, "paper": p.get(key), "note": note}

    return [
        row("Bias coil length", "m", c.bias.length_m, "bias_length_m", "config"),
        row(
            "Short coil length",
            "m",
            length.best.length_m,
            "short_length_m",
            f"min chi = {length.best.chi_rad_m:.4g} rad/m; at the paper's l: "
            f"{length.paper.chi_rad_m:.4g} rad/m",
        ),
        row("Number of turns/meter", "1/m", c.short.turns_per_m, "turns_per_m", "config"),
        row("Bias coil current", "A", c.bias.current_a, "bias_current_a", "config"),
        row(
            "Short coil current",
            "A",
            length.best.current_a,
            "short_current_a",
            f"Phi_B = pi/2 at the optimum l; at the paper's l: {length.paper.current_a:.4g} A",
        ),
        row("Delta t", "s", c.pulse_duration_s, "pulse_duration_s", "config"),
        row(
            "z_B",
            "m",
            position.z_b_m,
            "z_b_m",
            f"dPhi_B/dz_B = 0, Phi_B = {position.phi_b_rad:.6f} rad; at the paper's z_B: "
            f"Phi_B = {position.paper_phi_b_rad:.6f} rad, "
            f"dPhi_B/dz_B = {position.paper_dphi_dz_b_rad_m:.4g} rad/m",
        ),
        row("z0 (coil frame)", "m", z0_coil, "z0_m", "config z0 + source-frame origin"),
    ]


def _paper_sensitivity(cfg: ApparatusConfig, magnetic: bool) -> dict[str, Any]:
    if magnetic:
        return paper.TABLE7_PPM if cfg.name == "config1" else {}
    return {"config1": paper.TABLE5_PPM, "config2": paper.TABLE6_PPM}.get(cfg.name, {})


def _figure_columns(f: Figures, k: int, phi: float, unit_si: float, error_si: float) -> Row:
    return {
        "resolution_ppm": f.max_min_resolution_rad[k] / phi * PPM,
        "slope_urad_per_unit": f.slope_rad_per_si[k] * unit_si * URAD,
        "slope_se_urad_per_unit": f.slope_se_rad_per_si[k] * unit_si * URAD,
        "stated_error_unit": error_si / unit_si,
        "g_error_ppm": abs(f.slope_rad_per_si[k]) * error_si / phi * PPM,
    }


def phi_r_rows(cfg: ApparatusConfig, study: SensitivityStudy) -> list[Row]:
    """Table 5 or 6: max-minus-min of Phi_r (1e-6 G) at each offset, with the paper's; slope,
    resolution and G error at the first offset; the compensation lever (the most max-minus-min
    can move between the smallest and largest offset)."""
    ref = _paper_sensitivity(cfg, magnetic=False)
    phi = study.phi_rad
    spread = max(study.offsets_rel) - min(study.offsets_rel)
    rows = []
    for r in study.rows:
        f = r.phi_r
        if f is None:
            continue
        unit_si = 1e-3
        row: Row = {"parameter": r.name, "unit": r.unit}
        row["values"] = ", ".join(f"{v / unit_si:g}" for v in r.values_si)
        for k, off in enumerate(study.offsets_rel):
            row[f"max_min_ppm_{_pct(off)}"] = f.max_min_rad[k] / phi * PPM
        for k, off in enumerate(study.offsets_rel):
            pv = ref.get(r.name)
            row[f"paper_ppm_{_pct(off)}"] = pv[k] if pv is not None and k < len(pv) else None
        row.update(_figure_columns(f, 0, phi, unit_si, r.error_si))
        row["compensation_lever_ppm"] = spread * (r.compensation_range_rad or 0.0) / phi * PPM
        rows.append(row)
    return rows


def phi_b_rows(cfg: ApparatusConfig, study: SensitivityStudy) -> list[Row]:
    """Table 7: max-minus-min of Phi_B (1e-6 G), slope, resolution and G error."""
    ref = _paper_sensitivity(cfg, magnetic=True)
    phi = study.phi_rad
    rows = []
    for r in study.rows:
        f = r.phi_b
        if f is None:
            continue
        row: Row = {"parameter": r.name, "unit": r.unit}
        row["values"] = ", ".join(f"{v / 1e-3:g}" for v in r.values_si)
        row["max_min_ppm"] = f.max_min_rad[0] / phi * PPM
        row["paper_ppm"] = ref.get(r.name)
        row.update(_figure_columns(f, 0, phi, 1e-3, r.error_si))
        rows.append(row)
    return rows


def study_summary(study: SensitivityStudy, phi_b: SensitivityStudy | None) -> Row:
    """References and resolutions of the Monte Carlo (centre run of the first parameter)."""
    first = study.rows[0].phi_r
    assert first is not None
    out: Row = {
        "preset": study.preset,
        "n_atoms_per_cloud": study.n_atoms,
        "seed": study.seed,
        "n_seeds": study.n_seeds,
        "sampling": study.sampling,
        "phi_rad": study.phi_rad,
        "delta_nu0_hz": study.delta_nu0_hz,
        "offsets_rel": list(study.offsets_rel),
        "phi_r_centre_urad": [float(v) * URAD for v in first.mean_rad[:, 2]],
        "phi_r_standard_error_urad": [float(v) * URAD for v in first.se_rad[:, 2]],
        "max_min_resolution_worst_urad": max(
            float(r.phi_r.max_min_resolution_rad.max()) * URAD for r in study.rows if r.phi_r
        ),
        "max_min_resolution_median_urad": float(
            np.median([r.phi_r.max_min_resolution_rad[0] for r in study.rows if r.phi_r]) * URAD
        ),
    }
    if phi_b is not None:
        b = phi_b.rows[0].phi_b
        assert b is not None
        out["phi_b_centre_rad"] = float(b.mean_rad[0, 2])
        out["phi_b_standard_error_urad"] = float(b.se_rad[0, 2]) * URAD
        out["phi_b_max_min_resolution_worst_urad"] = max(
            float(r.phi_b.max_min_resolution_rad[0]) * URAD for r in phi_b.rows if r.phi_b
        )
    return out
