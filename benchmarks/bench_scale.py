"""Scale-out: `gctl model tables` on 1 and 2 local workers and on a 2-worker Dask LocalCluster,
and a 5^5 factorial sweep that is killed and resumed.

Run: .venv/bin/python benchmarks/bench_scale.py [--preset config2] [--atoms 1000] [--seeds 4]
     [--sweep-atoms 1000] [--kill-at 60] [--no-sweep]
Tables: the whole command (optimizers and Monte Carlo, executor start-up included) for one
configuration; scaling efficiency = T(1 worker) / (2 T(2 workers)), target >= 80 %; the three
results must be identical bit for bit. Sweep: `gctl model sweep` over five cloud fields, 5 values
each (3125 points, 1000 atoms per cloud, 2 workers, 125 fragments), SIGKILLed once --kill-at
fragments are written, then run again: it resumes from the fragments written and completes. On
a shared 2-core machine the figures depend on the other jobs (the load average is printed).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pyarrow.parquet as pq

from gctl.cli.model_studies import PRELOAD, run_tables
from gctl.config import load_apparatus
from gctl.config.montecarlo import MonteCarloSettings
from gctl.executor import import_modules, make_executor

GCTL = str(Path(sys.executable).with_name("gctl"))
AXES = (
    "clouds.sigma_vr_m_s=14e-3:26e-3:5",
    "clouds.sigma_r_m=2e-3:4e-3:5",
    "clouds.lower.z_m=-2e-4:2e-4:5",
    "clouds.upper.vz_m_s=-2e-4:2e-4:5",
    "clouds.lower.x_m=-1e-3:1e-3:5",
)


def time_tables(preset: str, settings: MonteCarloSettings) -> None:
    cfg = load_apparatus(preset)
    import_modules(PRELOAD)  # as the workers do at start: imports are start-up, here as there
    runs = {"1 local worker": ("local", 1), "2 local workers": ("local", 2)}
    runs["2 Dask workers"] = ("dask-local", 2)
    seconds, startup, tables = {}, {}, {}
    for label, (kind, workers) in runs.items():
        t0 = time.perf_counter()
        with (
            make_executor(kind, workers, preload=PRELOAD) as ex,
            contextlib.redirect_stderr(io.StringIO()),
        ):
            ex.wait_ready()
            t1 = time.perf_counter()
            tables[label] = run_tables(cfg, settings, "config", preset, ex).tables()
        seconds[label] = time.perf_counter() - t1
        startup[label] = t1 - t0
    one = seconds["1 local worker"]
    print(f"Tables 1, 4, {6 if preset == 'config2' else 5}, 7 for {preset} "
          f"({settings.n_atoms} atoms/cloud, {settings.n_seeds} seeds):")  # fmt: skip
    print("  " + "  ".join(f"{label:>16s}" for label in seconds))
    print("  " + "  ".join(f"{s:15.1f}s" for s in seconds.values()))
    print(
        "  " + "  ".join(f"{one / (2 * s) if '2' in k else 1.0:15.0%} " for k, s in seconds.items())
    )
    print("  " + "  ".join(f"{s:9.1f}s start" for s in startup.values()) + "  (not in the above)")
    same = all(t == tables["1 local worker"] for t in tables.values())
    print(f"  scaling efficiency at 2 workers (target >= 80 %); results identical: {same}")
    print(f"  load average at the end: {os.getloadavg()[0]:.1f} (other jobs share the CPUs)")


def sweep(atoms: int, kill_at: int) -> None:
    out = Path(tempfile.mkdtemp(prefix="bench-sweep-")) / "sweep.parquet"
    argv = [GCTL, "model", "sweep", "--preset", "config2", "--atoms", str(atoms), "--workers", "2"]
    argv += [a for axis in AXES for a in ("--grid", axis)] + ["--out", str(out), "--json"]
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        while proc.poll() is None and len(list(out.glob("part-*.parquet"))) < kill_at:
            time.sleep(0.05)
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)  # the pool's workers see their parent gone, exit
        proc.wait()
    t1 = time.perf_counter()
    killed = len(list(out.glob("part-*.parquet")))
    done = subprocess.run(argv, capture_output=True, text=True, check=True)
    t2 = time.perf_counter()
    summary = json.loads(done.stdout)
    rows = pq.read_table(out).num_rows
    print(
        f"Sweep 5^5 = {summary['points']} points at {atoms} atoms/cloud, 2 workers: SIGKILLed "
        f"after {t1 - t0:.0f} s with {killed}/{summary['fragments']} fragments, resumed "
        f"({summary['resumed']} skipped, {summary['computed']} computed) in {t2 - t1:.0f} s; "
        f"{rows} rows, {rows / (t2 - t0):.0f} points/s overall; {out}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="config2")
    parser.add_argument("--atoms", type=int, default=1000)
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--sweep-atoms", type=int, default=1000)
    parser.add_argument("--kill-at", type=int, default=60, help="fragments before the kill")
    parser.add_argument("--no-sweep", action="store_true")
    args = parser.parse_args()
    time_tables(args.preset, MonteCarloSettings(n_atoms=args.atoms, n_seeds=args.seeds))
    if not args.no_sweep:
        sweep(args.sweep_atoms, args.kill_at)


if __name__ == "__main__":
    main()
