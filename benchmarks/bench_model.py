"""Per-atom gradiometer-phase throughput: field map (default) vs exact element-by-element sum.

Run: .venv/bin/python benchmarks/bench_model.py [--atoms N]
Prints atoms per second on one core for config I (192 disks + platform) and config II, and the
ratio against the exact sum measured in the same process. Target: >= 200,000 atoms/s with the
field map for both configurations (issue #2).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from analysis.model.apparatus import ApparatusModel
from analysis.model.interferometer import potential_phase_rad
from gctl.config import load_apparatus


def rate(fn, n_atoms: int, repeat: int = 3) -> float:  # type: ignore[no-untyped-def]
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return n_atoms / best


def bench_preset(preset: str, n_map: int, n_exact: int) -> str:
    model = ApparatusModel(load_apparatus(preset))
    t0 = time.perf_counter()
    src = model.source("close")
    build_s = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    atoms = model.sample_atoms("upper", rng, n_map)
    few = model.sample_atoms("upper", rng, n_exact)
    model.source_phase_rad(few, "close")  # compile outside the timing

    def fieldmap() -> None:
        model.source_phase_rad(atoms, "close")

    def exact() -> None:
        potential_phase_rad(src.exact, few, model.timing, model.quadrature, model.m_over_hbar_s_m2)

    r_map = rate(fieldmap, n_map)
    r_exact = rate(exact, n_exact, repeat=1)
    return (
        f"{preset:8s} {len(src.cylinders):8d} {r_map:12.0f} {r_exact:14.0f} "
        f"{r_map / r_exact:8.0f}x  {build_s:.2f} s"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--atoms", type=int, default=200_000, help="atoms per field-map run")
    parser.add_argument("--exact-atoms", type=int, default=200, help="atoms per exact run")
    args = parser.parse_args()
    print(
        f"{'preset':8s} {'elements':>8s} {'map atoms/s':>12s} {'exact atoms/s':>14s} "
        f"{'ratio':>8s}  map build"
    )
    for preset in ("config1", "config2"):
        print(bench_preset(preset, args.atoms, args.exact_atoms))


if __name__ == "__main__":
    main()
