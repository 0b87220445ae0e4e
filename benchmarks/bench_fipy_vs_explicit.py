"""FiPy implicit steps (time_scheme = fipy_imex) against the explicit SSP-RK3, in the same run (printed, not asserted).

1. Shear mode (shear_mode_1d.toml): error of the measured growth rate vs wall time, for fipy_imex at
   several steps (dt_max) and ssprk3 at its stable steps (default rule, and with the fourier /
   collision numbers raised towards their stability edge).  Errors are given against the
   eigenvalue (space + time) and against the time-converged rate of the same grid (time only:
   ssprk3 at a quarter of its default step).  Three boxes: k = k_perp/2 (dx ~ 1.6 l, the shipped
   resolution), k = 2 k_perp (dx ~ 0.4 l: explicit diffusion-limited) and k = k_perp/2 on 256 cells
   (dx ~ 0.2 l: dt_diffusion ~ dx^2 dominates).
2. Cell-steps per second and scaled time per wall second on the default 2D cluster scene at 64^2 and
   128^2 cells, both schemes, each at its own step rule.
3. Where the FiPy time goes: FiPy assembly (eq.solve minus the linear solve), linear solve, and the
   numpy explicit/remainder parts; with the terms built once (shipped) and rebuilt for every solve
   (the "before").

Run:  FIPY_SOLVERS=scipy python benchmarks/bench_fipy_vs_explicit.py [--quick]
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np

from granhydro.scene import load_scene
from granhydro.solver import build

QUICK = "--quick" in sys.argv


def _rate(sim):
    h = sim.history_columns()
    s, a = np.asarray(h["scaled_time"]), np.asarray(h["mode_amplitude"])
    return float(np.polyfit(s, np.log(a), 1)[0])


def shear(length, cells, s_end, extra):
    sc = load_scene("shear_mode_1d.toml", [f"domain.length={length}", f"domain.cells={cells}", f"stop.scaled_time={s_end}"] + list(extra))
    sim = build(sc)
    t0 = time.perf_counter()
    out = sim.run(progress=False)
    wall = time.perf_counter() - t0
    lin = sim.scene.linear()
    lam = float(lin.shear(2 * math.pi / sim.box.lengths[0] * lin.l))
    return _rate(sim), lam, wall, out["steps"]


def part1():
    print("== 1. shear-mode growth rate: error vs wall time (1D, u_y(x)) ==")
    boxes = [(2.0, 32, 40.0, "k = k_perp/2, 32 cells (shipped)"), (0.5, 32, 15.0, "k = 2 k_perp, 32 cells")]
    if not QUICK:
        boxes.append((2.0, 256, 20.0, "k = k_perp/2, 256 cells (dx ~ 0.2 l)"))
    for length, cells, s_end, label in boxes:
        ref, lam, _, _ = shear(length, cells, s_end, ["numerics.collision_dt=0.125", "numerics.fourier=0.125", "numerics.cfl=0.125"])
        print(f"-- {label}: eigenvalue {lam:.6g}, time-converged rate of this grid {ref:.6g}")
        print(f"   {'scheme':<34} {'steps':>6} {'wall s':>8} {'err vs eig':>11} {'time err':>10}")
        rows = [("ssprk3 default rule", ["numerics.time_scheme=ssprk3"]),
                ("ssprk3 fourier=1.0 collision_dt=1", ["numerics.time_scheme=ssprk3", "numerics.fourier=1.0", "numerics.collision_dt=1.0"])]
        steps = (0.5, 2.0) if QUICK else (0.25, 0.5, 1.0, 2.0, 4.0)
        for ds in steps:
            rows.append((f"fipy_imex dt_max={ds} (cfl 1.5)", ["numerics.time_scheme=fipy_imex", "numerics.cfl=1.5", f"numerics.dt_max={ds}"]))
        rows.append(("fipy_imex default rule", ["numerics.time_scheme=fipy_imex"]))
        base = None
        for name, ov in rows:
            r, _, wall, nst = shear(length, cells, s_end, ov)
            if base is None:
                base = wall
            print(f"   {name:<34} {nst:>6} {wall:>8.3f} {abs(r / lam - 1):>11.2e} {abs(r / ref - 1):>10.2e}   wall/ssprk3 {wall / base:6.1f}")


def cluster(cells, scheme, steps, rebuild=False):
    sc = load_scene("default_cluster_2d.toml", [f"domain.cells={cells}", f"stop.max_steps={steps}", f"numerics.time_scheme={scheme}"])
    sim = build(sc)
    if rebuild:
        sim.imex.terms.rebuild_terms = True
    sim.run(progress=False, out=None)  # warm-up step count excluded below
    t0 = time.perf_counter()
    s0 = sim.scaled_time
    if sim.imex is not None:
        tm = sim.imex.terms
        tm.equation_seconds = tm.solver.solve_seconds = sim.imex.explicit_seconds = 0.0
    out = sim.run(progress=False)
    wall = time.perf_counter() - t0
    info = {"wall": wall, "steps": out["steps"], "ds": sim.scaled_time - s0, "cells": sim.box.ncells}
    if sim.imex is not None:
        tm = sim.imex.terms
        info.update(fipy=tm.equation_seconds, solve=tm.solver.solve_seconds, explicit=sim.imex.explicit_seconds)
    return info


def part2_3():
    print("\n== 2. default 2D cluster scene: throughput (each scheme at its own step rule) ==")
    sizes = (64,) if QUICK else (64, 128)
    for N in sizes:
        ex = cluster(N, "ssprk3", 10 if QUICK else 30)
        im = cluster(N, "fipy_imex", 3 if QUICK else 8)
        cs_e = ex["cells"] * ex["steps"] / ex["wall"]
        cs_i = im["cells"] * im["steps"] / im["wall"]
        sp_e, sp_i = ex["ds"] / ex["wall"], im["ds"] / im["wall"]
        print(f"-- {N}^2: ssprk3 {cs_e:.3g} cell-steps/s, ds/step {ex['ds'] / ex['steps']:.3g}, {sp_e:.3g} s*/wall-s")
        print(f"   {'':5} fipy_imex {cs_i:.3g} cell-steps/s, ds/step {im['ds'] / im['steps']:.3g}, {sp_i:.3g} s*/wall-s")
        print(f"   ratio fipy/explicit: cell-steps/s {cs_i / cs_e:.3f}, scaled time per wall second {sp_i / sp_e:.3f}")
    print("\n== 3. where the fipy_imex time goes (2D cluster scene) ==")
    for N in sizes:
        for rebuild in (True, False):
            im = cluster(N, "fipy_imex", 3 if QUICK else 6, rebuild=rebuild)
            asm = im["fipy"] - im["solve"]
            other = im["wall"] - im["fipy"] - im["explicit"]
            tag = "terms rebuilt every solve (before)" if rebuild else "terms built once (shipped)      "
            print(f"-- {N}^2, {tag}: {im['wall'] / im['steps'] * 1e3:7.1f} ms/step = FiPy assembly {asm / im['wall']:5.1%}, "
                  f"linear solve {im['solve'] / im['wall']:5.1%}, numpy explicit E {im['explicit'] / im['wall']:5.1%}, "
                  f"numpy stage remainder/other {other / im['wall']:5.1%}; assembly/(assembly+solve) {asm / im['fipy']:5.1%}")


if __name__ == "__main__":
    part1()
    part2_3()
