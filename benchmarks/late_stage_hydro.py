"""The cost of robustness in the late cluster stage: numerics.positivity on/off at dx = 1, 2, 4 l (2D).

The packaged default 2D cluster scene (alpha 0.9, phi 0.1, side 3 L_max = 122.7 sigma, Carnahan-Starling,
velocity noise) with the cells chosen for dx = 1, 2, 4 l, run without the max_phi stop, to the
closure's limit (phi > 0.49: the run stops with the closure's message) or s = 400 (or a wall-clock
cap): per run the wall time, the scaled time at which max phi first reaches 0.4, the largest phi
reached, how it stopped (clean: the closure's limit or the stop time; a state error otherwise: T < 0
...), the troubled cells, step splits and energy floors of the limiter, and the in-run cluster
statistics' onset time against linear theory.

Run:  FIPY_SOLVERS=scipy NUMBA_NUM_THREADS=1 nice -n 10 python benchmarks/late_stage_hydro.py [dx/l ...] [--wall SECONDS] [--sts]
      [--cap C,C,...] [--positivity on|off|both] [--case cluster_3d.toml] [key=value ...]
(``--sts``: the limited runs once with ``numerics.diffusion = "explicit"`` and once with ``"sts"``, the
super-time-stepped diffusion of granhydro/solver/sts.py, instead of limiter off/on; ``--cap``: each run
once per ``numerics.knudsen_cap`` value (default 0, off); ``--positivity``: which limiter settings (default
both); ``--case``: another cluster case, e.g. ``cluster_3d.toml`` (3D, 40^3, dx = 2.5 l: give ``2.5``, or
another dx/l for other cells), ``stop.max_phi`` lifted as for the 2D scene.)  The wall cap is the run loop's
``stop.wall_time`` (wall clock); the table gives the CPU time of the process beside it (one thread:
``NUMBA_NUM_THREADS=1``, the fair figure on a loaded machine).
(printed, not asserted; a shared machine: wall times are loaded, compare within one run)
"""
from __future__ import annotations

import math
import sys
import tempfile
import time

from granhydro.scene import load_scene
from granhydro.solver import build


CASE = "default_cluster_2d.toml"


def cells_for(dx_l: float) -> int:
    sc = load_scene(CASE)
    return max(8, int(round(sc.box_sigma()[0] / (dx_l * sc.linear().l))))


def one(dx_l: float, positivity: bool, wall_cap: float, extra=()) -> dict:
    cells = cells_for(dx_l)
    sc = load_scene(CASE, [f"domain.cells={cells}", "stop.max_phi=1", "stop.scaled_time=400",
                                                f"stop.wall_time={wall_cap}", "output.progress=false", "output.diagnostics_every=5",
                                                "output.vtk=false", f"numerics.positivity={'true' if positivity else 'false'}", *extra])
    sim = build(sc)
    if sim.kernel == "numba":
        sim.model.rhs(sim.Q)  # compile / load the kernels before the clocks start
    t, cpu = time.perf_counter(), time.process_time()
    clean = True
    with tempfile.TemporaryDirectory() as out:
        try:
            summ = sim.run(out=out, progress=False)
            reason = summ["reason"]
            onset = summ.get("clusters", {}) or {}
        except Exception as exc:  # SimulationError: the closure's limit (clean, the model's range) or a state error
            msg = str(exc)
            onset = getattr(exc, "clusters", None) or {}
            if "phi = " in msg and "outside the valid range" in msg:
                reason = "closure limit (phi > 0.49)"
            else:
                clean = False
                reason = "error: " + (msg.split(": ", 1)[1].split(" in cell")[0] if ": " in msg else msg)
    wall, cpu = time.perf_counter() - t, time.process_time() - cpu
    h = sim.history_columns()
    s, phi = list(h["scaled_time"]), list(h["max_phi"])
    s04 = next((a for a, b in zip(s, phi) if b >= 0.4), math.nan)
    lim = sim.limiter
    d = sim.diagnostics()
    return dict(cells=cells, dx_l=sim.box.dx[0] / sc.linear().l, positivity=positivity, reason=reason, clean=clean, s=sim.scaled_time,
                s04=s04, max_phi=max(phi + [d["max_phi"]]), wall=wall, cpu=cpu, steps=sim.step,
                limited=lim.limited_cells if lim else 0, splits=lim.splits if lim else 0, floored=lim.floored_cells if lim else 0,
                onset=onset.get("onset_measured", math.nan), onset_lin=onset.get("onset_predicted", math.nan),
                L_l=d.get("L_cluster_l", math.nan))


def _option(argv, flag, default):
    if flag not in argv:
        return argv, default
    i = argv.index(flag)
    return argv[:i] + argv[i + 2:], argv[i + 1]


def main(argv):
    global CASE
    argv, wall_cap = _option(argv, "--wall", "1800")
    argv, caps = _option(argv, "--cap", "0")
    argv, positivity = _option(argv, "--positivity", "both")
    argv, CASE = _option(argv, "--case", CASE)
    wall_cap = float(wall_cap)
    caps = [float(c) for c in caps.split(",")]
    sts = "--sts" in argv
    over = [a for a in argv if "=" in a]  # key=value overrides of every run, e.g. numerics.fourier=1
    argv = [a for a in argv if a != "--sts" and "=" not in a]
    dxs = [float(x) for x in argv] or [4.0, 2.0, 1.0]
    print(f"# {CASE}, wall cap {wall_cap} s per run, overrides {over}")
    print("| dx/l (cells) | positivity | knudsen_cap | stop | clean | s at stop | s at max phi 0.4 | max phi | steps | wall (s) | CPU (s) | "
          "troubled cells | splits | floored | onset s (linear) | L/l |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    pos_runs = {"both": [False, True], "on": [True], "off": [False]}[positivity]
    for dx in dxs:
        runs = [(True, "explicit"), (True, "sts")] if sts else [(p, "explicit") for p in pos_runs]
        for (pos, diffusion), cap in ((r, c) for r in runs for c in caps):
            r = one(dx, pos, wall_cap, [f"numerics.diffusion={diffusion}", f"numerics.knudsen_cap={cap}", *over])
            print(f"| {r['dx_l']:.2f} ({r['cells']}) | {'on' if pos else 'off'}{', ' + diffusion if sts else ''} | {cap:g} | {r['reason']} | "
                  f"{'yes' if r['clean'] else 'NO'} | "
                  f"{r['s']:.1f} | {r['s04']:.1f} | {r['max_phi']:.3f} | {r['steps']} | {r['wall']:.1f} | {r['cpu']:.1f} | {r['limited']} | "
                  f"{r['splits']} | {r['floored']} | {r['onset']:.1f} ({r['onset_lin']:.1f}) | {r['L_l']:.3g} |", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
