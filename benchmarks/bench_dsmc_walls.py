"""Per-step cost of the DSMC wall hook (dsmc/walls.py) on cases/heated_bed_2d.toml (printed, not asserted).

One replica of the packaged heated bed (alpha 0.9, phi 0.04, thermal base, specular lid, gravity 0.1,
16 x 8 output cells, 4e4 particles, Enskog, compiled kernel on one thread) runs ``--warm`` steps and
then ``--steps`` timed steps.  Printed per step, in CPU seconds of this process (``time.process_time``:
on a shared machine far closer to an idle machine's time than the wall clock):

* ``step``: the whole engine step;
* ``flight``: :meth:`dsmc.walls.DSMCWalls.flight` (ballistic flight with gravity and walls);
* ``enskog_args``: :meth:`dsmc.walls.DSMCWalls.enskog_args` (the ghost-padded collision grid);
* the hook's share of the step, and the bytes the hook allocates per step (``tracemalloc`` peak over a
  call of each, the median over 5 steps of a separate untimed pass).

To compare two versions of the code, run this script once per checkout in one shell command, alternating
(``A B A B``), and take the same-run ratios (absolute times on a loaded machine are not comparable):

    python benchmarks/bench_dsmc_walls.py [--steps 300] [--warm 30] [--particles 40000]
"""
from __future__ import annotations

import argparse
import time
import tracemalloc

from granhydro.scene import load_scene


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--warm", type=int, default=30)
    ap.add_argument("--particles", type=int, default=40000)
    a = ap.parse_args()
    from dsmc import kernels
    from dsmc.engine import SceneDSMC

    kernels.set_threads(1)
    scene = load_scene("heated_bed_2d.toml", [f"dsmc.particles={a.particles}", "dsmc.kernel=\"numba\""])
    sim = SceneDSMC(scene, 0)
    w = sim.walls
    spent = {"flight": 0.0, "enskog_args": 0.0}

    def timed(name, fn):
        def call(*args, **kw):
            t0 = time.process_time()
            try:
                return fn(*args, **kw)
            finally:
                spent[name] += time.process_time() - t0
        return call

    for _ in range(a.warm):
        sim.step()
    # bytes the hook allocates per step (tracemalloc sees numpy's buffers; peak over each call), untimed: the median
    # over 5 steps (a step that regrids the automatic cells also rebuilds the padded buffers)
    tracemalloc.start()
    peaks = {name: [] for name in spent}
    for name in spent:
        fn = getattr(w, name)

        def traced(*args, _fn=fn, _name=name, **kw):
            tracemalloc.reset_peak()
            base = tracemalloc.get_traced_memory()[0]
            out = _fn(*args, **kw)
            peaks[_name].append(tracemalloc.get_traced_memory()[1] - base)
            return out
        setattr(w, name, traced)
    for _ in range(5):
        sim.step()
    for name in spent:
        delattr(w, name)
    tracemalloc.stop()
    peaks = {name: sorted(p)[len(p) // 2] for name, p in peaks.items()}
    for name in spent:
        setattr(w, name, timed(name, getattr(w, name)))
    t0 = time.process_time()
    for _ in range(a.steps):
        sim.step()
    total = time.process_time() - t0
    hook = sum(spent.values())
    print(f"heated_bed_2d: N {sim.N}, collision cells {sim.coll_grid.ncells} (subcells {sim.subcells}), "
          f"{a.steps} steps after {a.warm}, one thread, CPU time")
    print(f"  step        {1e3 * total / a.steps:8.3f} ms")
    for name, t in spent.items():
        print(f"  {name:11s} {1e3 * t / a.steps:8.3f} ms   allocates {peaks.get(name, 0) / 1e6:7.3f} MB per step")
    print(f"  hook share  {100 * hook / total:7.1f} %")


if __name__ == "__main__":
    main()
