"""Per-atom gravity phase of the source mass: the field map's phase tables vs main's kernel and
vs the exact element-by-element sum.

Run: .venv/bin/python benchmarks/bench_model.py [--atoms N] [--exact-atoms N] [--rounds R]
For config I (192 disks + platform) and config II it prints, on one core (numba, no threads):
atoms/s of the default kernel (analysis.model.kernels) and of main's kernel before issue #18
target 5 (benchmarks/_gravity_baseline.py: quadrature loop over main's map), per CPU second of
this process (so other processes sharing the core do not count), timed interleaved in one
process (median of R rounds) and their ratio; and the largest error of both against the
exact element sum over atoms of both clouds drawn as the Monte Carlo draws them plus the
thermal tails of tests/model/test_apparatus.py. Targets (issue #18): >= 1.5 M atoms/s per
core and < 1e-9 rad per atom.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).parents[1] / "tests" / "model"))

from _gravity_baseline import BaselineKernel
from test_apparatus import tail_atoms

from analysis.model.apparatus import ApparatusModel
from analysis.model.fieldmap import FieldMap
from analysis.model.interferometer import potential_phase_rad
from analysis.model.trajectories import Atoms
from gctl.config import load_apparatus


def _concat(parts: list[Atoms]) -> Atoms:
    fields = ("x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s")
    return Atoms(*(np.concatenate([getattr(p, f) for p in parts]) for f in fields))


def bench_preset(preset: str, n_atoms: int, n_exact: int, rounds: int) -> str:
    model = ApparatusModel(load_apparatus(preset))
    t0 = time.perf_counter()
    src = model.source("close")
    build_s = time.perf_counter() - t0
    assert src is not None and src.compiled is not None
    lo, hi = model._trajectory_range_m()
    base = BaselineKernel(FieldMap.build(src.exact, lo, hi, order=3, r_max_m=0.01))
    args = (model.timing, model.quadrature, model.m_over_hbar_s_m2)
    rng = np.random.default_rng(0)
    atoms = _concat([model.sample_atoms(c, rng, n_atoms // 2) for c in ("upper", "lower")])
    t0 = time.perf_counter()
    src.compiled.potential_phase_rad(atoms, *args)  # cells built (and code loaded) here
    first_s = time.perf_counter() - t0
    base.potential_phase_rad(atoms, *args)
    new_t, old_t = [], []  # CPU seconds of this process (one thread): the core's own time
    for _ in range(rounds):
        t0 = time.process_time()
        src.compiled.potential_phase_rad(atoms, *args)
        t1 = time.process_time()
        base.potential_phase_rad(atoms, *args)
        new_t.append(t1 - t0)
        old_t.append(time.process_time() - t1)
    ratio = float(np.median(np.array(old_t) / np.array(new_t)))
    probe = _concat(
        [model.sample_atoms(c, rng, n_exact) for c in ("upper", "lower")]
        + [tail_atoms(model, c) for c in ("upper", "lower")]
    )
    t0 = time.perf_counter()
    exact = potential_phase_rad(src.exact, probe, *args)
    exact_rate = len(probe) / (time.perf_counter() - t0)
    err_new = np.abs(src.compiled.potential_phase_rad(probe, *args) - exact).max()
    err_old = np.abs(base.potential_phase_rad(probe, *args) - exact).max()
    return (
        f"{preset:8s} {len(src.cylinders):8d} {len(atoms) / np.median(new_t):12.3g} "
        f"{len(atoms) / np.median(old_t):12.3g} {ratio:6.2f}x {err_new:10.2g} {err_old:10.2g} "
        f"{len(probe):6d} {exact_rate:8.0f} {build_s:7.2f} s {first_s:6.2f} s"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--atoms", type=int, default=200_000, help="atoms per timed run")
    parser.add_argument("--exact-atoms", type=int, default=100, help="drawn atoms per cloud")
    parser.add_argument("--rounds", type=int, default=7, help="interleaved timing rounds")
    args = parser.parse_args()
    print(
        f"{'preset':8s} {'elements':>8s} {'atoms/s':>12s} {'main atoms/s':>12s} {'ratio':>7s} "
        f"{'max err':>10s} {'main err':>10s} {'probes':>6s} {'exact/s':>8s} "
        f"{'source':>9s} {'1st call':>8s}"
    )
    for preset in ("config1", "config2"):
        print(bench_preset(preset, args.atoms, args.exact_atoms, args.rounds), flush=True)


if __name__ == "__main__":
    main()
