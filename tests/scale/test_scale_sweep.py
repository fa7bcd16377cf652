"""Sweeps: designs, per-point models, Parquet fragments, and resuming after a kill."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from analysis.executor import InlineExecutor
from analysis.fragments import FragmentStore, ManifestMismatchError
from analysis.model.sweep import Axis, Sweep, SweepSettings, factorial, latin_hypercube
from gctl.config import ApparatusConfig

GCTL = str(Path(sys.executable).with_name("gctl"))


def test_axis_specs() -> None:
    assert Axis.parse("clouds.sigma_vr_m_s=14e-3:26e-3:5") == Axis(
        "clouds.sigma_vr_m_s", 0.014, 0.026, 5
    )
    assert Axis.parse("interferometer.T_s=0.1:0.2").n is None
    for bad in ("clouds.sigma_r_m", "x=1", "x=a:b:3", "x=1:2:0"):
        with pytest.raises(ValueError):
            Axis.parse(bad)


def test_factorial_and_latin_hypercube() -> None:
    axes = [Axis("a", 0.0, 1.0, 3), Axis("b", 10.0, 20.0, 2)]
    pts = factorial(axes)
    assert pts.shape == (6, 2)
    assert pts[:, 0].tolist() == [0.0, 0.0, 0.5, 0.5, 1.0, 1.0]  # first axis slowest
    lhs = latin_hypercube(axes, 8, seed=1)
    assert lhs.shape == (8, 2)
    for j, a in enumerate(axes):  # one point per stratum of every axis
        strata = np.floor((lhs[:, j] - a.low) / (a.high - a.low) * 8)
        assert sorted(strata.tolist()) == list(range(8))
    assert np.array_equal(lhs, latin_hypercube(axes, 8, seed=1))


def test_bad_design_points_fail_before_any_work(cfg2: ApparatusConfig) -> None:
    with pytest.raises(ValueError, match="sigma_r_m"):
        Sweep.create(cfg2, [Axis("clouds.sigma_r_m", 0.0, 0.2, 3)])
    with pytest.raises(ValueError, match="unknown field"):
        Sweep.create(cfg2, [Axis("clouds.nope", 0.0, 1.0, 2)])


def _rows(sweep: Sweep) -> dict[int, dict[str, object]]:
    out = {}
    for cols in InlineExecutor().map([job for _, job in sweep.jobs()]):
        for k, point in enumerate(cols["point"]):
            out[point] = {name: v[k] for name, v in cols.items() if name != "task"}
    return out


def test_non_cloud_fields_get_their_own_model(cfg2: ApparatusConfig) -> None:
    """T changes the signal and Delta nu_0; a cloud width changes neither."""
    axes = [
        Axis.parse("interferometer.T_s=0.15:0.16:2"),
        Axis.parse("clouds.sigma_r_m=2e-3:4e-3:2"),
    ]
    rows = _rows(Sweep.create(cfg2, axes, settings=SweepSettings(n_atoms=20, magnetic=True)))
    phi = [rows[i]["phi_rad"] for i in range(4)]
    nu0 = [rows[i]["delta_nu0_hz"] for i in range(4)]
    assert phi[0] == phi[1] != phi[2] == phi[3] and nu0[0] == nu0[1] != nu0[2]
    assert all(r["phi_b_se_rad"] > 0 for r in rows.values())  # type: ignore[operator]


def test_fragments_resume_and_refuse_another_sweep(tmp_path: Path, cfg2: ApparatusConfig) -> None:
    sweep = Sweep.create(
        cfg2,
        [Axis.parse("clouds.sigma_vr_m_s=14e-3:26e-3:5")],
        settings=SweepSettings(20),
        chunk_size=2,
    )
    store = FragmentStore(tmp_path / "s.parquet", sweep.manifest())
    jobs = sweep.jobs()
    for t, job in jobs[:2]:
        store.write(t, job())
    assert store.done() == {0, 1}
    again = FragmentStore(tmp_path / "s.parquet", sweep.manifest())
    rest = sweep.jobs(again.done())
    assert [t for t, _ in rest] == [2]
    for t, job in rest:
        again.write(t, job())
    table = pq.read_table(tmp_path / "s.parquet").sort_by("point")
    assert table.column("point").to_pylist() == list(range(5))
    other = Sweep.create(cfg2, [Axis.parse("clouds.sigma_vr_m_s=14e-3:26e-3:4")])
    with pytest.raises(ManifestMismatchError):
        FragmentStore(tmp_path / "s.parquet", other.manifest())


def test_cli_sweep_resumes_after_a_kill(tmp_path: Path, cfg2: ApparatusConfig) -> None:
    """SIGKILL a running sweep, run it again: only the missing fragments are computed, and the
    result is the uninterrupted one."""
    out = tmp_path / "kill.parquet"
    grid = [
        "--grid",
        "clouds.sigma_vr_m_s=14e-3:26e-3:6",
        "--grid",
        "clouds.lower.x_m=-1e-3:1e-3:5",
    ]
    argv = [GCTL, "model", "sweep", "--preset", "config2", *grid, "--atoms", "2000"]
    argv += ["--chunk", "1", "--workers", "1", "--out", str(out)]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            if out.is_dir() and len(list(out.glob("part-*.parquet"))) >= 3:
                os.kill(proc.pid, signal.SIGKILL)
                break
            time.sleep(0.02)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
    done = len(list(out.glob("part-*.parquet")))
    assert 3 <= done < 30, "the sweep should have been killed part-way"
    again = subprocess.run([*argv, "--json"], capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr
    assert f'"resumed": {done}' in again.stdout and f'"computed": {30 - done}' in again.stdout
    table = pq.read_table(out).sort_by("point")
    axes = [Axis.parse(g) for g in grid[1::2]]
    ref = _rows(Sweep.create(cfg2, axes, settings=SweepSettings(2000), chunk_size=7))
    got = {r["point"]: {k: v for k, v in r.items() if k != "task"} for r in table.to_pylist()}
    assert got == ref
