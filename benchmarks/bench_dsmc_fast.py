"""numpy rounds vs the compiled (numba) sequential kernel of the homogeneous DSMC (printed, not asserted).

In one run, for N = 1e4, 1e5, 1e6 at alpha = 0.7 and the default step, with the
same configuration and seed for both kernels (so both simulate the same
trajectory):

* whole-run collisions per second and particle updates per second (two per
  collision), numpy vs numba, and their ratio;
* the collision step alone (one batch of candidates drawn once, processed by
  each kernel on a copy of the same velocities), to separate the kernel from the
  numpy candidate drawing both paths share;
* the wall time to a standard error of 0.001 on a2 at alpha = 0.7 (N = 1e5,
  transient 10, analysis every 5 collisions per particle included).

    python benchmarks/bench_dsmc_fast.py [--quick]
"""
from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from dsmc import fast
from dsmc.analysis import analyse
from dsmc.collisions import candidate_rate, draw_candidates, process_candidates
from dsmc.hcs import DEFAULT_STEP, HCSConfig, HomogeneousDSMC

REFERENCE = 1.4e6  # collisions per second per core, compiled DSMC codes (issue 8)
KERNELS = ("numpy", "numba")


def whole_run(kernel: str, N: int, collisions_per_particle: float) -> tuple[float, HomogeneousDSMC]:
    sim = HomogeneousDSMC(HCSConfig(alpha=0.7, particles=N, seed=1, kernel=kernel))  # numba: warm-up in here
    sim.run(1.0)  # warm-up
    c0 = sim.state.collisions
    t = time.perf_counter()
    sim.run(1.0 + collisions_per_particle)
    return (sim.state.collisions - c0) / (time.perf_counter() - t), sim


def step_parts(sim: HomogeneousDSMC, collisions_per_particle: float = 0.5) -> dict[str, float]:
    """Seconds per collision for drawing candidates and for each kernel on the same batch."""
    N = sim.state.n_particles
    v = sim.state.v
    g_max = 2.0 * np.sqrt(np.max(np.sum(v * v, axis=0)))
    # candidates for ~collisions_per_particle collisions per particle (the step length in collisions)
    tau = collisions_per_particle / (sim.omega_coef * np.sqrt(sim.internal_T))
    m = int(candidate_rate(sim.chi_n, g_max, N) * tau)
    rng = np.random.default_rng(7)
    t = time.perf_counter()
    cand = draw_candidates(rng, N, m)
    t_draw = time.perf_counter() - t
    v1, v2 = v.copy(), v.copy()
    t = time.perf_counter()
    r1 = process_candidates(v1, cand, g_max, 0.7, np.full(N, np.iinfo(np.int64).max))
    t_np = time.perf_counter() - t
    t = time.perf_counter()
    r2 = fast.process_compiled(v2, cand, g_max, 0.7)
    t_nb = time.perf_counter() - t
    assert r1.accepted == r2.accepted and np.array_equal(v1, v2)
    acc = r1.accepted
    return {"draw": t_draw / acc, "numpy": t_np / acc, "numba": t_nb / acc, "cand_per_coll": m / acc}


def time_to_a2_error(kernel: str, target: float = 0.001, N: int = 100_000) -> tuple[float, float, float]:
    sim = HomogeneousDSMC(HCSConfig(alpha=0.7, particles=N, seed=3, kernel=kernel))
    t = time.perf_counter()
    C = 20.0
    while True:
        sim.run(C)
        st = analyse(sim, transient=10.0)
        if st.a2.samples >= 32 and st.a2.stderr <= target:
            return time.perf_counter() - t, C, st.a2.stderr
        C += 5.0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer collisions per size")
    args = ap.parse_args()
    if not fast.available():
        fast.require()  # raises with the reason
    t = time.perf_counter()
    fast.warm_up()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, numpy {np.__version__}, "
          f"numba {fast.numba_version()}; single process, default step {DEFAULT_STEP}; numba load/compile "
          f"{time.perf_counter() - t:.2f} s (outside all timings)")
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print("whole runs (alpha = 0.7, same seed and trajectory for both kernels):")
    print(f"{'N':>9} {'coll/s numpy':>13} {'coll/s numba':>13} {'upd/s numpy':>12} {'upd/s numba':>12} "
          f"{'numba/numpy':>12} {'numba vs 1.4e6':>15}")
    sims = {}
    for N, C in ((10_000, 40.0), (100_000, 10.0), (1_000_000, 3.0)):
        if args.quick:
            C /= 4
        r = {}
        for k in KERNELS:
            r[k], sims[N] = whole_run(k, N, C)
        print(f"{N:>9} {r['numpy']:>13.3g} {r['numba']:>13.3g} {2 * r['numpy']:>12.3g} {2 * r['numba']:>12.3g} "
              f"{r['numba'] / r['numpy']:>12.1f} {r['numba'] / REFERENCE:>15.2f}")
    print("one collision step split up (same candidates, ~0.5 collisions per particle), ns per collision:")
    print(f"{'N':>9} {'draw (numpy)':>13} {'numpy rounds':>13} {'numba loop':>11} {'kernel ratio':>13} "
          f"{'numba kernel coll/s':>20} {'candidates/coll':>16}")
    for N, sim in sims.items():
        p = step_parts(sim)
        print(f"{N:>9} {1e9 * p['draw']:>13.0f} {1e9 * p['numpy']:>13.0f} {1e9 * p['numba']:>11.0f} "
              f"{p['numpy'] / p['numba']:>13.1f} {1 / p['numba']:>20.3g} {p['cand_per_coll']:>16.2f}")
    print("time to a2 standard error 0.001 at alpha = 0.7 (N = 1e5, transient 10, analysis every 5 collisions/particle):")
    res = {}
    for k in KERNELS:
        res[k] = time_to_a2_error(k)
        wall, C, se = res[k]
        print(f"  {k:>6}: {wall:6.1f} s ({C:g} collisions per particle, se = {se:.5f})")
    print(f"  ratio numpy/numba: {res['numpy'][0] / res['numba'][0]:.1f}")
    print(f"load average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
