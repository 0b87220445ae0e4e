"""Scene DSMC engine: compiled (dsmc.kernels) vs numpy reference, against N, 1 vs 2 threads (printed, not asserted).

In one run, for N from 1e4 to 4e6 and three scenes:

* ``homogeneous``: the 0D scene (alpha 0.9, phi 0.1, Enskog; random groups of 32768 particles, NTC-form kernel);
* ``cluster_2d``: the packaged 2D cluster scene (Enskog, contact-point partners, auto subcells);
* ``dilute_2d``: an elastic 2D box of 40 l with the boltzmann closure (NTC within cells);

prints collisions per second, particle-steps per second (N x steps / time) and the engine's
array memory per particle (bytes, from the arrays it holds), for the numba path with 1 and with 2
threads and for the numpy path, and the ratios.  The 1-thread rates are per second of this
process's CPU time (``time.process_time``), which on a shared, oversubscribed machine is far
closer to an idle machine's wall time than the wall clock is; the 2-thread rates are wall-clock
(CPU time would add both threads), printed beside the 1-thread wall-clock rate of the same run,
and their ratio is the speed-up threads gave *under the load of the moment* (on an oversubscribed
2-core machine the second thread often has no core).  The numpy path (CPU time) runs only up to
``--numpy-max`` particles (default 1e6) and over fewer steps (it is the baseline, not the target).
Still loaded (caches, memory bandwidth are shared): rely on the same-run ratios.

For ``dilute_2d`` it also prints, per N, where a 1-thread step goes (``--stages``: CPU ms per step in the
counts, the fused stream + sort, the collision pass with the next step's counts, and the rest) and the
rate of the two-stage compiled step it replaced (``stream_and_sort_threaded`` then ``ntc_cells_stage``,
bitwise the same particles: tests/test_dsmc_kernels.py) on the same particles in the same run.

For ``cluster_2d`` it also prints, per N, where a 1-thread Enskog step goes (CPU ms per step in the stream + sort,
the bound passes, the compiled cell sweep and, of it, the walk over the cells, the smoothed densities, chi, the
automatic cells and the rest: :func:`cluster_profile`).  Run with ``PYTHONPATH=<an older tree>`` it profiles that
tree's engine (the phase functions it has), for a before/after in one session.

    python benchmarks/bench_dsmc_engine.py [--quick] [--step 0.1] [--sizes 1e4,1e5,1e6,4e6] [--numpy-max 1e6]
    python benchmarks/bench_dsmc_engine.py --kinds dilute_2d --sizes 1e4,1e5,1e6,4e6   # the dilute rows only
    python benchmarks/bench_dsmc_engine.py --kinds cluster_2d --sizes 1e6   # the issue-16 Enskog row and its profile
    python benchmarks/bench_dsmc_engine.py --kinds cluster_2d --sizes 1e6 --baseline-tree /tmp/base --pairs 3

``--baseline-tree DIR`` (a directory holding another tree's ``dsmc`` and ``granhydro`` packages, e.g.
``git archive <commit> dsmc granhydro | tar -x -C DIR``): for each N, the cluster_2d profile of that tree and
of this one, alternately ``--pairs`` times, each in its own process (the baseline through ``PYTHONPATH``), and
the ratio of their collisions per CPU second per pair and the median: old against new in the same session,
interleaved, so a load change hits both.
"""
from __future__ import annotations

import argparse
import os
import platform
import time
import warnings

import numpy as np

from granhydro.scene import load_scene, parse_scene

from dsmc.scene_run import SceneDSMC

HOMOGENEOUS = """
[material]
alpha = 0.9
phi = 0.1
[domain]
dimension = 0
[initial]
kind = "hcs"
[stop]
scaled_time = 1000.0
[output]
vtk = false
progress = false
"""


def scene(kind: str, N: int, kernel: str, step: float):
    over = [f"dsmc.particles={N}", f"dsmc.kernel={kernel}", f"dsmc.step={step}"]
    if kind == "homogeneous":
        return parse_scene(HOMOGENEOUS + f"[dsmc]\nparticles = {N}\nkernel = \"{kernel}\"\nstep = {step}\n")
    if kind == "dilute_2d":
        # elastic (no clustering during the timing), a box of 40 l per side
        over += ["material.closure=\"boltzmann\"", "material.phi=0.01", "material.alpha=1.0",
                 "domain.length_unit=\"l\"", "domain.length=40.0", "initial.kind=\"hcs\""]
    # the cluster box with output cells sized so that the auto collision cells keep >= 8 particles
    cells = max(8, min(128, int((N / 40) ** 0.5)))
    return load_scene("cluster_2d.toml", over + [f"domain.cells={cells}"])


#: the most steps a measurement takes (s = 40 at step 0.1, Enskog scaling 5/4: the cluster scene is still close to
#: uniform; at 1e4 particles a 3 s budget would run ~2500 steps, into the clusters and the closure's phi limit)
MAX_STEPS = 500


def memory_per_particle(sim: SceneDSMC) -> float:
    seen, total = set(), 0
    for obj in list(vars(sim).values()) + list(vars(sim.index).values()) + [sim.density.n_bar, sim.sampler.sums]:
        if isinstance(obj, np.ndarray) and id(obj) not in seen:
            seen.add(id(obj))
            total += obj.nbytes
    return total / sim.N


def measure(kind: str, N: int, kernel: str, step: float, budget_s: float, threads: int = 1) -> dict:
    from dsmc import kernels

    kernels.set_threads(threads)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = SceneDSMC(scene(kind, N, kernel, step), 0)
    sim.step()  # warm-up (and the first sort)
    c0, k0 = sim.collisions, sim.step_count
    t0, w0 = time.process_time(), time.perf_counter()
    while True:
        sim.step()
        cpu = time.process_time() - t0
        wall = time.perf_counter() - w0
        if ((wall if threads > 1 else cpu) > budget_s and sim.step_count - k0 >= 2) or sim.step_count - k0 >= MAX_STEPS:
            break
    steps = sim.step_count - k0
    coll = sim.collisions - c0
    kernels.set_threads(None)
    return {"coll_s": coll / cpu, "pstep_s": N * steps / cpu, "bytes": memory_per_particle(sim),
            "coll_s_wall": coll / wall, "pstep_s_wall": N * steps / wall,
            "steps": steps, "subcells": sim.subcells, "viol": sim.counters.violations,
            "cand_per_coll": sim.counters.candidates / max(sim.collisions, 1)}


def dilute_stages(N: int, step: float, budget_s: float) -> dict:
    """1 thread, dilute_2d: CPU ms per step in each stage of the fused step, and the collisions per CPU second
    of the fused step and of the two-stage step it replaced, alternating on copies of the same particles."""
    from dsmc import kernels as K

    K.set_threads(1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = SceneDSMC(scene("dilute_2d", N, "numba", step), 0)
    sim.step()
    names = ("stream_counts", "stream_sort_planned", "ntc_stage_next")
    spent = dict.fromkeys(names, 0.0)
    saved = {n: getattr(K, n) for n in names}

    def timed(name):
        f = saved[name]

        def g(*a, **k):
            t = time.process_time()
            r = f(*a, **k)
            spent[name] += time.process_time() - t
            return r
        return g

    g = sim.coll_grid
    x, v = sim.x.copy(), sim.v.copy()
    xo, vo = np.empty_like(x), np.empty_like(v)
    scratch = np.empty(N, np.int64), np.empty(N, np.int64)
    rng = np.random.default_rng(1)
    chi = np.ones(g.ncells)

    def two_stage():
        nonlocal x, v, xo, vo
        count, start = np.empty(g.ncells, np.int64), np.empty(g.ncells, np.int64)
        K.stream_and_sort_threaded(x, v, sim.last_dt, sim._lengths, sim._inv_dx, sim._shape, xo, vo, *scratch, count, start)
        x, xo = xo, x
        v, vo = vo, v
        return K.ntc_cells_stage(K.seed_state(rng), v, start, count, chi, sim.w_coll, sim.last_dt, 1.0)[1]

    two_stage()  # compiles the two reference kernels (the engine never calls them), outside the timing
    cpu = {"fused": 0.0, "two_stage": 0.0}
    coll = {"fused": 0, "two_stage": 0}
    steps = 0
    try:
        for n in names:
            setattr(K, n, timed(n))
        while cpu["fused"] < budget_s or steps < 2:
            c0 = sim.collisions
            t = time.process_time()
            sim.step()
            cpu["fused"] += time.process_time() - t
            coll["fused"] += sim.collisions - c0
            t = time.process_time()
            coll["two_stage"] += two_stage()
            cpu["two_stage"] += time.process_time() - t
            steps += 1
    finally:
        for n in names:
            setattr(K, n, saved[n])
        K.set_threads(None)
    out = {n: 1e3 * spent[n] / steps for n in names}
    out["rest"] = 1e3 * cpu["fused"] / steps - sum(out.values())
    out["fused"] = coll["fused"] / cpu["fused"]
    out["two_stage"] = coll["two_stage"] / cpu["two_stage"]
    return out


#: the compiled functions of an Enskog step that ``cluster_profile`` times, by phase (those the code has; the
#: pre-fusion names too, so that the profile also runs on an older tree through PYTHONPATH)
CLUSTER_PHASES = {
    "stream+sort": ("stream_counts", "stream_sort_planned", "stream_and_sort_threaded"),
    "bounds": ("_enskog_cell_sums", "_reduce_max", "_out_cell_max", "_out_neighbourhood", "_out_omega_max"),
    "sweep": ("_enskog_local_strips",),
}


def cluster_profile(N: int, step: float, budget_s: float) -> dict:
    """1 thread, cluster_2d (Enskog): CPU ms per step in each phase of a step, on the engine's own steps.

    ``stream+sort``, ``bounds`` (cell sums, output-cell maxima, neighbourhood extremes) and ``sweep`` (the compiled
    cell sweep: candidates, acceptance, collisions) are the compiled functions of those names, timed around each
    call; ``smoothed``: ``SceneDSMC._smoothed_chi`` (n_bar, phi, the phi check and the cells' chi in one compiled pass;
    a tree before it: ``SceneDSMC._smoothed``, and ``chi`` the closure's chi of the cells);
    ``cells``: ``_follow_density`` (automatic cells, every 10 steps); ``rest``: the step's total less these (Python,
    seeding, the stage wrapper, allocations).  ``walk``: the sweep of the same stage on the same particles with a
    vanishing step (no candidates: the cost of visiting the cells), measured after the steps, so ``sweep - walk``
    is what candidates and collisions cost."""
    from dsmc import kernels as K

    K.set_threads(1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = SceneDSMC(scene("cluster_2d", N, "numba", step), 0)
    sim.step()
    spent = {}
    saved = {}

    def timed(label, f):
        def g(*a, **k):
            t = time.process_time()
            r = f(*a, **k)
            spent[label] = spent.get(label, 0.0) + time.process_time() - t
            return r
        return g

    for label, names in CLUSTER_PHASES.items():
        for n in names:
            if hasattr(K, n):
                saved[n] = getattr(K, n)
                setattr(K, n, timed(label, saved[n]))
    closure = sim.closure

    class _TimedChi:
        def __getattr__(self, name):
            return getattr(closure, name)

        chi = staticmethod(timed("chi", closure.chi))

    sim.closure = _TimedChi()
    for name in ("_smoothed_chi", "_smoothed"):  # the compiled step calls the first where it has it
        if hasattr(sim, name):
            setattr(sim, name, timed("smoothed", getattr(sim, name)))
            break
    sim._follow_density = timed("cells", sim._follow_density)
    steps, total, c0, k0 = 0, 0.0, sim.collisions, sim.counters.candidates
    try:
        while (total < budget_s or steps < 2) and steps < MAX_STEPS:
            t = time.process_time()
            sim.step()
            total += time.process_time() - t
            steps += 1
        coll = sim.collisions - c0
        cand = sim.counters.candidates - k0
        before = dict(spent)
        # the walk: the same stage on the same particles with a vanishing step (the bounds and wrapper excluded)
        st, og = sim.index, sim.out_grid
        from granhydro.closures import phi_from_n

        chi = np.ascontiguousarray(closure.chi(phi_from_n(sim.density.n_bar)))
        rng = np.random.default_rng(0)
        reps = 3
        for _ in range(reps):
            K.enskog_stage(K.seed_state(rng), sim.v.copy(), sim.x, st.start, st.count, sim._inv_dx, sim._shape, chi,
                           sim.w_coll, 1e-12, sim.alpha, sim.parent, np.zeros((9, og.ncells)), True, og.shape, og.dx,
                           sim.subcells)
        walk = (spent.get("sweep", 0.0) - before.get("sweep", 0.0)) / reps
        spent = before
    finally:
        for n, f in saved.items():
            setattr(K, n, f)
        K.set_threads(None)
    out = {k: 1e3 * v / steps for k, v in spent.items()}
    out["total"] = 1e3 * total / steps
    out["rest"] = out["total"] - sum(v for k, v in out.items() if k != "total")
    out["walk"] = 1e3 * walk
    out["coll_per_step"] = coll / steps
    out["cand_per_coll"] = cand / max(coll, 1)
    out["coll_s"] = coll / total
    return out


def cluster_versus(tree: str, N: int, step: float, budget: float, pairs: int) -> list[tuple[dict, dict]]:
    """The cluster_2d profile row of the tree ``tree`` (``PYTHONPATH``) and of this one, alternately, ``pairs`` times,
    each in a fresh process: ``[(old, new), ...]``, each a dict of the profile's columns."""
    import subprocess
    import sys

    cols = ("sort", "bounds", "sweep", "walk", "smooth", "chi", "cells", "rest", "total", "coll_per_step",
            "cand_per_coll", "coll_s")
    cmd = [sys.executable, os.path.abspath(__file__), "--kinds", "cluster_2d", "--sizes", str(N), "--profile-only",
           "--step", str(step), "--budget", str(budget)]

    def row(env_path):
        env = dict(os.environ)
        if env_path:
            env["PYTHONPATH"] = os.path.abspath(env_path) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        else:
            env.pop("PYTHONPATH", None)
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
        if proc.returncode:
            raise RuntimeError(f"{' '.join(cmd)} (PYTHONPATH={env.get('PYTHONPATH', '')}) failed:\n{proc.stderr[-2000:]}")
        out = proc.stdout
        line = [ln for ln in out.splitlines() if ln.strip() and not ln.startswith("#") and "|" in ln][-1]
        nums = [float(t) for t in line.replace("|", " ").split()[1:]]
        return dict(zip(cols, nums))

    return [(row(tree), row(None)) for _ in range(pairs)]


def main() -> None:
    warnings.simplefilter("ignore")  # the automatic cells' CellSizeWarning of the small boxes, once per step
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="N = 1e4, 1e5 only")
    ap.add_argument("--step", type=float, default=0.1, help="dsmc.step (mean free times per step), default 0.1")
    ap.add_argument("--sizes", default=None, help="comma-separated N (default 1e4,1e5,1e6,4e6)")
    ap.add_argument("--kinds", default="homogeneous,cluster_2d,dilute_2d")
    ap.add_argument("--numpy-max", type=float, default=1e6, help="largest N the numpy baseline runs at")
    ap.add_argument("--budget", type=float, default=2.0, help="seconds per measurement (CPU for 1 thread, wall for 2)")
    ap.add_argument("--no-stages", dest="stages", action="store_false",
                    help="skip the dilute_2d stage timing and the two-stage comparison, and the cluster_2d step profile")
    ap.add_argument("--profile-only", action="store_true", help="only the per-phase profiles (no rate rows)")
    ap.add_argument("--baseline-tree", default=None,
                    help="a directory with another tree's dsmc and granhydro: its cluster_2d profile against this one's, "
                         "alternately (each N), and the ratio")
    ap.add_argument("--pairs", type=int, default=3, help="with --baseline-tree: old/new pairs per N (default 3)")
    args = ap.parse_args()
    sizes = [int(float(s)) for s in (args.sizes or ("1e4,1e5" if args.quick else "1e4,1e5,1e6,4e6")).split(",")]
    import numba

    two = numba.config.NUMBA_NUM_THREADS >= 2
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, numba {numba.__version__} "
          f"({numba.config.NUMBA_NUM_THREADS} threads max), load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} "
          f"at start (shared machine: absolute timings are loaded; compare the ratios); step {args.step}")
    print("# 1T: numba, 1 thread, per CPU second (and wall); 2T: numba, 2 threads, wall; numpy: per CPU second")
    print(f"{'scene':12s} {'N':>8s} {'sub':>3s} | {'1T coll/s':>10s} {'1T wall':>9s} {'p-steps/s':>10s} {'B/part':>7s} "
          f"{'cand/coll':>9s} {'viol':>4s} | {'2T wall':>9s} {'2T/1T':>6s} | {'numpy':>9s} {'B/part':>7s} | {'1T/numpy':>8s}")
    for kind in args.kinds.split(",") if not args.profile_only else ():
        for N in sizes:
            one = measure(kind, N, "numba", args.step, args.budget, 1)
            duo = measure(kind, N, "numba", args.step, args.budget, 2) if two else None
            ref = measure(kind, N, "numpy", args.step, 0.75 * args.budget) if N <= args.numpy_max else None
            duo_s = f"{duo['coll_s_wall']:9.3g} {duo['coll_s_wall'] / one['coll_s_wall']:6.2f}" if duo else f"{'-':>9s} {'-':>6s}"
            ref_s = (f"{ref['coll_s']:9.3g} {ref['bytes']:7.0f} | {one['coll_s'] / ref['coll_s']:8.1f}" if ref
                     else f"{'-':>9s} {'-':>7s} | {'-':>8s}")
            print(f"{kind:12s} {N:8.0e} {one['subcells']:3d} | {one['coll_s']:10.3g} {one['coll_s_wall']:9.3g} "
                  f"{one['pstep_s']:10.3g} {one['bytes']:7.0f} {one['cand_per_coll']:9.1f} {one['viol']:4d} | "
                  f"{duo_s} | {ref_s}", flush=True)
    if args.stages and "dilute_2d" in args.kinds.split(","):
        print("# dilute_2d, 1 thread, CPU ms per step: counts (0 when the collision pass made them) | fused stream + sort |"
              " collisions + next counts | rest; then coll/s of the fused step and of the two-stage step it replaced,"
              " alternating on the same particles")
        print(f"{'N':>8s} | {'counts':>7s} {'sort':>7s} {'collide':>8s} {'rest':>6s} | {'fused':>9s} {'two-stage':>9s} {'ratio':>6s}")
        for N in sizes:
            r = dilute_stages(N, args.step, args.budget)
            print(f"{N:8.0e} | {r['stream_counts']:7.2f} {r['stream_sort_planned']:7.2f} {r['ntc_stage_next']:8.2f} "
                  f"{r['rest']:6.2f} | {r['fused']:9.3g} {r['two_stage']:9.3g} {r['fused'] / r['two_stage']:6.2f}", flush=True)
    if args.stages and "cluster_2d" in args.kinds.split(","):
        print("# cluster_2d (Enskog), 1 thread, CPU ms per step: stream + sort | bounds (cell sums, output-cell maxima,"
              " neighbourhood extremes) | sweep (candidates, acceptance, collisions; of it the walk: the same sweep with"
              " no candidates) | smoothed n_bar + phi check | chi | automatic cells | rest (Python, wrapper); total")
        print(f"{'N':>8s} | {'sort':>6s} {'bounds':>6s} {'sweep':>6s} {'(walk)':>6s} {'smooth':>6s} {'chi':>5s} "
              f"{'cells':>5s} {'rest':>5s} | {'total':>6s} {'coll/step':>9s} {'cand/coll':>9s} {'coll/s':>9s}")
        for N in sizes:
            r = cluster_profile(N, args.step, args.budget)
            print(f"{N:8.0e} | {r.get('stream+sort', 0):6.1f} {r.get('bounds', 0):6.1f} {r.get('sweep', 0):6.1f} "
                  f"{r['walk']:6.1f} {r.get('smoothed', 0):6.1f} {r.get('chi', 0):5.1f} {r.get('cells', 0):5.1f} "
                  f"{r['rest']:5.1f} | {r['total']:6.1f} {r['coll_per_step']:9.0f} {r['cand_per_coll']:9.1f} "
                  f"{r['coll_s']:9.3g}", flush=True)
    if args.baseline_tree and "cluster_2d" in args.kinds.split(","):
        print(f"# cluster_2d (Enskog), 1 thread, CPU ms per step and collisions per CPU second: the tree "
              f"{args.baseline_tree} (old) and this one (new), alternately, each in its own process; new/old per pair")
        print(f"{'N':>8s} {'pair':>4s} | {'old total':>9s} {'sweep':>6s} {'bounds':>6s} {'cand/coll':>9s} {'coll/s':>9s} | "
              f"{'new total':>9s} {'sweep':>6s} {'bounds':>6s} {'cand/coll':>9s} {'coll/s':>9s} | {'new/old':>7s}")
        for N in sizes:
            res = cluster_versus(args.baseline_tree, N, args.step, args.budget, args.pairs)
            ratios = []
            for k, (a, b) in enumerate(res):
                ratios.append(b["coll_s"] / a["coll_s"])
                print(f"{N:8.0e} {k:4d} | {a['total']:9.1f} {a['sweep']:6.1f} {a['bounds']:6.1f} {a['cand_per_coll']:9.2f} "
                      f"{a['coll_s']:9.3g} | {b['total']:9.1f} {b['sweep']:6.1f} {b['bounds']:6.1f} "
                      f"{b['cand_per_coll']:9.2f} {b['coll_s']:9.3g} | {ratios[-1]:7.3f}", flush=True)
            print(f"{N:8.0e} median new/old {float(np.median(ratios)):.3f} (range {min(ratios):.3f}-{max(ratios):.3f})",
                  flush=True)
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"# load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} at the end")


if __name__ == "__main__":
    main()
