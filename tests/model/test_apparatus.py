"""The apparatus model on the paper's presets: field map vs exact, convergence, linearity."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.model.apparatus import ApparatusModel, cylinders_at
from analysis.model.gravity import ExactField
from analysis.model.interferometer import potential_phase_rad
from analysis.model.phase_tables import TOLERANCE_RAD
from analysis.model.trajectories import Atoms, Quadrature
from gctl.config import ApparatusConfig, load_apparatus


def cloud_region_atoms(model: ApparatusModel, n: int = 12) -> list[Atoms]:
    """Atoms that stay within 5 mm of the axis over the whole sequence (r0 <= 2.5 mm,
    horizontal speed <= 5 mm/s), with +-3 sigma vertical positions and velocities."""
    rng = np.random.default_rng(11)
    cl = model.cfg.clouds
    out = []
    for cloud in ("upper", "lower"):
        xi = np.zeros((6, n))
        xi[0:2] = rng.uniform(-1.77e-3, 1.77e-3, (2, n)) / cl.sigma_r_m
        xi[3:5] = rng.uniform(-3.5e-3, 3.5e-3, (2, n)) / cl.sigma_vr_m_s
        xi[[2, 5]] = rng.uniform(-3, 3, (2, n))
        out.append(model.atoms_from_normals(cloud, xi))
    return out


def hot_atoms(model: ApparatusModel, n: int = 8) -> list[Atoms]:
    """Thermal atoms (Gaussian, Table 2 widths), which fly up to ~3 cm off the axis, each
    paired with its copy rotated by 30 degrees about the axis."""
    rng = np.random.default_rng(5)
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    out = []
    for cloud in ("upper", "lower"):
        xi = rng.standard_normal((6, n))
        rot = xi.copy()
        rot[0], rot[1] = c * xi[0] - s * xi[1], s * xi[0] + c * xi[1]
        rot[3], rot[4] = c * xi[3] - s * xi[4], s * xi[3] + c * xi[4]
        out.append(model.atoms_from_normals(cloud, np.concatenate([xi, rot], axis=1)))
    return out


def exact_phase(model: ApparatusModel, atoms: Atoms) -> np.ndarray:
    return potential_phase_rad(
        model.source("close").exact, atoms, model.timing, model.quadrature, model.m_over_hbar_s_m2
    )


def test_presets_geometry(cfg1: ApparatusConfig, cfg2: ApparatusConfig) -> None:
    c1 = cylinders_at(cfg1.source_mass, cfg1.source_mass.positions.close)
    c2 = cylinders_at(cfg2.source_mass, cfg2.source_mass.positions.close)
    tungsten = 192 * 18300 * np.pi * 0.1**2 * 0.0375
    platform = 2700 * np.pi * ((0.5**2 - 0.1**2) * 0.2 - (0.45**2 - 0.15**2) * 0.12)
    assert c1.total_mass_kg() == pytest.approx(tungsten + platform, rel=1e-12)
    assert 220 < platform < 230  # paper: ~220 kg
    assert c2.total_mass_kg() == pytest.approx(12 * 8960 * np.pi * (0.52**2 - 0.15**2) * 0.07)
    for c in (c1, c2):
        assert np.allclose(c.barycenter_m(), 0.0, atol=1e-12)


def tail_atoms(model: ApparatusModel, cloud: str, every: int = 1) -> Atoms:
    """The thermal tails: starts 3 sigma off the axis and 3 sigma off in height, radial
    velocities of 4.5 sigma (2.5e-4 of a Gaussian cloud beyond), in 8 directions 15 degrees
    apart (both signs of config I's cos 6 phi), two starts each, vertical velocities 3 sigma;
    they end up to 4.9 cm (config I) and 5.6 cm (config II) from the axis. ``every``: keep
    every n-th of the 16."""
    rows = []
    for k in range(8):
        phi, s = np.deg2rad(15 * k), 1 if k % 2 else -1
        c, t = 4.5 * np.cos(phi), 4.5 * np.sin(phi)
        rows += [[3 * np.cos(phi), 3 * np.sin(phi), 3 * s, c, t, -3 * s]]
        rows += [[-3 * np.sin(phi), 3 * np.cos(phi), -3 * s, c, t, 3 * s]]
    return model.atoms_from_normals(cloud, np.array(rows[::every]).T)  # type: ignore[arg-type]


@pytest.mark.parametrize("preset", ["config1", "config2"])
def test_fieldmap_matches_exact_sum_per_atom(preset: str, request) -> None:  # type: ignore[no-untyped-def]
    """Issue #18: < 1e-9 rad per atom against the exact element sum, for atoms of both clouds
    drawn as the Monte Carlo draws them and for the thermal tails (max over all of them; the
    exact sum is slow for config I's 194 cylinders, hence few atoms there)."""
    model = request.getfixturevalue("model1" if preset == "config1" else "model2")
    assert model.source("close").method == "fieldmap"
    rng = np.random.default_rng(18)
    n_drawn, every = (4, 2) if preset == "config1" else (40, 1)
    for cloud in ("upper", "lower"):
        for atoms in (model.sample_atoms(cloud, rng, n_drawn), tail_atoms(model, cloud, every)):
            diff = model.source_phase_rad(atoms, "close") - exact_phase(model, atoms)
            assert np.abs(diff).max() < 1e-9


def test_paper_radial_expansion_for_config2(model2: ApparatusModel) -> None:
    """The paper's 2nd-order radial expansion: fine within 5 mm of the axis; for thermal atoms
    the missing r^4 term is ~urad per atom and does not average out (r^4 > 0)."""
    cfg = model2.cfg.model_copy(
        update={"numerics": model2.cfg.numerics.model_copy(update={"gravity_method": "fast"})}
    )
    fast = ApparatusModel(cfg)
    for atoms in cloud_region_atoms(model2, 6):
        diff = fast.source_phase_rad(atoms, "close") - model2.source_phase_rad(atoms, "close")
        assert np.abs(diff).max() < 10e-9
    hot = hot_atoms(model2, 8)[0]
    diff = fast.source_phase_rad(hot, "close") - model2.source_phase_rad(hot, "close")
    assert 1e-8 < np.abs(diff.mean()) < 1e-4


def test_compiled_kernel_equals_numpy_fieldmap(model1: ApparatusModel) -> None:
    """The phase tables drop, per term, at most TOLERANCE_RAD (their bound); the numpy path
    integrates the same map node by node."""
    src = model1.source("close")
    n_terms = len(src.compiled.tables(model1.timing, model1.quadrature, 1.0).terms.m)
    for atoms in [*cloud_region_atoms(model1, 8), *hot_atoms(model1)]:
        numpy_path = potential_phase_rad(
            src.compiled.fmap, atoms, model1.timing, model1.quadrature, model1.m_over_hbar_s_m2
        )
        np.testing.assert_allclose(
            model1.source_phase_rad(atoms, "close"),
            numpy_path,
            rtol=0,
            atol=n_terms * TOLERANCE_RAD,
        )


def test_quadrature_converges(model: ApparatusModel) -> None:
    """Gauss-Legendre per half: the phase settles to < 1e-11 rad by 16 nodes, geometrically."""
    src = model.source("close").compiled
    atoms = [model.nominal_atoms(c) for c in ("upper", "lower")]

    def phi(n: int) -> float:
        quad = Quadrature.mach_zehnder(model.timing.T_s, n)
        up, dw = (
            src.potential_phase_rad(a, model.timing, quad, model.m_over_hbar_s_m2)[0] for a in atoms
        )
        return up - dw

    ref = phi(48)
    errors = [abs(phi(n) - ref) for n in (6, 8, 12, 16)]
    assert errors[-1] < 1e-11
    assert errors[0] > errors[1] > errors[2]


def test_exact_kernel_converges_in_azimuth(model1: ApparatusModel) -> None:
    """The default azimuth node count is converged to round-off at cloud positions."""
    cyl = model1.source("close").cylinders
    z = np.linspace(-0.2, 0.35, 12)
    x, y = np.full(12, 0.02), np.full(12, -0.01)
    default = ExactField(cyl, 6.6743e-11, model1.cfg.numerics.exact_azimuth_nodes)
    fine = ExactField(cyl, 6.6743e-11, 256)
    u = fine.potential(x, y, z)
    assert np.abs(default.potential(x, y, z) - u).max() < 1e-15 * np.abs(u).max()


def test_phase_is_linear_in_G(model2: ApparatusModel) -> None:
    g2 = model2.cfg.constants.G_m3_kg_s2 * 1.001
    m = ApparatusModel(load_apparatus("config2", overrides=[f"constants.G_m3_kg_s2={g2!r}"]))
    assert m.gradiometer_source_phase_rad("close") == pytest.approx(
        1.001 * model2.gradiometer_source_phase_rad("close"), rel=1e-12
    )


def test_phase_size_and_delta_nu0(model: ApparatusModel) -> None:
    """Brief: |Phi| ~ 1.5 rad for both presets; Delta nu_0 zeroes the residual phase."""
    phi = model.gradiometer_source_phase_rad("close")
    assert 1.2 < abs(phi) < 1.7
    up, dw = model.nominal_atoms("upper"), model.nominal_atoms("lower")
    for include_earth in (False, True):
        nu0 = model.delta_nu0_hz("close", include_earth)
        total = (
            model.source_phase_rad(up, "close")
            - model.source_phase_rad(dw, "close")
            + model.compensation_phase_rad(up, nu0)
            - model.compensation_phase_rad(dw, nu0)
        )
        if include_earth:
            total += model.earth_phase_rad(up) - model.earth_phase_rad(dw)
        assert abs(total[0]) < 1e-12


def test_far_position(cfg1: ApparatusConfig, model1: ApparatusModel) -> None:
    assert model1.gradiometer_source_phase_rad("far") == 0.0
    lifted = ApparatusModel(
        load_apparatus(
            "config1",
            overrides=[
                "source_mass.positions.far.removed=false",
                "source_mass.positions.far.dz_m=1.5",
            ],
        )
    )
    far = lifted.gradiometer_source_phase_rad("far")
    close = model1.gradiometer_source_phase_rad("close")
    assert 0 < abs(far) < 0.1 * abs(close)


def test_k_reversal_shares_the_field_and_flips_the_phase(model1: ApparatusModel) -> None:
    """k -> -k flips the source phase; the recoil now goes down, which changes it at the
    v_rec / v0 ~ 1 % level (and the gradient term by v_rec T / d ~ 2 %), not more."""
    down = model1.for_k_sign(-1)
    assert down.source("close") is model1.source("close")
    assert down.for_k_sign(1) is model1 and down.family is model1.family
    with pytest.raises(ValueError, match="already has a model for k_sign = -1"):
        ApparatusModel(down.cfg, model1.family)
    up_phi = model1.gradiometer_source_phase_rad("close")
    down_phi = down.gradiometer_source_phase_rad("close")
    assert down_phi == pytest.approx(-up_phi, rel=0.05)
    assert down_phi != pytest.approx(-up_phi, rel=1e-4)
