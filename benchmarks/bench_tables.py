"""Time Tables 5, 6 and 7 (Phi_r and Phi_B sensitivity studies) for both configurations.

Run: .venv/bin/python benchmarks/bench_tables.py [--atoms 1000] [--seeds 4] [--naive-atoms 40]
Default settings of `gctl model tables` (1000 atoms per cloud, moment-matched sampling, 4 seeds
for the resolutions). Target: < 60 s in all on a 2-core machine (issue #3). The baseline is a
naive loop that sends one atom at a time through the same model (source phase, compensation,
magnetic phase), timed on --naive-atoms atoms and extrapolated to the atom-runs the studies made,
measured in the same process.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import analysis.model.sensitivity as sensitivity
from analysis.model.apparatus import ApparatusModel
from analysis.model.montecarlo import reference_detuning_hz
from analysis.model.trajectories import Atoms
from analysis.paper.parameters import paper_parameters, table_for
from gctl.config import load_apparatus
from gctl.config.montecarlo import MonteCarloSettings


class Counter:
    """Wraps sensitivity.cloud_phases to count atom-runs (gravity, and magnetic)."""

    def __init__(self) -> None:
        self.gravity = 0
        self.magnetic = 0
        self._inner = sensitivity.cloud_phases

    def __call__(self, model, cloud, xi, clouds, nu0, magnetic=False):  # type: ignore[no-untyped-def]
        self.gravity += xi.shape[1]
        self.magnetic += xi.shape[1] if magnetic else 0
        return self._inner(model, cloud, xi, clouds, nu0, magnetic)


def naive_seconds_per_atom(model: ApparatusModel, n: int) -> tuple[float, float]:
    """(gravity, magnetic) seconds per atom, one atom per call."""
    rng = np.random.default_rng(1)
    atoms = model.sample_atoms("upper", rng, n)
    nu0 = reference_detuning_hz(model)
    fields = ("x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s")
    singles = [Atoms(*(getattr(atoms, f)[k : k + 1] for f in fields)) for k in range(n)]
    model.source_phase_rad(singles[0], "close")  # compiled outside the timing
    t0 = time.perf_counter()
    for a in singles:
        model.source_phase_rad(a, "close") - model.source_phase_rad(a, "far")
        model.compensation_phase_rad(a, nu0)
    t1 = time.perf_counter()
    for a in singles:
        model.magnetic_phase_rad(a)
    t2 = time.perf_counter()
    return (t1 - t0) / n, (t2 - t1) / n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--atoms", type=int, default=1000)
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--naive-atoms", type=int, default=40)
    args = parser.parse_args()
    settings = MonteCarloSettings(n_atoms=args.atoms, n_seeds=args.seeds)
    counter = Counter()
    sensitivity.cloud_phases = counter  # type: ignore[assignment]
    total = naive_total = 0.0
    print(f"{'preset':8s} {'build s':>8s} {'Phi_r s':>8s} {'Phi_B s':>8s} {'atom-runs':>10s}")
    for preset in ("config1", "config2"):
        t0 = time.perf_counter()
        model = ApparatusModel(load_apparatus(preset))
        model.source("close")
        t1 = time.perf_counter()
        before = (counter.gravity, counter.magnetic)
        sensitivity.sensitivity_study(model, paper_parameters(table_for(model)), settings)
        t2 = time.perf_counter()
        sensitivity.sensitivity_study(model, paper_parameters(3), settings, magnetic=True)
        t3 = time.perf_counter()
        grav, mag = counter.gravity - before[0], counter.magnetic - before[1]
        per_g, per_m = naive_seconds_per_atom(model, args.naive_atoms)
        naive_total += grav * per_g + mag * per_m
        total += t3 - t0
        print(f"{preset:8s} {t1 - t0:8.2f} {t2 - t1:8.2f} {t3 - t2:8.2f} {grav:10d}")
    print(
        f"Tables 5, 6, 7 for both configurations ({args.atoms} atoms/cloud, {args.seeds} seeds): "
        f"{total:.1f} s (target < 60 s); naive per-atom loop, extrapolated: {naive_total:.0f} s; "
        f"ratio {naive_total / total:.0f}x"
    )


if __name__ == "__main__":
    main()
