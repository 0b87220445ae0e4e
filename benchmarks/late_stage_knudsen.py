"""The late cluster stage with and without the Knudsen cap on the diffusivities (issue 13).

Restarts a late-stage checkpoint (e.g. ``granhydro run cluster_3d.toml stop.max_phi=1`` stopped at
s = 198) with ``numerics.knudsen_cap = C`` (0: the explicit run as before), steps until max phi reaches
the closure's limit (the case's ``material.phi_max``, or the closure default), a state error, or
``--wall`` seconds, and prints per block: s, max phi, the step dt* and the CFL / diffusion / collision
limits (scaled), the limiter's troubled cells and splits, and at the end s per wall minute.

Run:  FIPY_SOLVERS=scipy NUMBA_NUM_THREADS=1 nice -n 10 python benchmarks/late_stage_knudsen.py CHECKPOINT.npz [--wall S]
      [--cap C] [--limiter numpy] [--save STATE.npz] [--until S] [key=value ...]
(``--wall``: a cap on the CPU time of the process; ``--limiter numpy``: the numpy reference positivity
limiter instead of the compiled one the numba kernel picks; ``--save``: the final state, for
late_stage_void.py.)  The table of docs/accuracy.md ("The late stage, compiled limiter"): the checkpoint of
``granhydro run cluster_3d.toml stop.max_phi=1 stop.scaled_time=198 --out DIR`` with ``--cap 0`` and
``--cap 2``, each with and without ``--limiter numpy``, ``--wall 900``.
Run the cap and the explicit baseline (--cap 0) in the same session, same thread count: compare
their s per wall minute (a same-run ratio; absolute rates on a loaded machine mean little).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from granhydro.output.checkpoint import load_checkpoint
from granhydro.scene import load_scene
from granhydro.solver.simulation import Simulation


def main(argv):
    wall, cap, limiter, save, until = 600.0, 0.0, "auto", None, float("inf")
    if "--until" in argv:  # stop at this scaled time
        i = argv.index("--until")
        until = float(argv[i + 1])
        argv = argv[:i] + argv[i + 2:]
    if "--save" in argv:  # write the state reached (Simulation.state_arrays, np.savez) to this path, e.g. for late_stage_void.py
        i = argv.index("--save")
        save = argv[i + 1]
        argv = argv[:i] + argv[i + 2:]
    if "--limiter" in argv:  # numpy: the reference PositivityLimiter; auto: the model's (compiled with the numba kernel)
        i = argv.index("--limiter")
        limiter = argv[i + 1]
        argv = argv[:i] + argv[i + 2:]
    for flag in ("--wall", "--cap"):
        if flag in argv:
            i = argv.index(flag)
            val = float(argv[i + 1])
            argv = argv[:i] + argv[i + 2:]
            wall, cap = (val, cap) if flag == "--wall" else (wall, val)
    ck, over = argv[0], argv[1:]
    arrays, _ = load_checkpoint(ck)
    case = Path(ck).parent.parent / "case.toml"
    sc = load_scene(str(case), ["stop.max_phi=1", f"numerics.knudsen_cap={cap}", *over])
    sim = Simulation.from_state(sc, arrays)
    if limiter == "numpy" and sim.limiter is not None:
        from granhydro.solver.positivity import PositivityLimiter

        sim.limiter = PositivityLimiter(sim.model, sim.n_mean)
    phi_stop = min(sim.closure.phi_max, sim.model.transport.phi_max)
    nu = sim.nu_ref
    lim_obj = sim.limiter
    sim.model.rhs(sim.Q)  # compile / load the kernels before the clocks start
    s0, t0, c0 = sim.scaled_time, time.perf_counter(), time.process_time()
    print(f"# {ck}: {sc.domain.dimension}D {sim.box.shape}, s = {s0:.2f}, knudsen_cap = {cap}, limiter {type(lim_obj).__name__}, stop at max phi {phi_stop}, "
          f"wall cap {wall} s, overrides {over}", flush=True)
    print("| steps | s | max phi | dt* | cfl* | diffusion* | collision* | binding | troubled | splits | floors | wall (s) | CPU (s) | s per wall min |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    steps, tb, reason = 0, t0, "wall cap"

    def row(lim, dt):
        lc = (lim_obj.limited_cells, lim_obj.splits, lim_obj.floored_cells) if lim_obj else (0, 0, 0)
        w = time.perf_counter() - t0
        print(f"| {steps} | {sim.scaled_time:.3f} | {sim.max_phi():.4f} | {dt * nu:.3e} | {lim['cfl'] * nu:.3e} | "
              f"{lim['diffusion'] * nu:.3e} | {lim['collision'] * nu:.3e} | {min(lim, key=lim.get)} | {lc[0]} | {lc[1]} | "
              f"{lc[2]} | {w:.0f} | {time.process_time() - c0:.0f} | {60.0 * (sim.scaled_time - s0) / max(w, 1e-9):.3f} |", flush=True)

    lim, dt = sim.step_limits(), 0.0
    while time.process_time() - c0 < wall:  # the cap is CPU time (one thread: NUMBA_NUM_THREADS=1), fair on a loaded machine
        first = sim.model.rhs(sim.Q)
        lim = sim.step_limits(cached=sim.model.last_check)
        dt = min(lim.values())  # as Simulation.take_step
        try:
            sim.advance(dt, first=first)
        except Exception as exc:  # a state error: report it, keep the rates so far
            reason = f"{type(exc).__name__}: {exc}"
            break
        steps += 1
        if sim.scaled_time >= until:
            reason = f"s >= {until}"
            break
        if sim.max_phi() >= phi_stop:
            reason = f"max phi {sim.max_phi():.4f} >= {phi_stop} (closure limit)"
            break
        if time.perf_counter() - tb > min(60.0, wall / 10) or steps == 1:
            row(lim, dt)
            tb = time.perf_counter()
    row(lim, dt)
    w, cpu = time.perf_counter() - t0, time.process_time() - c0
    if save:
        import numpy as np

        np.savez(save, **sim.state_arrays())
    print(f"# stopped: {reason}; s {s0:.2f} -> {sim.scaled_time:.3f}, {steps} steps, {w:.0f} s wall, {cpu:.0f} s CPU, "
          f"{60.0 * (sim.scaled_time - s0) / w:.3f} s per wall minute, {60.0 * (sim.scaled_time - s0) / cpu:.3f} s per CPU minute",
          flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
