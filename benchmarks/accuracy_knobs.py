"""Cost and error of three knobs without a published study: ``kinetic.cfl``, ``kinetic.collision_dt`` and
``numerics.rhie_chow`` (printed and written, not asserted; docs/accuracy.md, "Three step and face knobs").

In ONE run (so the cost ratios are comparable; the machine is shared, compare ratios within the run):

Kinetic level (``model.level = kinetic``, scaled variables, the default velocity grid 24 x 4.5, Fromm flux):

* the growth/decay rate of a seeded mode, fitted to ``log mode_amplitude`` over s >= s_end/4 (past the
  kinetic transient of the local-Maxwellian start), on three 1D scenes:
  ``shear_decay`` (shear_mode_1d.toml at length 0.5 L_perp, k = 2 k_perp, k l = 0.48, 16 cells, to s = 20:
  a decaying shear mode), ``shear`` (the shipped shear_mode_1d.toml, k = k_perp/2, 32 cells, to s = 20) and
  ``heat`` (the shipped heat_mode_1d.toml, k = k_par/2, 32 cells, to s = 60);
* two references: the kinetic model's own linear theory on the same grid
  (granhydro.kinetic.linear.KineticLinear with the scene's cells: the semi-discrete operator, exact in
  time, so the difference is the time-step error plus the fit's; the same theory exact in x is printed
  for the scale of the cell error), and the most converged run
  (``cfl = 0.1, collision_dt = inf``, same fit window: the transient and any mode leakage cancel);
* error bar: the change of the error when the window is s >= s_end/2 instead;
* knob grids: ``kinetic.cfl`` in CFL with ``collision_dt = inf`` (cfl alone sets dt), ``kinetic.collision_dt``
  in CDT with ``cfl = 1`` (the largest cfl, so that collision_dt binds as far as it can; the row says which
  limit set dt), and the scene's defaults (cfl 0.5, collision_dt 0.25) as the cost reference;
* homogeneous cooling (hcs.toml at the kinetic level, physical variables, to s = 10): there collision_dt is
  the only step limit; error of T against Haff's law (granhydro.hcs), fitted A cdt^p.

Hydrodynamic solver (ssprk3, central convection, the default step rule):

* ``numerics.rhie_chow`` in RC: shear-, heat- and sound-mode rates (sound: Re of the eigenvalue, branch 1)
  against granhydro.stability at the same k, in 1D (the shipped scenes, k = k_perp/2 or k_par/2) and in 2D
  (the same |k| along the box diagonal, k = (1, 1) 2 pi/L, so that both axes' faces carry the correction),
  at N = 8 and 32 cells per wavelength along an axis (k_a dx = 0.79 and 0.20); the change against
  rhie_chow = 0 with its error bar (the change of that difference when fitting over s >= s_end/2 only);
* cost: CPU time per cell-step of the 2D default cluster scene at 96^2 (40 steps, best of 3);
* a stability probe: a density checkerboard on 32 cells of 1 l at the step rule's largest knobs
  (cfl 1.5, fourier 1.2, collision_dt 2) and at the defaults: its amplitude after s = 20.

Writes docs/figures/accuracy_knobs.csv (one row per run) and prints markdown tables.

Run:  FIPY_SOLVERS=scipy NUMBA_NUM_THREADS=1 python benchmarks/accuracy_knobs.py      (~3-4 min CPU)
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from granhydro.hcs import HCS
from granhydro.kinetic import KineticSimulation
from granhydro.kinetic.linear import KineticLinear
from granhydro.output import run_metadata, write_csv
from granhydro.scene import load_scene
from granhydro.solver import Simulation, build
from granhydro.solver.initial import longitudinal_mode

FIG = Path(__file__).resolve().parents[1] / "docs" / "figures"

CFL = [0.1, 0.25, 0.5, 1.0]
CDT = [0.05, 0.1, 0.25, 0.5, 1.0, 2.0]
RC = [0.0, 0.1, 0.25, 0.5, 1.0]
KIN_SCENES = {  # name: (case, overrides)
    "shear_decay": ("shear_mode_1d.toml", ["domain.length=0.5", "domain.cells=16", "stop.scaled_time=20"]),
    "shear": ("shear_mode_1d.toml", ["stop.scaled_time=20"]),
    "heat": ("heat_mode_1d.toml", []),
}
FINEST = ["kinetic.cfl=0.1", "kinetic.collision_dt=inf"]
BASE = ["model.level=kinetic", "output.progress=false"]


# ------------------------------------------------------------------------------------------
# kinetic level
# ------------------------------------------------------------------------------------------
def _fit(s, a, lo):
    keep = s >= lo * s[-1]
    return float(np.polyfit(s[keep], np.log(a[keep]), 1)[0])


def kinetic_run(case, overrides):
    sc = load_scene(case, BASE + overrides)
    sim = KineticSimulation(sc)
    lim = sim.step_limits()
    binds = min(lim, key=lim.get)
    t, c = time.perf_counter(), time.process_time()
    sim.run(out=None, progress=False)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    h = sim.history_columns()
    s, a = np.asarray(h["scaled_time"]), np.asarray(h["mode_amplitude"])
    return {"rate": _fit(s, a, 0.25), "rate_half": _fit(s, a, 0.5), "steps": sim.step, "wall_s": wall, "cpu_s": cpu,
            "dt_scaled": float(np.median(np.asarray(h["dt_scaled"])[1:])), "binds": binds, "sim": sim, "scene": sc}


def kinetic_theory(sim, sc):
    ks = sim.settings
    k = 2 * math.pi * sc.initial.mode / (sim.box.lengths[0] / sim.l_ref)
    lin = KineticLinear(sim.alpha, sc.material.phi, sim.closure, sim.reduction.value, ks.nodes, ks.cutoff,
                        cells=sim.box.ncells, flux=ks.flux.value)
    cont = KineticLinear(sim.alpha, sc.material.phi, sim.closure, sim.reduction.value, ks.nodes, ks.cutoff,
                         cells=None, flux=ks.flux.value)  # exact in x: the cell error of the scene, for scale
    if sim.reduction.value == "plane":
        guess = complex(sc.linear().shear(k))
        return k, float(lin.eigenvalue_near(k, guess, lin.shear_start()).real), \
            float(cont.eigenvalue_near(k, guess, cont.shear_start()).real)
    return k, float(lin.longitudinal(k)[0].real), float(cont.longitudinal(k)[0].real)


def kinetic_studies():
    rows = []
    for name, (case, over) in KIN_SCENES.items():
        runs = {"default": kinetic_run(case, over)}
        for c in CFL:
            runs[f"cfl={c}"] = kinetic_run(case, over + [f"kinetic.cfl={c}", "kinetic.collision_dt=inf"])
        for c in CDT:
            runs[f"collision_dt={c}"] = kinetic_run(case, over + ["kinetic.cfl=1.0", f"kinetic.collision_dt={c}"])
        d = runs["default"]
        t0 = time.process_time()
        k, theory, continuous = kinetic_theory(d["sim"], d["scene"])
        t_theory = time.process_time() - t0
        ref = runs["cfl=0.1"]
        print(f"\n{name}: {case} {' '.join(over)}  k l = {k:.4g}, {d['sim'].box.ncells} cells; kinetic linear theory "
              f"(same grid) {theory:.7g}, exact in x {continuous:.7g} (cell error {theory / continuous - 1:+.2e}; {t_theory:.0f} s CPU); "
              f"finest run (cfl 0.1, collision_dt inf) {ref['rate']:.7g}", flush=True)
        for key, r in runs.items():
            study = "default" if key == "default" else key.split("=")[0]
            row = {"part": "kinetic", "scene": name, "study": study, "setting": key, "k_l": k, "cells": d["sim"].box.ncells,
                   "rate": r["rate"], "reference_theory": theory, "theory_exact_in_x": continuous, "reference_finest": ref["rate"],
                   "err_theory": r["rate"] / theory - 1, "err_theory_bar": abs((r["rate_half"] - r["rate"]) / theory),
                   "err_finest": r["rate"] / ref["rate"] - 1,
                   "err_finest_bar": abs((r["rate_half"] / ref["rate_half"] - 1) - (r["rate"] / ref["rate"] - 1)),
                   "dt_scaled": r["dt_scaled"], "binds": r["binds"], "steps": r["steps"], "cpu_s": r["cpu_s"],
                   "wall_s": r["wall_s"], "steps_ratio": r["steps"] / d["steps"], "cpu_ratio": r["cpu_s"] / d["cpu_s"],
                   "wall_ratio": r["wall_s"] / d["wall_s"]}
            rows.append(row)
            print(f"  {key:18s} dt* {r['dt_scaled']:.4g} ({r['binds']:14s}) rate {r['rate']:.8g}  vs theory {row['err_theory']:+.2e}"
                  f" +- {row['err_theory_bar']:.1e}  vs finest {row['err_finest']:+.2e} +- {row['err_finest_bar']:.1e}  "
                  f"steps {r['steps']} ({row['steps_ratio']:.2f}x)  CPU {r['cpu_s']:.2f} s ({row['cpu_ratio']:.2f}x)", flush=True)
    return rows


def kinetic_haff():
    rows = []
    base = None
    for c in ["default"] + CDT:
        over = BASE + ["stop.scaled_time=10"] + ([] if c == "default" else [f"kinetic.collision_dt={c}"])
        sc = load_scene("hcs.toml", over)
        sim = KineticSimulation(sc)
        t = time.process_time()
        sim.run(out=None, progress=False)
        cpu = time.process_time() - t
        m = sc.material
        ref = float(HCS(m.alpha, m.phi, m.T0, m.closure_obj).temperature(sim.physical_time))
        row = {"part": "kinetic_haff", "scene": "hcs", "study": "collision_dt", "setting": f"collision_dt={c}",
               "value": sim.diagnostics()["mean_T"], "reference_theory": ref, "err_theory": sim.diagnostics()["mean_T"] / ref - 1,
               "steps": sim.step, "cpu_s": cpu}
        if c == "default":
            base = row
            continue
        row["steps_ratio"] = row["steps"] / base["steps"]
        rows.append(row)
    cd = np.array(CDT)
    e = np.abs([r["err_theory"] for r in rows])
    p, lnA = np.polyfit(np.log(cd), np.log(e), 1)
    print(f"\nkinetic Haff (hcs.toml, physical variables, s = 10; default collision_dt 0.25: {base['steps']} steps): "
          f"|T/T_Haff - 1| = {math.exp(lnA):.3g} cdt^{p:.2f}")
    for r in rows:
        print(f"  {r['setting']:18s} err {r['err_theory']:+.3e}  steps {r['steps']} ({r['steps_ratio']:.2f}x)  CPU {r['cpu_s']:.3f} s")
    return rows, (math.exp(lnA), p)


# ------------------------------------------------------------------------------------------
# hydrodynamic solver: numerics.rhie_chow
# ------------------------------------------------------------------------------------------
CASES = {"shear": "shear_mode_1d.toml", "heat": "heat_mode_1d.toml", "sound": "heat_mode_1d.toml"}
S_END = {"shear": 40.0, "heat": 60.0, "sound": 60.0}


def _fits(s, a):
    s, a = np.asarray(s), np.asarray(a)
    full = float(np.polyfit(s, np.log(a), 1)[0])
    keep = s >= 0.5 * s[-1]
    return full, float(np.polyfit(s[keep], np.log(a[keep]), 1)[0])


def hydro_1d(fam, N, rc):
    over = [f"domain.cells={N}", f"numerics.rhie_chow={rc}", "output.progress=false"]
    if fam == "sound":
        over.append("initial.branch=1")
    sc = load_scene(CASES[fam], over)
    sim = build(sc)
    t = time.process_time()
    sim.run(progress=False)
    cpu = time.process_time() - t
    h = sim.history_columns()
    full, half = _fits(h["scaled_time"], h["mode_amplitude"])
    if fam == "shear":
        lin = sc.linear()
        ref = float(lin.shear(2 * math.pi / sim.box.lengths[0] * lin.l))
    else:
        ref = float(longitudinal_mode(sim)[0].real)
    return full, half, ref, sim.step, cpu


def hydro_2d(fam, N, rc):
    """The 1D scene's mode along the diagonal of a square 2D box with the same |k| (both axes' faces active)."""
    over = ["domain.dimension=2", f"domain.length={2 * math.sqrt(2)}", f"domain.cells={N}", "initial.kind=noise",
            f"numerics.rhie_chow={rc}", f"stop.scaled_time={S_END[fam]}", "output.progress=false", "output.structure_factor=off"]
    sc = load_scene(CASES[fam], over)
    sim0 = Simulation(sc)
    x, y = sim0.box.centers
    k1 = 2 * math.pi / sim0.box.lengths[0]
    ph = k1 * (x + y)
    lin = sc.linear()
    kl = math.sqrt(2) * k1 * lin.l
    ek, ep = np.array([1.0, 1.0]) / math.sqrt(2), np.array([1.0, -1.0]) / math.sqrt(2)
    if fam == "shear":
        A = 1e-3
        rho, th, u = 0 * x, 0 * x, A * np.cos(ph)[None, :] * ep[:, None]
        ref, left = float(lin.shear(kl)), None
    else:
        A = sc.initial.amplitude
        br = 0 if fam == "heat" else 1
        lam, vec = lin.longitudinal_modes(kl)
        left = np.linalg.inv(vec)[br]
        v = vec[:, br] / np.max(np.abs(vec[:, br]))
        e = np.exp(1j * ph)
        rho, th, u = A * np.real(v[0] * e), A * np.real(v[2] * e), (A * np.real(v[1] * e))[None, :] * ek[:, None]
        ref = float(lam[br].real)
    n, T, U = sim0.n_mean * (1 + rho), sim0.T_ref * (1 + th), math.sqrt(2 * sim0.T_ref) * u
    Q = np.stack([n, n * U[0], n * U[1], 1.5 * n * T + 0.5 * n * np.sum(U * U, axis=0)])
    sim = Simulation(sc, Q=Q)
    cph = np.exp(-1j * ph) * 2 / x.size

    def amp():
        f = sim.fields()
        if fam == "shear":
            return abs(np.sum((ep[0] * f["u"][0] + ep[1] * f["u"][1]) * cph))
        X = np.array([np.sum(f["rho"] * cph), np.sum((ek[0] * f["u"][0] + ek[1] * f["u"][1]) * cph), np.sum((f["theta"] - 1) * cph)])
        return abs(left @ X)

    s_end = S_END[fam]
    S, Aa = [sim.scaled_time], [amp()]
    t = time.process_time()
    while sim.scaled_time < s_end * (1 - 1e-12):
        sim.take_step(s_end)
        S.append(sim.scaled_time)
        Aa.append(amp())
    cpu = time.process_time() - t
    full, half = _fits(S, Aa)
    return full, half, ref, sim.step, cpu


def rhie_chow_studies():
    rows = []
    print("\nnumerics.rhie_chow: mode rates against granhydro.stability (fit over the whole run; bar: s >= s_end/2)")
    for dim, runner in ((1, hydro_1d), (2, hydro_2d)):
        for fam in ("shear", "heat", "sound"):
            for N in (8, 32):
                res = {rc: runner(fam, N, rc) for rc in RC}
                f0, h0, ref, _, _ = res[0.0]
                for rc in RC:
                    full, half, ref, steps, cpu = res[rc]
                    d_full, d_half = full / f0 - 1, half / h0 - 1
                    row = {"part": "rhie_chow", "scene": f"{fam}_{dim}d", "study": "rhie_chow", "setting": f"rhie_chow={rc}",
                           "cells": N, "k_dx": 2 * math.pi / N, "rate": full, "reference_theory": ref,
                           "err_theory": full / ref - 1, "err_theory_bar": abs((half - full) / ref),
                           "change_vs_rc0": d_full, "change_bar": abs(d_half - d_full), "steps": steps, "cpu_s": cpu}
                    rows.append(row)
                    print(f"  {dim}D {fam:5s} N {N:2d} rc {rc:<4g} rate {full:+.8g} (theory {ref:+.7g}) err {row['err_theory']:+.3e} "
                          f"+- {row['err_theory_bar']:.1e}  change vs rc 0 {d_full:+.2e} +- {row['change_bar']:.1e}  steps {steps}", flush=True)
    return rows


def rhie_chow_cost(repeats=3):
    """CPU per cell-step, 2D default cluster scene at 96^2, 40 steps (after one warm-up run)."""
    out = {}
    for rc in [0.25] + RC:  # the first is a warm-up (compile / cache load)
        best = math.inf
        for _ in range(repeats):
            sim = build(load_scene("default_cluster_2d.toml", ["domain.cells=96", "stop.max_steps=40", f"numerics.rhie_chow={rc}",
                                                               "output.progress=false", "output.structure_factor=off"]))
            t = time.process_time()
            sim.run(progress=False)
            best = min(best, (time.process_time() - t) / (sim.box.ncells * sim.step))
        out[rc] = best
    print("\nrhie_chow cost, 2D default cluster 96^2, 40 steps, best of 3, CPU per cell-step: "
          + ", ".join(f"rc {rc:g}: {v * 1e9:.0f} ns ({v / out[0.25]:.3f}x)" for rc, v in out.items()))
    return out


def checkerboard(rc, knobs):
    sc = load_scene("heat_mode_1d.toml", ["initial.kind=hcs", "domain.length_unit=l", "domain.length=32", "stop.scaled_time=20",
                                          f"numerics.rhie_chow={rc}", "output.progress=false", *knobs])
    sim0 = Simulation(sc)
    Q = sim0.Q.copy()
    sign = (-1.0) ** np.arange(Q.shape[1])
    n, T = Q[0] * (1 + 1e-3 * sign), Q[-1] / (1.5 * Q[0])
    Q[0], Q[1], Q[-1] = n, 0.0, 1.5 * n * T
    sim = Simulation(sc, Q=Q)  # the step rule's von Neumann check ran here and accepted the setting
    a0 = abs(np.mean(sim.fields()["rho"] * sign))
    try:
        sim.run(progress=False)
        ratio = abs(np.mean(sim.fields()["rho"] * sign)) / a0
    except Exception as exc:  # an unphysical state: report, do not stop the study
        ratio = f"stopped: {type(exc).__name__}"
    lim = sim.step_limits()
    return ratio, sim.step, min(lim, key=lim.get)


def rhie_chow_stability():
    rows = []
    print("\nrhie_chow stability: checkerboard (-1)^i of 1e-3 in n, 32 cells of 1 l, amplitude after s = 20")
    for label, knobs in (("defaults", []), ("cfl 1.5, fourier 1.0, collision_dt 2", ["numerics.cfl=1.5", "numerics.fourier=1.0", "numerics.collision_dt=2"]),
                         ("cfl 1.5, fourier 1.2, collision_dt 2", ["numerics.cfl=1.5", "numerics.fourier=1.2", "numerics.collision_dt=2"])):
        for rc in RC + [0.75]:
            ratio, steps, binds = checkerboard(rc, knobs)
            rows.append({"part": "rhie_chow_stability", "scene": "checkerboard_1d", "study": label, "setting": f"rhie_chow={rc}",
                         "value": ratio if isinstance(ratio, float) else float("nan"), "steps": steps, "binds": binds})
            print(f"  {label:36s} rc {rc:<4g} steps {steps:4d} ({binds}) amplitude ratio {ratio if isinstance(ratio, str) else f'{ratio:.3g}'}", flush=True)
    return rows


def main():
    FIG.mkdir(parents=True, exist_ok=True)
    t0 = time.process_time()
    rows = kinetic_studies()
    haff_rows, (A, p) = kinetic_haff()
    rows += haff_rows
    rows += rhie_chow_studies()
    cost = rhie_chow_cost()
    rows += rhie_chow_stability()
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    cols = {k: [r.get(k, "") for r in rows] for k in keys}
    sc = load_scene("shear_mode_1d.toml")
    meta = run_metadata(sc.material.alpha, sc.material.phi, sc.material.closure_obj,
                        machine="shared 2-core machine, one thread: compare ratios within this run",
                        error="relative rate error vs the kinetic model's semi-discrete linear theory / the finest run / granhydro.stability; Haff T at s = 10",
                        fit_kinetic_haff=f"{A:.4g} cdt^{p:.3f}",
                        rhie_chow_cpu_per_cell_step_ns=" ".join(f"{rc:g}:{v * 1e9:.1f}" for rc, v in cost.items()))
    write_csv(FIG / "accuracy_knobs.csv", cols, meta=meta)
    print(f"\nwrote {FIG / 'accuracy_knobs.csv'}; total CPU {time.process_time() - t0:.0f} s")


if __name__ == "__main__":
    main()
