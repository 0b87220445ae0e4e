"""The late cluster stage with explicit and super-time-stepped diffusion, from one checkpoint (issue 13).

Loads a checkpoint of a late-stage run (e.g. ``granhydro run cluster_3d.toml stop.max_phi=1
stop.scaled_time=198 --out DIR``), then runs it on, once with ``numerics.diffusion = "explicit"`` and
once with ``"sts"`` (or only the ones named), each to the closure's limit (the state error that names
phi: a clean stop), the scene's stop time, a state error, or a wall-clock cap; prints per run the stop,
s reached, max phi, steps, wall, the RKL2 stages and splits and the limiter's counters.

Run:  FIPY_SOLVERS=scipy NUMBA_NUM_THREADS=1 nice -n 10 python benchmarks/late_stage_sts.py CHECKPOINT.npz
      [--wall S] [--only explicit|sts] [key=value ...]
(printed, not asserted; on a shared machine compare wall times only within one run)
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from granhydro.output.checkpoint import load_checkpoint
from granhydro.scene import load_scene
from granhydro.solver.simulation import Simulation


def one(ck, mode, wall, over):
    arrays, _ = load_checkpoint(ck)
    case = Path(ck).parent.parent / "case.toml"
    sc = load_scene(str(case), ["stop.max_phi=1", f"numerics.diffusion={mode}", *over])
    sim = Simulation.from_state(sc, arrays)
    s0, step0, t0 = sim.scaled_time, sim.step, time.perf_counter()
    phi_hi, reason, clean = sim.max_phi(), "wall cap", True
    s_end = sc.stop.scaled_time
    while True:
        if sim.scaled_time >= s_end * (1 - 1e-12):
            reason = "stop time"
            break
        if time.perf_counter() - t0 > wall:
            break
        try:
            sim.take_step(s_end)
        except sim.unphysical as exc:
            msg = str(exc)
            clean = msg.startswith("phi = ")
            reason = ("closure limit: " if clean else "STATE ERROR: ") + msg.split(" in cell")[0]
            break
        phi_hi = max(phi_hi, sim.max_phi())
    w = time.perf_counter() - t0
    lim, st = sim.limiter, sim.sts
    return (f"| {mode} | {s0:.1f} -> {sim.scaled_time:.2f} | {reason} | {'yes' if clean else 'NO'} | {phi_hi:.3f} | "
            f"{sim.step - step0} | {w:.0f} | {(sim.scaled_time - s0) / w * 60:.3g} | "
            f"{'-' if st is None else st.stages} | {'-' if st is None else f'{st.splits}/{st.step_splits}'} | "
            f"{lim.limited_cells if lim else '-'} | {lim.splits if lim else '-'} | {lim.floored_cells if lim else '-'} |")


def main(argv):
    wall, only = 600.0, None
    if "--wall" in argv:
        i = argv.index("--wall")
        wall = float(argv[i + 1])
        argv = argv[:i] + argv[i + 2:]
    if "--only" in argv:
        i = argv.index("--only")
        only = argv[i + 1]
        argv = argv[:i] + argv[i + 2:]
    ck, over = argv[0], argv[1:]
    print(f"# {ck}, wall cap {wall:.0f} s, overrides {over}")
    print("| diffusion | s | stop | clean | max phi | steps | wall (s) | s per wall minute | RKL2 stages | D splits / step splits | "
          "troubled cells | limiter splits | floors |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for mode in ("explicit", "sts"):
        if only in (None, mode):
            print(one(ck, mode, wall, over), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
