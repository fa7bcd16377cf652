"""Requirements flow-down (analysis.budget.requirements, gctl model requirements)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from analysis.budget.requirements import allocate
from analysis.budget.terms import Budget, Term


def test_equal_allocation_by_hand() -> None:
    """Terms 8, 6, 1 ppm (no capability) to a 5 ppm target: 1 ppm stays, the two others get
    a = sqrt((25 - 1) / 2) = sqrt(12) ppm each (the rule's closed form)."""
    terms = tuple(Term(n, "g", "u", 0.0, 1.0, c * 1e-6) for n, c in (("a", 8), ("b", 6), ("c", 1)))
    alloc = allocate(Budget(terms), 5e-6)
    got = {r.term.name: r.needed_sigma for r in alloc.requirements}
    assert got["a"] == pytest.approx(math.sqrt(12) / 8, rel=1e-9, abs=0)
    assert got["b"] == pytest.approx(math.sqrt(12) / 6, rel=1e-9, abs=0)
    assert got["c"] == 1.0
    assert alloc.allocated_rel == pytest.approx(5e-6, rel=1e-9, abs=0)
    assert alloc.feasible


def test_a_floor_holds_a_term_at_todays_metrology() -> None:
    """A CMM-limited term (0.5 um today) of 10 ppm at 5 um cannot go below 1 ppm: to 1.2 ppm
    (equal shares 0.85 ppm) it is held there, the other takes the rest, sqrt(1.44 - 1) ppm."""
    a = Term("W: radii", "source mass", "m", float("nan"), 5e-6, 2.0)  # 10 ppm
    b = Term("b", "g", "u", 0.0, 1.0, 9e-6)
    alloc = allocate(Budget((a, b)), 1.2e-6)
    got = {r.term.name: r for r in alloc.requirements}
    assert got["W: radii"].needed_sigma == pytest.approx(0.5e-6, rel=1e-9, abs=0)
    assert got["W: radii"].status == "at today's limit"
    assert got["b"].needed_sigma == pytest.approx(math.sqrt(0.44) / 9, rel=1e-6, abs=0)
    assert alloc.feasible
    assert not allocate(Budget((a, b)), 0.5e-6).feasible


@pytest.mark.parametrize("preset", ["config1-design", "config2-design"])
def test_requirements_cli(preset: str) -> None:
    """`gctl model requirements --target-ppm 10 --json` through the real CLI, both designs."""
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "gctl",
            "model",
            "requirements",
            "--preset",
            preset,
            "--target-ppm",
            "10",
            "--model-atoms",
            "400",
            "--json",
        ],
        capture_output=True,
        text=True,
        check=True,
        timeout=600,
    )
    doc = json.loads(out.stdout)
    assert doc["target_ppm"] == 10 and doc["stated_total_ppm"] > 10
    # the default plan's measurement, k_eff reversed: the pulse's eddy currents (1596 and
    # 21 580 ppm on one direction) are left at their two directions' residual (docs/budget.md)
    assert doc["k_signs"] == [1, -1]
    eddy = next(t for t in doc["terms"] if t["term"] == "magnetic: short-coil eddy currents")
    assert eddy["stated_ppm"] < 100.0
    names = {t["term"] for t in doc["terms"]}
    assert {"metrology: length scale", "weighing calibration"} <= names
    if doc["feasible"]:
        assert doc["allocated_total_ppm"] == pytest.approx(10, rel=1e-6)
    else:
        assert doc["allocated_total_ppm"] == pytest.approx(doc["floor_total_ppm"])
        assert doc["floor_total_ppm"] > 10
    assert all(t["needed_sigma"] <= t["stated_sigma"] * (1 + 1e-12) for t in doc["terms"])


def test_requirements_cli_refuses_a_bad_target() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "gctl", "model", "requirements", "--target-ppm", "-1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
