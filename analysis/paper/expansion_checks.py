"""How much the sigma_vr finding depends on the field expansion (paper-comparison checks).

The paper computes U with a 3-term multipole for the W disks and a 2nd-order radial expansion
for the hollow cylinders, "considering that the atoms are within a few millimeters from the
symmetry axis". Thermal atoms (sigma_vr = 20 mm/s) fly 1-3 cm off the axis during 2T, where
the r^4 term is not negligible. These checks rerun the sigma_vr row of the Monte Carlo with

- ``fieldmap_order = 1``, no azimuthal harmonics: our on-axis map cut to U0 - r^2/4 U0'' (the
  paper's radial order),
- ``gravity_method = "fast"``: the paper's fast forms (analysis.model.gravity.FastField),

beside our default (terms to r^12 and the source's azimuthal harmonics), with the same common
random numbers, and compare the default
map with the exact element sum on thermal atoms.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from analysis.model.apparatus import ApparatusModel
from analysis.model.interferometer import potential_phase_rad
from analysis.model.montecarlo import Parameter
from analysis.model.sensitivity import sensitivity_study
from analysis.paper.parameters import paper_parameters, table_for
from gctl.config.montecarlo import MonteCarloSettings
from gctl.config.schema import ApparatusConfig

VARIANTS: dict[str, dict[str, Any]] = {
    "default map (to r^12, harmonics)": {},
    "map cut to r^2 (paper's radial order)": {
        "fieldmap_order": 1,
        "fieldmap_harmonic_m_max": 0,
        "fieldmap_tolerance_rad": 1e-3,
    },
    "paper's fast forms (multipole + r^2)": {"gravity_method": "fast"},
}


def _sigma_vr(model: ApparatusModel) -> Parameter:
    return next(p for p in paper_parameters(table_for(model)) if p.name == "sigma_vr")


def sigma_vr_by_expansion(
    cfg: ApparatusConfig, settings: MonteCarloSettings
) -> list[dict[str, Any]]:
    """The sigma_vr row (first offset) under each expansion in VARIANTS (2 seeds: the fast
    forms cost ~1 s per 1000 atoms for configuration I)."""
    settings = settings.model_copy(update={"n_seeds": 2})
    rows = []
    for label, numerics in VARIANTS.items():
        model = ApparatusModel(
            cfg.model_copy(update={"numerics": cfg.numerics.model_copy(update=numerics)})
        )
        study = sensitivity_study(model, [_sigma_vr(model)], settings)
        f = study.rows[0].phi_r
        assert f is not None
        rows.append(
            {
                "expansion": label,
                "slope_urad_per_mm_s": float(f.slope_rad_per_si[0]) * 1e3,
                "slope_se_urad_per_mm_s": float(f.slope_se_rad_per_si[0]) * 1e3,
                "max_min_ppm": float(f.max_min_rad[0]) / study.phi_rad * 1e6,
            }
        )
    return rows


def map_vs_exact_thermal(
    model: ApparatusModel, n_atoms: int = 20, sigma_vr_m_s: float = 0.026, seed: int = 0
) -> dict[str, float]:
    """Default map vs exact element sum on an upper cloud with the widest Table 2 sigma_vr."""
    clouds = model.cfg.clouds.model_copy(update={"sigma_vr_m_s": sigma_vr_m_s})
    atoms = model.sample_atoms("upper", np.random.default_rng(seed), n_atoms, clouds)
    src = model.source("close")
    assert src is not None
    exact = potential_phase_rad(
        src.exact, atoms, model.timing, model.quadrature, model.m_over_hbar_s_m2
    )
    diff = model.source_phase_rad(atoms, "close") - exact
    r_end = np.hypot(
        atoms.x_m + atoms.vx_m_s * 2 * model.timing.T_s,
        atoms.y_m + atoms.vy_m_s * 2 * model.timing.T_s,
    )
    return {
        "n_atoms": float(n_atoms),
        "sigma_vr_m_s": sigma_vr_m_s,
        "max_abs_diff_rad": float(np.abs(diff).max()),
        "mean_diff_rad": float(diff.mean()),
        "max_radius_at_2T_m": float(r_end.max()),
    }
