"""Throughput of a sweep of short cases: in-process, and a local Dask cluster of 1 and 2 workers.

Each case is a real FiPy solver run (a 1D shear mode, 32 cells, s = 30: about 0.1-0.2 s of
solver time).  Printed: cases per second for each mode and the 2-worker / 1-worker ratio
(measured in this run).  The cluster start-up is timed separately, not in the throughput.

    python benchmarks/bench_sweep.py [--cases N] [--runner solver|linear]
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("FIPY_SOLVERS", "scipy")

CASE = """[material]
alpha = 0.9
phi = 0.1
[domain]
dimension = 1
length = 2.0
length_unit = "L_perp"
cells = 32
[initial]
kind = "shear"
amplitude = 1e-3
[stop]
scaled_time = 30.0
[output]
diagnostics_every = 1
vtk = false
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=16, help="cases per sweep (default 16)")
    ap.add_argument("--runner", default="solver")
    a = ap.parse_args()
    from granhydro.sweep import dask_client, run_sweep

    n = a.cases
    vary = [f"material.alpha=0.6:0.95:{n}"]
    print(f"sweep of {n} short cases (runner {a.runner}: 1D shear mode, 32 cells, s = 30); {os.cpu_count()} CPUs here")
    rates = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, workers in (("in-process", 0), ("dask 1 worker", 1), ("dask 2 workers", 2)):
            t0 = time.perf_counter()
            with dask_client(workers=workers) as client:
                t_start = time.perf_counter() - t0
                if client is not None:  # warm the workers (imports: FiPy, scipy) outside the timing
                    client.run(lambda: __import__("granhydro.solver"))
                t1 = time.perf_counter()
                res = run_sweep(CASE, vary, Path(tmp) / label.replace(" ", "_"), a.runner, client,
                                progress=False, summary=False)
                dt = time.perf_counter() - t1
            assert res.counts.get("done") == n, res.counts
            rates[workers] = n / dt
            print(f"  {label:15s}: {n} cases in {dt:6.2f} s = {n / dt:6.2f} cases/s   (cluster start {t_start:.2f} s)")
    print(f"  ratio 2 workers / 1 worker: {rates[2] / rates[1]:.2f}x ; 1 worker / in-process: {rates[1] / rates[0]:.2f}x")


if __name__ == "__main__":
    main()
