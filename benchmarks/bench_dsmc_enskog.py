"""The Enskog collision stage of the scene engine on the 2D cluster scene: the engine's stage
(``dsmc.kernels.enskog_stage``, velocity-aware bounds) against the previous compiled stage
(``enskog_stage_threaded`` with the neighbourhood-maximum bound the engine built before) and the numpy
path, in one run (printed, not asserted).

For each N: collisions per CPU second of a whole engine step on one thread (``time.process_time``: on a
shared machine closer to an idle machine's time than the wall clock), candidates per collision, the
stage's share of a step, bound violations, and the ratios new/previous and new/numpy of the same run.
The scene is ``cluster_2d.toml`` as in ``bench_dsmc_engine.py`` (output cells sized for >= 8 particles
per auto collision cell, dsmc.subcells = 0).  ``--step`` is dsmc.step (mean free times per step).

    python benchmarks/bench_dsmc_enskog.py [--sizes 1e5,1e6] [--step 0.1] [--budget 3] [--numpy-max 1e6]
"""
from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
import warnings

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from bench_dsmc_engine import scene  # noqa: E402  (the same scenes as the engine benchmark)

from dsmc import kernels as K  # noqa: E402
from dsmc.scene_run import SceneDSMC  # noqa: E402

_STAGE = K.enskog_stage
_TIMED = {"stage": 0.0}


def _previous_stage(base, v, x, start, count, inv_dx, shape, chi_c, w_coll, dt, alpha, parent, rows, record, out_shape,
                    out_dx, subcells=1, work=None):
    """The engine's Enskog hunk before enskog_stage: bounds (chi)_nb (n)_nb (vmax_c + (vmax)_nb), then the old stage
    (``work``, enskog_stage's reused arrays, unused)."""
    vmax_c = np.empty(count.size)
    K.cell_vmax(v, start, count, vmax_c)
    vmax_nb = K.neighbourhood_max(vmax_c, parent, out_shape, out_dx)[parent]
    chi_nb = K.neighbourhood_max(chi_c, parent, out_shape, out_dx)[parent]
    n_nb = K.neighbourhood_max(count * w_coll, parent, out_shape, out_dx)[parent]
    bound = np.ascontiguousarray(chi_nb * n_nb * (vmax_c + vmax_nb))
    res = K.enskog_stage_threaded(base, v, x, start, count, inv_dx, shape, chi_c, w_coll, bound,
                                  np.ascontiguousarray(chi_nb), vmax_c, dt, alpha, parent, rows, record, subcells)
    return res[:5] + (4.0 * math.pi * float(np.max(bound)) * dt,)


def _timed(stage):
    def run(*args):
        t = time.process_time()
        out = stage(*args)
        _TIMED["stage"] += time.process_time() - t
        return out
    return run


def measure(N: int, mode: str, step: float, budget: float) -> dict:
    K.enskog_stage = _timed(_previous_stage if mode == "previous" else _STAGE)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sim = SceneDSMC(scene("cluster_2d", N, "numpy" if mode == "numpy" else "numba", step), 0)
            sim.step()  # warm-up (and the first sort)
            c0, k0, cand0 = sim.collisions, sim.step_count, sim.counters.candidates
            _TIMED["stage"] = 0.0
            t0 = time.process_time()
            while True:
                sim.step()
                cpu = time.process_time() - t0
                if cpu > budget and sim.step_count - k0 >= 2:
                    break
    finally:
        K.enskog_stage = _STAGE
    coll = sim.collisions - c0
    return {"coll_s": coll / cpu, "cand": (sim.counters.candidates - cand0) / max(coll, 1),
            "stage": _TIMED["stage"] / cpu, "ms": 1e3 * cpu / (sim.step_count - k0), "sub": sim.subcells,
            "pstep_s": N * (sim.step_count - k0) / cpu,
            "viol": sim.counters.violations}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="1e5,1e6")
    ap.add_argument("--step", type=float, default=0.1)
    ap.add_argument("--budget", type=float, default=3.0, help="CPU seconds per measurement")
    ap.add_argument("--numpy-max", type=float, default=1e6)
    args = ap.parse_args()
    import numba

    K.set_threads(1)
    load = os.getloadavg()
    print(f"# {platform.machine()}, {os.cpu_count()} cores, numba {numba.__version__}, 1 thread, per CPU second; "
          f"load average {load[0]:.1f} at start (shared machine: rely on the same-run ratios); step {args.step}")
    print(f"{'N':>8s} {'sub':>3s} | {'new coll/s':>10s} {'p-steps/s':>9s} {'cand/coll':>9s} {'ms/step':>8s} {'stage':>6s} "
          f"{'viol':>4s} | "
          f"{'prev coll/s':>11s} {'cand/coll':>9s} {'ms/step':>8s} {'stage':>6s} | {'numpy':>9s} | {'new/prev':>8s} "
          f"{'new/numpy':>9s}")
    for N in (int(float(s)) for s in args.sizes.split(",")):
        new = measure(N, "new", args.step, args.budget)
        prev = measure(N, "previous", args.step, args.budget)
        ref = measure(N, "numpy", args.step, 0.75 * args.budget) if N <= args.numpy_max else None
        ref_s = f"{ref['coll_s']:9.3g} | {new['coll_s'] / prev['coll_s']:8.2f} {new['coll_s'] / ref['coll_s']:9.1f}" if ref \
            else f"{'-':>9s} | {new['coll_s'] / prev['coll_s']:8.2f} {'-':>9s}"
        print(f"{N:8.0e} {new['sub']:3d} | {new['coll_s']:10.3g} {new['pstep_s']:9.3g} {new['cand']:9.1f} {new['ms']:8.1f} "
              f"{new['stage']:6.0%} "
              f"{new['viol']:4d} | {prev['coll_s']:11.3g} {prev['cand']:9.1f} {prev['ms']:8.1f} {prev['stage']:6.0%} | "
              f"{ref_s}", flush=True)
    load = os.getloadavg()
    print(f"# load average {load[0]:.1f} at the end")


if __name__ == "__main__":
    main()
