"""The G budget (analysis.budget): each formula against an independent result."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from analysis.budget.source_mass import CopyPhases
from analysis.budget.terms import Budget, Term
from analysis.model.apparatus import ApparatusModel
from analysis.model.fringe import FringeModel, OpticsState, response_factor
from analysis.model.trajectories import Atoms
from gctl.config import load_apparatus
from gctl.config.schema import ApparatusConfig, Correlation


def _optics(cfg: ApparatusConfig, **kw: object) -> ApparatusConfig:
    o = cfg.optics.model_copy(update={"enabled": True, **kw})
    return cfg.model_copy(update={"optics": o})


def _atoms(n: int, seed: int = 0) -> Atoms:
    rng = np.random.default_rng(seed)
    r = rng.normal(0, 3e-3, (3, n))
    v = rng.normal(0, 2e-2, (3, n))
    return Atoms(r[0], r[1], r[2], v[0], v[1], 2.6 + 3e-3 * v[2])


def test_correlated_terms_combine_with_their_covariance() -> None:
    """Two correlated terms: c1^2 + c2^2 + 2 rho c1 c2 (by hand), a copy set adds in quadrature."""
    a = Term("a", "g", "m", 0.0, 2.0, 3e-6)
    b = Term("b", "g", "m", 0.0, 1.0, -4e-6)
    c = Term("c", "g", "rel", 0.0, 1.0, 12e-6, copies=5, curvature_rel=5e-6)
    budget = Budget((a, b, c), (Correlation(a="a", b="b", rho=0.5),))
    expected = math.sqrt(6e-6**2 + 4e-6**2 + 2 * 0.5 * 6e-6 * -4e-6 + 12e-6**2 + 5e-6**2)
    assert budget.total_rel == pytest.approx(expected, rel=1e-12, abs=0)
    assert budget.quadrature_rel == pytest.approx(math.sqrt(36 + 16 + 144 + 25) * 1e-6)
    assert [t.name for t in budget.sorted()] == ["c", "a", "b"]


def test_closing_paths_match_the_matrix_product(cfg2: ApparatusConfig) -> None:
    """Each atom's C (FringeModel.amplitude, pulses only) equals the two closing paths of the
    2x2 propagators (g->e->g->e and g->g->e->e), built here from the rotating-wave Hamiltonian
    by scipy's expm, with the atom's Rabi frequency at each pulse and its Doppler detuning."""
    from scipy.linalg import expm

    cfg = _optics(cfg2, opposite_k=False, wavefront=False, rotation=False, apertures=False)
    o, T, k = cfg.optics, cfg.interferometer.T_s, cfg.k_eff_rad_m
    a = _atoms(6, seed=3)
    a = Atoms(a.x_m, a.y_m, a.z_m, a.vx_m_s, a.vy_m_s, cfg.v0_m_s + (a.vz_m_s - 2.6) * 3)
    got = FringeModel(cfg, 1).amplitude(a, OpticsState.of(o))
    taus = (o.pi2_duration_s, o.pi_duration_s, o.pi2_duration_s)
    for i in range(6):
        d = k * (a.vz_m_s[i] - cfg.v0_m_s)
        us = []
        for j, t in enumerate((0.0, T, 2 * T)):
            r2 = (a.x_m[i] + a.vx_m_s[i] * t) ** 2 + (a.y_m[i] + a.vy_m_s[i] * t) ** 2
            om = np.pi / o.pi_duration_s * np.exp(-2 * r2 / o.beam_waist_m**2)
            h = 0.5 * np.array([[-d, om], [om, d]])
            dark = np.diag([np.exp(-0.25j * d * taus[j]), np.exp(0.25j * d * taus[j])])
            us.append(dark @ expm(-1j * h * taus[j]) @ dark)
        path_a = us[2][1, 0] * us[1][0, 1] * us[0][1, 0]
        path_b = us[2][1, 1] * us[1][1, 0] * us[0][0, 0]
        assert got[i] == pytest.approx(2 * path_a * np.conj(path_b), abs=1e-12)
    assert np.std(np.abs(got)) > 0.01  # the atoms differ: the test sees the dependences


def test_ideal_pulses_give_the_ideal_fringe(cfg2: ApparatusConfig) -> None:
    """On resonance on the axis of a wide beam: C = -1/2 for every atom (pi/2, pi, pi/2)."""
    cfg = _optics(cfg2, opposite_k=False, wavefront=False, rotation=False, apertures=False)
    fm = FringeModel(cfg, 1)
    atoms = Atoms(*(np.zeros(3) for _ in range(5)), np.full(3, cfg.v0_m_s))
    amp = fm.amplitude(atoms, OpticsState.of(cfg.optics))
    assert amp == pytest.approx(np.full(3, -0.5), abs=1e-12)
    t = cfg.optics.pi2_duration_s / cfg.interferometer.T_s
    assert response_factor(cfg, cfg.optics.pi2_duration_s) == pytest.approx(1 + 0.2732395 * t)


def test_wavefront_and_coriolis_phases_are_the_closed_forms(cfg2: ApparatusConfig) -> None:
    """Wavefront k v_r^2 T^2 / R; Coriolis 2 k (Omega x v)_z T^2 with Omega along north = x."""
    cfg = _optics(cfg2, finite_pulses=False, apertures=False, rotation_compensation=False)
    fm = FringeModel(cfg, 1)
    a = _atoms(50)
    k, T = cfg.k_eff_rad_m, cfg.interferometer.T_s
    state = OpticsState.of(cfg.optics)
    omega_n = 7.2921150e-5 * math.cos(math.radians(cfg.optics.latitude_deg))
    expected = k * (a.vx_m_s**2 + a.vy_m_s**2) * T**2 * cfg.optics.wavefront_curvature_1_m
    expected = expected + 2 * k * omega_n * a.vy_m_s * T**2
    got = np.angle(fm.amplitude(a, state))
    assert np.angle(np.exp(1j * (got - expected))) == pytest.approx(np.zeros(50), abs=1e-9)


def test_apertures_cut_the_atoms_that_leave(cfg2: ApparatusConfig) -> None:
    cfg = _optics(cfg2, finite_pulses=False, wavefront=False, rotation=False)
    fm = FringeModel(cfg, 1)
    t_det = 2 * cfg.interferometer.T_s + cfg.optics.detection_delay_s
    vx = np.array([0.0, 0.019 / t_det, 0.021 / t_det])
    z = np.zeros(3)
    amp = fm.amplitude(Atoms(z, z, z, vx, z, z + cfg.v0_m_s), OpticsState.of(cfg.optics))
    assert np.abs(amp) == pytest.approx([1.0, 1.0, 0.0])


@pytest.mark.parametrize("preset", ["config1", "config2"])
def test_copy_phases_sum_to_the_model_signal(preset: str) -> None:
    """sum_j Phi_j (per-cylinder sums) = the model's single-particle Phi (its element sum)."""
    cfg = load_apparatus(preset)
    exact = cfg.model_copy(
        update={"numerics": cfg.numerics.model_copy(update={"gravity_method": "exact"})}
    )
    model = ApparatusModel(exact)
    cp = CopyPhases(model)
    phi = model.gradiometer_source_phase_rad("close") - model.gradiometer_source_phase_rad("far")
    assert cp.signal().sum() == pytest.approx(phi, rel=1e-10)


def test_height_slopes_sum_to_the_config_derivative(cfg2: ApparatusConfig) -> None:
    """Every ring's height moved at once (centres kept, the barycentre unchanged by symmetry)
    equals the sum of the per-copy height slopes."""
    h = 1e-5

    def signal(dh: float) -> float:
        el = cfg2.source_mass.elements[0]
        el = el.model_copy(update={"height_m": el.height_m + dh})
        sm = cfg2.source_mass.model_copy(update={"elements": [el]})
        num = cfg2.numerics.model_copy(update={"gravity_method": "exact"})
        m = ApparatusModel(cfg2.model_copy(update={"source_mass": sm, "numerics": num}))
        return m.gradiometer_source_phase_rad("close")

    config_slope = (signal(h) - signal(-h)) / (2 * h)
    cp = CopyPhases(ApparatusModel(cfg2))
    assert cp.slope("height").sum() == pytest.approx(config_slope, rel=1e-6)


def test_model_budget_cli_lists_every_term() -> None:
    """`gctl model budget --json` through the real CLI: all groups, totals consistent."""
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "gctl",
            "model",
            "budget",
            "--preset",
            "config2",
            "--model-atoms",
            "2000",
            "--set",
            "optics.enabled=true",
            "--one-direction",
            "--json",
        ],
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    )
    data = json.loads(out.stdout)
    assert data["k_signs"] == [1]
    groups = {t["group"] for t in data["budget"]}
    assert {
        "clouds",
        "source mass",
        "optics",
        "magnetic",
        "frequency",
        "estimator",
        "Monte Carlo",
    } <= groups
    rss = math.sqrt(sum(t["contribution_ppm"] ** 2 for t in data["budget"]))
    assert rss == pytest.approx(data["budget_quadrature_ppm"], rel=1e-9)
    assert data["budget_sys_ppm"] > rss  # the stated z_up ~ z_dw correlation adds (same sign)
    assert data["optics_correction_ppm"] > 50  # the detected fringe's velocity selection
    corr = data["metrology_correlations"]  # the sources' terms are the covariance's total
    assert corr["sys_ppm"] == pytest.approx(data["budget_sys_ppm"], rel=1e-9)
    sm = [
        t["contribution_ppm"]
        for t in data["budget"]
        if t["group"] == "source mass" and "gradient" not in t["term"]
    ]
    assert math.sqrt(sum(c * c for c in sm)) == pytest.approx(corr["source_mass_ppm"], rel=1e-6)
    # config2's stacked rings: the stacking and the kept masses make the effects partly cancel
    assert corr["source_mass_ppm"] < 0.9 * corr["source_mass_independent_ppm"]
    # the pulse's eddy currents in the Cu rings: uncorrected, one modelled delta_e as sigma,
    # the largest term on one direction (docs/physics.md), with its conductivities' source
    eddy = next(t for t in data["budget"] if t["term"] == "magnetic: short-coil eddy currents")
    assert (eddy["value"], eddy["sigma"], eddy["unit"]) == (0.0, 1.0, "model")
    assert eddy["contribution_ppm"] == max(t["contribution_ppm"] for t in data["budget"])
    n = len(corr["lines"])
    assert n > 3 and all(corr["correlation"][i][i] == pytest.approx(1.0) for i in range(n))
    assert "conductivity" in eddy["note"]


def test_a_bad_conductivity_and_the_published_magia_preset_through_the_cli() -> None:
    """A negative conductivity is one line, exit 2, and so is a material left without one (a
    --set of one material replaces the stated table); --preset magia2014-published is a preset
    (its apogees at the published -150.5 / +177.5 mm, Delta_t 6 ms)."""

    def gctl(*argv: str) -> subprocess.CompletedProcess[str]:
        cmd = [sys.executable, "-m", "gctl", *argv]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=300)

    sigma = [f"tolerances.conductivity_s_m.{m}=1e6" for m in ("aluminium", "stainless steel 316L")]
    sets = [
        a for s in (*sigma, "tolerances.conductivity_s_m.tungsten alloy=-1") for a in ("--set", s)
    ]
    bad = gctl("model", "budget", *sets, "--json")
    assert bad.returncode == 2 and bad.stdout == ""
    lines = bad.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in bad.stderr
    assert "conductivity_s_m['tungsten alloy'] = -1.0: 0..1e9 S/m" in lines[0]
    missing = gctl("model", "budget", "--set", "tolerances.conductivity_s_m.copper=1", "--json")
    assert missing.returncode == 2
    assert (
        "has no tolerances.conductivity_s_m: state it (0 for an insulating one)" in missing.stderr
    )
    phase = gctl("model", "phase", "--preset", "magia2014-published", "--json")
    assert phase.returncode == 0, phase.stderr
    data = json.loads(phase.stdout)
    assert data["apogee_lower_m"] == pytest.approx(-0.1505, abs=1e-6)
    assert data["apogee_upper_m"] == pytest.approx(0.1775, abs=1e-6)
    assert data["delta_t_s"] == 0.006


def test_analyze_prints_and_writes_the_budget(tmp_path: object) -> None:
    """`gctl analyze LOG --json --plots DIR` on a shipped log: every term, sorted, and the PNG."""
    from pathlib import Path

    log = Path(__file__).parents[1] / "data" / "logs" / "run-start-v2.mcap"
    out = Path(str(tmp_path))
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "gctl",
            "analyze",
            str(log),
            "--model-atoms",
            "500",
            "--json",
            "--plots",
            str(out),
        ],
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    )
    doc = json.loads(proc.stdout)
    (phi,) = doc["phi_r_fc"]  # 4 units: the scatter, 1.2x the fit errors, sets the error
    assert phi["n_units"] == 4 and 0.5 < phi["birge_ratio"] < 2.0
    g = doc["G"]
    ppm = [t["contribution_ppm"] for t in g["budget"]]
    assert ppm == sorted(ppm, reverse=True) and len(ppm) > 30
    assert g["sys_ppm"] == pytest.approx(g["budget_sys_ppm"])
    assert g["radial_gradient_ppm"] > 0
    assert (out / "budget.png").stat().st_size > 10_000


def test_running_g_has_the_optics_correction_too(cfg2: ApparatusConfig) -> None:
    """G without the budget (the running estimate) equals G with it: the optics factor is not
    a budget-only number; it moves G by the printed correction."""
    from analysis.gvalue import AnalysisSettings, CampaignModel, extract_g

    cfg = _optics(cfg2)
    d = {1: (-1.4366, 1e-4, 2.4e7, 7.6e7)}
    full = extract_g(CampaignModel(cfg, AnalysisSettings(model_atoms=2000, budget_atoms=400)), d)
    live = extract_g(CampaignModel(cfg, AnalysisSettings(model_atoms=2000, systematics=False)), d)
    plain = extract_g(CampaignModel(cfg2, AnalysisSettings(model_atoms=2000)), d)
    assert live.G_m3_kg_s2 == pytest.approx(full.G_m3_kg_s2, rel=1e-12, abs=0)
    shift_rel = full.G_m3_kg_s2 / plain.G_m3_kg_s2 - 1
    assert shift_rel == pytest.approx(full.correction_rel, rel=1e-9, abs=0)
    assert full.correction_rel > 50e-6


def test_a_blinded_budget_says_so_on_every_line() -> None:
    from analysis.budget_studies.report import budget_report
    from analysis.gvalue import GResult

    terms = (Term("a", "g", "m", 0.0, 1.0, 2e-6), Term("b", "g", "m", 0.0, 1.0, 1e-6))
    g = GResult(6.67e-11, 1e-4, 2e-6, 6.67e-11, 1.0, 1e-4, -1.0, budget=Budget(terms))
    assert not any(x.startswith("BLINDED") for x in budget_report(g).table_lines())
    blinded = GResult(
        6.67e-11, 1e-4, 2e-6, 6.67e-11, 1.0, 1e-4, -1.0, budget=Budget(terms), blinded=True
    )
    lines = budget_report(blinded).table_lines()
    assert lines and all(x.startswith("BLINDED ") for x in lines)
    assert budget_report(blinded).as_json()["budget_blinded"] is True


def test_the_optics_parts_say_why_they_do_not_add_up() -> None:
    """The correction's parts, each effect alone, are printed with their sum and why it is not
    the total (issue 30: the parts of +318.4 summed to +456.6 with no word why)."""
    from analysis.budget_studies.report import BudgetReport

    parts = {"finite_pulses": 132.0, "opposite_k": 109.5, "wavefront": 25.6, "apertures": 189.5}
    report = BudgetReport([], 300.0, 290.0, 250.0, 390.0, 318.4, parts, None, 0.0)
    lines = report.table_lines()
    assert "  optics correction applied to G: +318.4 ppm (every effect at once)" in lines
    (each,) = [line for line in lines if "each alone" in line]
    assert "their sum +456.6 ppm is not the total" in each and "non-additively" in each
