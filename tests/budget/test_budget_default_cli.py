"""`gctl model budget --json` on the default apparatus, through the real CLI: the design point
(config1-design), with the far-position and air terms listed with their sources."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from gctl.config import load_apparatus

NEW_TERMS = (
    "far position: stroke z",
    "far position: placement x",
    "positioning: repeatability z (close, far)",
    "air: temperature",
    "air: pressure",
    "air: relative humidity",
    "air: CO2 mole fraction",
    "air: CIPM-2007 formula",
    "air: weighing air (buoyancy)",
    "steel carriage: mass",
    "site: tides (gradient over a block)",
    "site: local masses (close/far-correlated gradient)",
    "Earth gradient (through the compensation)",
    "laser frequency (k_eff)",
    "pulse timing (T)",
)


def test_default_budget_is_the_design_point_with_far_and_air_terms() -> None:
    argv = [sys.executable, "-m", "gctl", "model", "budget", "--model-atoms", "2000", "--json"]
    out = subprocess.run(argv, capture_output=True, text=True, check=True, timeout=600)
    data = json.loads(out.stdout)
    design = load_apparatus("config1-design")
    assert data["preset"] == "config1-design"
    assert data["z0_m"] == pytest.approx(design.interferometer.z0_m, rel=1e-12, abs=0)
    # the default plan's measurement: k_eff reversed, where the pulse's eddy currents (1596
    # ppm on one direction: tests/model/test_eddy.py) cancel to about a ppm
    assert data["k_signs"] == [1, -1]
    eddy = next(t for t in data["budget"] if t["term"] == "magnetic: short-coil eddy currents")
    assert 0.1 < eddy["contribution_ppm"] < 5.0
    assert data["budget_sys_ppm"] < 100.0
    rows = {t["term"]: t for t in data["budget"]}
    for name in NEW_TERMS:
        assert rows[name]["sigma"] > 0, name
        assert rows[name]["note"], name  # its source
    groups = {rows[n]["group"] for n in NEW_TERMS}
    assert groups == {"positioning", "air", "source mass", "site", "frequency"}
    # the far stroke: 50 um at -2.8 ppm per 0.1 mm (docs/physics.md, "Far position")
    assert 1.0 < rows["far position: stroke z"]["contribution_ppm"] < 2.0
    assert "far field" in rows["far position: stroke z"]["note"]
    assert 1.0 < rows["air: weighing air (buoyancy)"]["contribution_ppm"] < 5.0
