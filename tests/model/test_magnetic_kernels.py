"""The Zeeman phase through the node tables (magnetic_kernels) against the exact field.

The reference is the direct path kept in magnetic.py (``zeeman_phase_rad`` without tables: the
Derby-Olbert field at every node, itself tested against Biot-Savart in test_solenoid.py).
Tolerances (docs/magnetic.md): a valid cell is within TOLERANCE_REL = 1e-14 of the exact g_j at
its check points, i.e. at most 2 pi alpha |B|^2 2T x 1e-14 ~ 2.5e-13 rad per atom for config I's
bias field if every error had the same sign; the exact phases themselves scatter by ~3e-14 rad
per atom (rounding of the ~12 rad halves). Per atom we require 1e-13 rad, on the cloud means
(what Phi_B is made of) 2e-14 rad.
"""

from __future__ import annotations

import numpy as np
import pytest

from analysis.model import magnetic_kernels as mk
from analysis.model.apparatus import ApparatusModel, coil_system
from analysis.model.magnetic import zeeman_phase_rad, zeeman_tables
from analysis.model.trajectories import Atoms
from gctl.config import load_apparatus
from gctl.config.schema import ApparatusConfig

CFG1 = load_apparatus("config1")
CFG2 = load_apparatus("config2")


def _phases(cfg: ApparatusConfig, atoms: Atoms, tables: mk.NodeTables | None) -> np.ndarray:
    model = ApparatusModel(cfg)
    return zeeman_phase_rad(
        atoms,
        model.timing,
        coil_system(cfg.coils),
        cfg.constants.zeeman_alpha_hz_g2,
        cfg.coils.source_frame_origin_z_m,
        cfg.interferometer.quadrature_nodes,
        tables,
    )


def _tables(cfg: ApparatusConfig) -> mk.NodeTables:
    model = ApparatusModel(cfg)
    return zeeman_tables(model.timing, coil_system(cfg.coils), cfg.interferometer.quadrature_nodes)


def _cloud(cfg: ApparatusConfig, cloud: str, n: int, seed: int, sigma_vr_m_s: float) -> Atoms:
    """A preset cloud with the widest transverse speed of the tables (26 mm/s): atoms reach
    0.8 radii of the bias coil and leave the short coil's cap during the pulse."""
    clouds = cfg.clouds.model_copy(update={"sigma_vr_m_s": sigma_vr_m_s})
    return ApparatusModel(cfg).sample_atoms(cloud, np.random.default_rng(seed), n, clouds)  # type: ignore[arg-type]


@pytest.mark.parametrize("cfg", [CFG1, CFG2], ids=["config1", "config2"])
def test_tabled_phase_equals_the_exact_field(cfg: ApparatusConfig) -> None:
    tables = _tables(cfg)
    for cloud in ("upper", "lower"):
        atoms = _cloud(cfg, cloud, 400, 3, 0.026)
        exact = _phases(cfg, atoms, None)
        got = _phases(cfg, atoms, tables)
        assert np.max(np.abs(got - exact)) < 1e-13
        assert abs(got.mean() - exact.mean()) < 2e-14
    assert tables.valid.mean() > 0.9  # the tables serve the clouds, not the exact fallback


def test_cells_match_the_exact_field_between_their_nodes() -> None:
    # g_j at random points of built cells, against the exact two-arm |B|^2 (relative to the
    # cell's scale, as the build checks it; the exact field's own scatter is ~3e-15)
    tables = _tables(CFG1)
    atoms = _cloud(CFG1, "lower", 200, 5, 0.02)
    _phases(CFG1, atoms, tables)
    rng = np.random.default_rng(7)
    for j in (0, 20, 30, 47):  # off before T, inside the pulse window, off after it
        ks = np.flatnonzero(tables.rows[j] >= 0)
        m = tables.m0[j] + rng.choice(ks, 50)
        s = rng.uniform(0.0, mk.S_CELLS * tables.h_s_m2[j], 50)
        z = (m + rng.uniform(0.0, 1.0, 50)) * tables.h_z_m[j]
        got = np.array([_g(tables, j, si, zi) for si, zi in zip(s, z, strict=True)])
        exact = tables.g_exact(j, s, z)
        served = np.isfinite(got)
        assert served.mean() > 0.9
        np.testing.assert_allclose(got[served], exact[served], rtol=2e-14, atol=0.0)


def _g(tables: mk.NodeTables, j: int, s: float, z: float) -> float:
    return float(
        mk._g_table(
            s,
            z,
            tables.coef,
            tables.valid,
            tables.rows,
            j,
            tables.m0[j],
            tables.h_z_m[j],
            tables.h_s_m2[j],
        )
    )


def test_points_the_tables_do_not_serve_take_the_exact_field() -> None:
    # 0.95 radii of the bias coil: beyond the cap of 0.9 a at every node, so the exact field
    # of both arms throughout (summation order only: rounding, 1e-15 of the ~12 rad halves)
    n = 5
    atoms = Atoms(
        x_m=np.full(n, 0.057),
        y_m=np.zeros(n),
        z_m=CFG1.interferometer.z0_m + CFG1.interferometer.d_m + np.linspace(-1e-3, 1e-3, n),
        vx_m_s=np.zeros(n),
        vy_m_s=np.zeros(n),
        vz_m_s=np.full(n, CFG1.v0_m_s),
    )
    exact = _phases(CFG1, atoms, None)
    got = _phases(CFG1, atoms, _tables(CFG1))
    np.testing.assert_allclose(got, exact, rtol=0.0, atol=1e-14)


def test_results_do_not_depend_on_the_order_of_calls() -> None:
    upper = _cloud(CFG2, "upper", 100, 1, 0.02)
    lower = _cloud(CFG2, "lower", 100, 2, 0.02)
    first, second = _tables(CFG2), _tables(CFG2)
    a = (_phases(CFG2, upper, first), _phases(CFG2, lower, first))
    b_lower = _phases(CFG2, lower, second)
    b_upper = _phases(CFG2, upper, second)
    np.testing.assert_array_equal(a[0], b_upper)
    np.testing.assert_array_equal(a[1], b_lower)


def test_cells_near_a_winding_are_invalid_and_served_exactly() -> None:
    # A short coil ending at the upper cloud: its cells around the winding edge fail the check,
    # the atoms there take the exact field, the phase still matches.
    short = CFG1.coils.short.model_copy(
        update={"center_z_m": CFG1.coils.short.center_z_m + 0.5 * CFG1.coils.short.length_m}
    )
    cfg = CFG1.model_copy(update={"coils": CFG1.coils.model_copy(update={"short": short})})
    tables = _tables(cfg)
    atoms = _cloud(cfg, "upper", 300, 4, 0.026)
    exact = _phases(cfg, atoms, None)
    got = _phases(cfg, atoms, tables)
    assert not tables.valid.all()
    np.testing.assert_allclose(got, exact, rtol=0.0, atol=1e-13)


def test_tables_of_other_nodes_are_refused() -> None:
    atoms = _cloud(CFG1, "upper", 10, 1, 0.02)
    with pytest.raises(ValueError, match="other coils, timing or nodes"):
        _phases(CFG1, atoms, _tables(CFG2))


def test_model_uses_the_configured_method() -> None:
    exact_cfg = CFG1.model_copy(
        update={"numerics": CFG1.numerics.model_copy(update={"magnetic_method": "exact"})}
    )
    atoms = _cloud(CFG1, "upper", 50, 9, 0.02)
    table = ApparatusModel(CFG1).magnetic_phase_rad(atoms)
    exact = ApparatusModel(exact_cfg).magnetic_phase_rad(atoms)
    np.testing.assert_array_equal(exact, _phases(CFG1, atoms, None))
    assert 0.0 < np.max(np.abs(table - exact)) < 1e-13
