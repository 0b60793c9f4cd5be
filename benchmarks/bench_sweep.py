"""Sweep throughput with 1 and 2 Dask workers (an 8-run grid of the two-link, 10 s runs).

Usage: python benchmarks/bench_sweep.py. Prints runs per second for each worker count, with and
without the cluster's start-up, and the ratio. A measurement, not a test.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from smc_pin.apps.sweep import parse_grid, plan_runs, sweep

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "two_link.yaml"


def measure(workers: int) -> tuple[float, float]:
    runs = plan_runs(parse_grid(["controller.psi=10,15,20,25", "observer.k=5,10"]), {}, 0)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        rows, _ = sweep(CONFIG, runs, Path(tmp), workers=workers, progress=False,
                        echo=lambda s: None)  # fmt: skip
        total = time.perf_counter() - start
    work = sum(r["run_wall_time_s"] for r in rows) / workers  # time the workers were busy
    assert len(rows) == 8 and not any(r["error"] for r in rows)
    return len(rows) / total, len(rows) / work


if __name__ == "__main__":
    one, two = measure(1), measure(2)
    print(f"{'workers':>8s} {'runs/s (wall)':>14s} {'runs/s (busy)':>14s}")
    print(f"{1:8d} {one[0]:14.3f} {one[1]:14.3f}")
    print(f"{2:8d} {two[0]:14.3f} {two[1]:14.3f}")
    print(f"throughput ratio 2 / 1 workers: {two[0] / one[0]:.2f} (wall, with cluster start-up)")
