"""Which step limit binds in the late cluster stage: instrumented steps from a checkpoint (issue 13).

Loads a checkpoint of a late-stage run (``granhydro run ... --out DIR`` with ``stop.max_phi=1``),
then takes steps for ``--wall`` seconds and prints, per block of steps: the scaled time, max phi, the
step dt* and the three limits (CFL, diffusion, collision) with the cells that set them (n/<n>, theta),
the limiter's troubled cells / splits / energy floors, and how the wall time divides between the
right-hand sides, the limiter and the rest.

Run:  FIPY_SOLVERS=scipy nice -n 10 python benchmarks/late_stage_limits.py CHECKPOINT.npz [--wall S]
      [key=value ...]   (overrides of the checkpoint's case, e.g. numerics.diffusion=sts)
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from granhydro.closures import phi_from_n, transport
from granhydro.output.checkpoint import load_checkpoint
from granhydro.scene import load_scene
from granhydro.solver.simulation import Simulation


def where_limits(sim):
    """Per-limit arg-cell: (n/<n>, theta) of the cell that sets the CFL and the diffusion limits."""
    m = sim.model
    n, U, T = m.primitives(sim.Q)
    tr = transport(n, T, m.alpha, m.closure, m.transport)
    c = m.sound_speed(n, T, tr)
    s = sum((c + np.abs(U[m.comps.index(a)])) / sim.box.dx[a] for a in range(sim.box.dimension))
    D = np.maximum((4.0 / 3.0 * tr.eta + tr.kappa) / n, 2.0 * tr.lam / (3.0 * n))
    ic, idf = int(np.argmax(s)), int(np.argmax(D))
    inv = sum(1.0 / h**2 for h in sim.box.dx)
    dtd = sim.scene.numerics.fourier / (2.0 * D * inv)
    n_bind = int(np.sum(dtd < sim.scene.numerics.cfl / np.max(s)))
    Tm = sim.T_ref
    return (n[ic] / sim.n_mean, T[ic] / Tm), (n[idf] / sim.n_mean, T[idf] / Tm), n_bind


def main(argv):
    wall = 60.0
    if "--wall" in argv:
        i = argv.index("--wall")
        wall = float(argv[i + 1])
        argv = argv[:i] + argv[i + 2:]
    ck, over = argv[0], argv[1:]
    arrays, meta = load_checkpoint(ck)
    case = Path(ck).parent.parent / "case.toml"
    sc = load_scene(str(case), ["stop.max_phi=1", *over])
    sim = Simulation.from_state(sc, arrays)
    nu = sim.nu_ref
    lim_obj = sim.limiter
    t_rhs = [0.0]
    rhs0 = sim.model.rhs

    def timed_rhs(Q):
        t = time.perf_counter()
        try:
            return rhs0(Q)
        finally:
            t_rhs[0] += time.perf_counter() - t

    sim.model.rhs = timed_rhs
    t_lim = [0.0]
    if lim_obj is not None:
        st0 = lim_obj.stage

        def timed_stage(*a):
            t = time.perf_counter()
            try:
                return st0(*a)
            finally:
                t_lim[0] += time.perf_counter() - t
        lim_obj.stage = timed_stage
    print(f"# {ck}: {sc.domain.dimension}D {sim.box.shape}, s = {sim.scaled_time:.2f}, {sc.numerics}")
    print("| steps | s | max phi | dt* | cfl* | diffusion* | collision* | cells with dt_diff < dt_cfl | CFL cell n/<n>, theta | "
          "diffusion cell n/<n>, theta | troubled | splits | floors | rhs calls/step | wall (s) | rhs % | limiter % |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    t0 = time.perf_counter()
    block, last = 0, (0, 0, 0)
    ncalls = [0]
    rhs1 = sim.model.rhs

    def counted(Q):
        ncalls[0] += 1
        return rhs1(Q)
    sim.model.rhs = counted
    tb = time.perf_counter()
    t_rhs0, t_lim0 = 0.0, 0.0
    steps_b = 0
    while time.perf_counter() - t0 < wall:
        first = sim.model.rhs(sim.Q)
        lim = sim.step_limits(cached=sim.model.last_check)
        dt = min(lim.values())  # as Simulation.take_step
        try:
            sim.advance(dt, first=first)
        except Exception as exc:
            print(f"# stopped: {exc}")
            break
        steps_b += 1
        if steps_b >= 200 or time.perf_counter() - tb > wall / 8:
            cfl_c, dif_c, nb = where_limits(sim)
            lc = (lim_obj.limited_cells, lim_obj.splits, lim_obj.floored_cells) if lim_obj else (0, 0, 0)
            wb = time.perf_counter() - tb
            extra = None if getattr(sim, "sts", None) is None else sim.sts.last_stages
            print(f"| {steps_b} | {sim.scaled_time:.2f} | {sim.max_phi():.3f} | {dt * nu:.2e} | {lim['cfl'] * nu:.2e} | "
                  f"{lim.get('diffusion', float('nan')) * nu:.2e} | {lim['collision'] * nu:.2e} | {nb} | "
                  f"{cfl_c[0]:.3g}, {cfl_c[1]:.3g} | {dif_c[0]:.3g}, {dif_c[1]:.3g} | {lc[0] - last[0]} | {lc[1] - last[1]} | "
                  f"{lc[2] - last[2]} | {ncalls[0] / steps_b:.1f}{'' if extra is None else f' (sts {extra})'} | {wb:.1f} | "
                  f"{100 * (t_rhs[0] - t_rhs0) / wb:.0f} | {100 * (t_lim[0] - t_lim0) / wb:.0f} |", flush=True)
            last, tb, steps_b, ncalls[0] = lc, time.perf_counter(), 0, 0
            t_rhs0, t_lim0 = t_rhs[0], t_lim[0]
            block += 1


if __name__ == "__main__":
    main(sys.argv[1:])
