"""Benchmark of the hydrodynamic solver (printed, not asserted).

1. At 128^2 and 64^3 cells: cell-steps per second of granhydro.solver's SSP-RK3 step (``Simulation.advance``)
   with the compiled right-hand side (numerics.kernel = "numba", all threads and one thread: in 2D the
   whole step in one compiled call and one parallel region, ``CompiledModel.ssp_step``; in 3D the stage
   loop on the specialised central kernel, one parallel region per RHS), the compiled stage loop in 2D
   too (``stages``: the path before the whole-step kernel), the generic compiled kernel, and the numpy
   one ("numpy", solver/model.py), beside a baseline measured in the same run: a plain explicit numpy
   finite-volume update of the same equations (np.roll on the structured array, forward Euler, one RHS
   per step).  Interleaved, best of 4 (--quick: 3), so the ratios hold on a loaded machine.
2. Time to solution of cluster_2d at 128^2 (to its max_phi 0.45) and of cluster_3d at 64^3 to max
   phi 0.3, compiled path (stop.wall_time caps them; the line says where each stopped), against the
   numpy path's per-step cost times the steps.
3. Where a step's time goes (RHS evaluations, stage updates, positivity check, state validation,
   step rule, writers' per-call cost), compiled and numpy paths, 128^2 and 64^3 (the compiled stage
   update includes the scan that its positivity check and validation read; compiled 2D: the run loop's
   RHS for the step limits, then the whole step in one call).
4. The Enskog set (its zeta_U div U term): compiled / numpy cell-steps/s at 128^2, same run.
5. The FiPy IMEX path against the compiled explicit one on the same scene: cluster_2d at 64^2 to
   the same scaled time (s = 20, the linear/early nonlinear phase), wall time and the error of the
   fields against a reference (compiled ssprk3 at a quarter of its default step: cfl, fourier,
   collision_dt / 4), for ssprk3 (compiled and numpy) at its default rule and fipy_imex at its default
   rule and at 2x its step.
6. ``--fe``: the forward-Euler baseline's step factor for the solver's shear-rate accuracy (issue 6).

Run:  FIPY_SOLVERS=scipy python benchmarks/bench_hydro.py [--quick] [--fe] [--parts 1,3,4,5] [--threads N] [--tts-2d-only]
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np

from granhydro.closures import transport
from granhydro.scene import load_scene
from granhydro.solver import build


# ------------------------------------------------------------------------------------------
# baseline: plain numpy FV, np.roll, all velocity components of the resolved axes
# ------------------------------------------------------------------------------------------
class Baseline:
    def __init__(self, sim):
        self.sim = sim
        self.d = sim.box.dimension
        self.dx = sim.box.dx
        self.shape = sim.box.shape
        self.alpha, self.cl, self.gamma = sim.alpha, sim.closure, sim.model.gamma
        self.beta = sim.model.rhie_chow
        self.comps = sim.comps
        self.Q = sim.box.to_grid(sim.Q.copy())

    def rhs(self, Q):
        d, comps = self.d, self.comps
        n = Q[0]
        U = Q[1:-1] / n
        T = (2 / 3) * (Q[-1] / n - 0.5 * np.sum(U * U, axis=0))
        tr = transport(n, T, self.alpha, self.cl)
        p = tr.p
        c = self.sim.model.sound_speed(n, T, tr)
        sh = lambda q, a, s=-1: np.roll(q, s, axis=a)  # noqa: E731  q[i+1] for s=-1
        cg = [[(sh(u, b) - sh(u, b, 1)) / (2 * self.dx[b]) for u in U] for b in range(d)]
        dQ = np.zeros_like(Q)
        e = Q[-1] / n
        for a in range(d):
            h = self.dx[a]
            av = lambda q: 0.5 * (q + sh(q, a))  # noqa: E731
            dd = lambda q: (sh(q, a) - q) / h  # noqa: E731
            G = {(i, j): (dd(U[j]) if i == a else av(cg[i][j])) for i in range(d) for j in range(len(comps))}
            div = sum(G[j, jj] for jj, j in enumerate(comps) if j < d)
            eta = av(tr.eta)
            gp = (sh(p, a) - sh(p, a, 1)) / (2 * h)
            ia = comps.index(a) if a in comps else None
            Fn = (av(n) * av(U[ia]) - self.beta * h / av(c) * (dd(p) - av(gp))) if ia is not None else 0.0
            pf = av(p)
            tauU = 0
            for jj, j in enumerate(comps):
                tau = eta * (G[a, jj] + (G[j, ia] if j < d and ia is not None else 0)) + ((av(tr.kappa) - 2 / 3 * eta) * div if j == a else 0)
                F = Fn * av(U[jj]) - tau + (pf if j == a else 0)
                dQ[1 + jj] -= (F - sh(F, a, 1)) / h
                tauU = tauU + tau * av(U[jj])
            FE = (Fn * av(e) if ia is not None else 0) + (pf * av(U[ia]) if ia is not None else 0) - tauU - av(tr.lam) * dd(T) - av(tr.mu) * dd(n)
            if ia is not None:
                dQ[0] -= (Fn - sh(Fn, a, 1)) / h
            dQ[-1] -= (FE - sh(FE, a, 1)) / h
        dQ[-1] -= 1.5 * n * tr.zeta * T
        dQ[1:-1] += self.gamma * Q[1:-1]
        dQ[-1] += 2 * self.gamma * Q[-1]
        return dQ

    def step(self, dt):
        self.Q = self.Q + dt * self.rhs(self.Q)


def _advance_rate(sim, steps, dt):
    t = time.perf_counter()
    for _ in range(steps):
        sim.advance(dt)
    return sim.box.ncells * steps / (time.perf_counter() - t)


def cell_steps(cells, dim, steps, repeats=3):
    """Cell-steps/s of the compiled path (all threads and 1 thread), the numpy path and the np.roll baseline.

    Same scene, same step, measured interleaved (best of ``repeats``) so that the ratios hold on a loaded machine.
    """
    import numba

    case = "cluster_2d.toml" if dim == 2 else "cluster_3d.toml"
    ov = [f"domain.cells={cells}", "output.progress=false"]
    sims = {k: build(load_scene(case, ov + [f"numerics.kernel={k}"])) for k in ("numba", "numpy")}
    # the compiled stage loop (one parallel region per RHS; the 2D path before CompiledModel.ssp_step)
    sims["stages"] = build(load_scene(case, ov + ["numerics.kernel=numba"]))
    sims["stages"].model.ssp_step = None
    # the generic compiled kernel (neighbour tables, the compiled path before the specialised central kernels)
    sims["generic"] = build(load_scene(case, ov + ["numerics.kernel=numba"]))
    sims["generic"].model._central = None
    sims["generic"].model.ssp_step = None
    dt = min(sims["numpy"].step_limits().values())
    for s in sims.values():
        s.advance(dt)  # warm-up (compilation is cached; first-call overheads out of the timing)
    base = Baseline(sims["numpy"])
    nthreads = numba.get_num_threads()
    best = {k: 0.0 for k in ("numba", "numba_1thread", "stages", "stages_1thread", "generic", "numpy", "baseline")}
    for _ in range(repeats):
        for th, tag in ((nthreads, ""), (1, "_1thread")):
            numba.set_num_threads(th)
            for k in ("numba", "stages"):
                best[k + tag] = max(best[k + tag], _advance_rate(sims[k], steps * 5, dt))
        numba.set_num_threads(nthreads)
        best["generic"] = max(best["generic"], _advance_rate(sims["generic"], steps * 5, dt))
        best["numpy"] = max(best["numpy"], _advance_rate(sims["numpy"], steps, dt))
        t = time.perf_counter()
        for _ in range(steps):
            base.step(dt)
        best["baseline"] = max(best["baseline"], sims["numpy"].box.ncells * steps / (time.perf_counter() - t))
    return best, nthreads


def _best_ms(f, k):
    best = math.inf
    for _ in range(k):
        t = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t)
    return best * 1e3


def breakdown(cells, dim, kernel, k=5):
    """ms per SSP-RK3 step by part (best of ``k`` per part, same state): 3 RHS evaluations, 3 stage
    updates, 3 positivity checks, the state validation, the step rule; writers per call."""
    case = "cluster_2d.toml" if dim == 2 else "cluster_3d.toml"
    sim = build(load_scene(case, [f"domain.cells={cells}", "output.progress=false", f"numerics.kernel={kernel}"]))
    for _ in range(2):
        sim.take_step(math.inf)
    m, Q = sim.model, sim.Q
    combine = getattr(m, "combine", None)
    if combine is None:
        from granhydro.solver.simulation import _combine as combine
    dQ, _ = m.rhs(Q)
    validate = getattr(m, "validate", m.check)
    # the limiter's look at a stage and the end-of-step validation, on the stage just computed (compiled path:
    # both read the stage update's scan; numpy path: PositivityLimiter.troubled and Model.check)
    Qs = combine(Q, Q, dQ, 0.5, 0.5, 1e-3)
    pos = 3 * _best_ms(lambda: sim.limiter.stage(combine, Q, Q, dQ, 0.5, 0.5, 1e-3, Qs), k) if sim.limiter else 0.0
    val = _best_ms(lambda: validate(Qs), k)
    parts = {
        "rhs": 3 * _best_ms(lambda: m.rhs(Q), k),
        "stage update": 3 * _best_ms(lambda: combine(Q, Q, dQ, 0.5, 0.5, 1e-3), k),
        "positivity check": pos,
        "validation": val,
        "step rule": _best_ms(lambda: sim.step_limits(cached=m.last_check), k),
    }
    if getattr(m, "_step", None) is not None:  # the compiled 2D path: the step is one call (its RHS and stage updates inside)
        first = m.rhs(Q)
        dt = min(sim.step_limits(cached=m.last_check).values())
        parts = {"rhs (step limits)": _best_ms(lambda: m.rhs(Q), k),
                 "whole step (ssp_step: stages 2-3 RHS, 3 updates and scans)": _best_ms(lambda: m.ssp_step(Q, dt, sim.stages, first), k),
                 "validation": val, "step rule": parts["step rule"]}
    total = _best_ms(lambda: sim.take_step(math.inf), max(2, k // 2))
    writers = {"diagnostics row (per call)": _best_ms(sim.diagnostics, 3), "snapshot fields (per call)": _best_ms(sim.snapshot, 2)}
    return parts, total, writers, sim.scene.output.diagnostics_every


def imex_vs_explicit(cells=64, s_end=20.0):
    """Rows ``(label, steps, wall s, relative field error)`` on cluster_2d at ``cells``^2 to scaled time ``s_end``."""
    base = [f"domain.cells={cells}", f"stop.scaled_time={s_end}", "stop.max_phi=0.45", "output.progress=false"]
    ref_ov = ["numerics.kernel=numba", "numerics.cfl=0.125", "numerics.fourier=0.125", "numerics.collision_dt=0.125"]
    runs = [("reference: ssprk3 compiled, step / 4", ref_ov),
            ("ssprk3 compiled (numba), default rule", ["numerics.kernel=numba"]),
            ("ssprk3 numpy path, default rule", ["numerics.kernel=numpy"]),
            ("fipy_imex (bicgstab 1e-10), default rule", ["numerics.time_scheme=fipy_imex"]),
            ("fipy_imex, cfl 1.0 (2x its step)", ["numerics.time_scheme=fipy_imex", "numerics.cfl=1.0"])]
    out, ref = [], None
    for label, ov in runs:
        sim = build(load_scene("cluster_2d.toml", base + ov))
        t = time.perf_counter()
        summ = sim.run(progress=False)
        w = time.perf_counter() - t
        n, U, T = sim.model.primitives(sim.Q)
        fields = (n, U, T)
        if ref is None:
            ref = fields
        err = max(float(np.linalg.norm(a - b) / np.linalg.norm(b - np.mean(b))) for a, b in ((n, ref[0]), (U, ref[1]), (T, ref[2])))
        out.append((label, summ["steps"], w, err, summ["scaled_time"]))
    return out


def time_to_solution(case, overrides, kernel, wall):
    """Run a scene to its stop (or ``wall`` seconds); (summary, wall seconds, last max phi)."""
    sc = load_scene(case, overrides + [f"numerics.kernel={kernel}", "output.progress=false", f"stop.wall_time={wall}"])
    sim = build(sc)
    t = time.perf_counter()
    summ = sim.run(progress=False)
    return summ, time.perf_counter() - t, sim.history[-1]["max_phi"]


def shear_error(scheme_factor=None, cells=32):
    """(rate error of the solver at its default step, the FE step factor that matches it)."""
    from granhydro.stability import LinearHCS  # noqa: F401

    sc = load_scene("shear_mode_1d.toml", ["output.progress=false"])
    sim = build(sc)
    sim.run(progress=False)
    h = sim.history_columns()
    lin = sc.linear()
    lam = float(lin.shear(2 * math.pi / sim.box.lengths[0] * lin.l))
    err_solver = abs(np.polyfit(h["scaled_time"], np.log(h["mode_amplitude"]), 1)[0] / lam - 1)
    out = []
    for f in (1.0, 0.5, 0.25, 0.125, 0.0625, 0.03125):
        b = Baseline(build(sc))
        dt = f * min(sim.__class__(sc).step_limits().values())
        s_end = sc.stop.scaled_time / sim.nu_ref
        t, amps, ts = 0.0, [], []
        k = 2 * math.pi / sim.box.lengths[0]
        x = sim.box.to_grid(sim.box.centers)[0]
        while t < s_end - 1e-12:
            step = min(dt, s_end - t)
            b.step(step)
            t += step
            u = b.Q[1] / b.Q[0] / math.sqrt(2 * sim.T_ref)
            amps.append(abs(np.sum(u * np.exp(-1j * k * x))))
            ts.append(t * sim.nu_ref)
        err = abs(np.polyfit(ts, np.log(amps), 1)[0] / lam - 1)
        out.append((f, err))
        if err <= err_solver * 1.05:
            break
    return err_solver, out


def main():
    import os

    quick = "--quick" in sys.argv
    parts = {1, 2, 3, 4}
    if "--parts" in sys.argv:
        parts = {int(x) for x in sys.argv[sys.argv.index("--parts") + 1].split(",")}
    if "--threads" in sys.argv:
        import numba

        numba.set_num_threads(int(sys.argv[sys.argv.index("--threads") + 1]))
    print(f"load average {os.getloadavg()[0]:.1f} {os.getloadavg()[1]:.1f} {os.getloadavg()[2]:.1f} at start")
    print("granhydro hydro benchmark (2 cores shared by several engineers: absolute numbers are loaded; use the same-run ratios)")
    if 1 in parts:
        print("\n1. cell-steps/s, SSP-RK3 steps (3 RHS each) of the cluster scenes; baseline: np.roll forward Euler (1 RHS per step)")
        print(f"{'grid':>6} {'numba':>9} {'1 thr':>9} {'stages':>9} {'1 thr':>9} {'generic':>9} {'numpy':>9} {'np.roll':>9} "
              f"{'numba/numpy':>12} {'1thr/numpy':>11} {'stages/numpy':>13} {'1thr/numpy':>11} {'numba/stages':>13} {'1thr/1thr':>10} "
              f"{'generic/numpy':>14} {'numba/np.roll':>14}")
        for cells, dim, steps in ((128, 2, 4 if quick else 10), (64, 3, 2 if quick else 4)):
            b, nt = cell_steps(cells, dim, steps, repeats=3 if quick else 4)
            print(f"{f'{cells}^{dim}':>6} {b['numba']:9.3g} {b['numba_1thread']:9.3g} {b['stages']:9.3g} {b['stages_1thread']:9.3g} "
                  f"{b['generic']:9.3g} {b['numpy']:9.3g} {b['baseline']:9.3g} "
                  f"{b['numba'] / b['numpy']:12.2f} {b['numba_1thread'] / b['numpy']:11.2f} {b['stages'] / b['numpy']:13.2f} "
                  f"{b['stages_1thread'] / b['numpy']:11.2f} {b['numba'] / b['stages']:13.2f} {b['numba_1thread'] / b['stages_1thread']:10.2f} "
                  f"{b['generic'] / b['numpy']:14.2f} {b['numba'] / b['baseline']:14.2f}", flush=True)
            print(f"{'':>6} ({nt} threads; numba: {'the whole step in one call' if dim == 2 else 'the stage loop (3D)'}; stages: "
                  f"the compiled stage loop; generic: the generic compiled kernel, {nt} threads)")
            print(f"{'':>6} issue 13 target: numba >= 10x numpy -> {b['numba'] / b['numpy']:.1f}x with {nt} threads "
                  f"({'met' if b['numba'] >= 10 * b['numpy'] else 'NOT met'}), {b['numba_1thread'] / b['numpy']:.1f}x with 1 thread "
                  f"({'met' if b['numba_1thread'] >= 10 * b['numpy'] else 'NOT met'})", flush=True)
    if 2 in parts:
        print("\n2. time to solution (compiled path; the numpy path's time is estimated from its measured per-step cost)")
        runs = [("cluster_2d.toml", ["domain.cells=128"], 300 if quick else 900),
                ("cluster_3d.toml", ["domain.cells=64", "stop.max_phi=0.3"], 240 if quick else 1800)]
        if "--tts-2d-only" in sys.argv:  # the 64^3 run is long (~20 min on the shared machine)
            runs = runs[:1]
        for case, ov, wall in runs:
            summ, w, phi = time_to_solution(case, ov, "numba", wall)
            sc = load_scene(case, ov + ["numerics.kernel=numpy", "output.progress=false"])
            sim = build(sc)
            dt = min(sim.step_limits().values())
            nb = 3
            t = time.perf_counter()
            for _ in range(nb):
                sim.advance(dt)
            per = (time.perf_counter() - t) / nb
            print(f"{case} {' '.join(ov)}: stop {summ['reason']} at s = {summ['scaled_time']:.4g}, max phi {phi:.3g}, {summ['steps']} steps; "
                  f"numba {w:.1f} s; numpy (estimated, {per * 1e3:.0f} ms/step x {summ['steps']}) {per * summ['steps']:.1f} s; "
                  f"ratio {per * summ['steps'] / w:.1f}")
    if 3 in parts:
        print("\n3. where a step goes (ms per SSP-RK3 step, best of several on the same state; writers per call)")
        for cells, dim in ((128, 2), (64, 3)):
            for kernel in ("numba", "numpy"):
                p, total, w, every = breakdown(cells, dim, kernel, k=3 if quick else 5)
                share = ", ".join(f"{k} {v:.2f} ({100 * v / total:.0f} %)" for k, v in p.items())
                print(f"{cells}^{dim} {kernel}: step {total:.2f} ms = {share}; "
                      + ", ".join(f"{k} {v:.1f} ms" for k, v in w.items()) + f" (diagnostics every {every} steps)")
    if 4 in parts:
        print("\n4. Enskog transport (zeta_U div U term), 128^2 cluster_2d, compiled / numpy, interleaved best of 3")
        ov = ["domain.cells=128", "output.progress=false", "material.transport=enskog"]
        sims = {k: build(load_scene("cluster_2d.toml", ov + [f"numerics.kernel={k}"])) for k in ("numba", "numpy")}
        dt = min(sims["numpy"].step_limits().values())
        for sm in sims.values():
            sm.advance(dt)
        best = {k: 0.0 for k in sims}
        for _ in range(3):
            best["numba"] = max(best["numba"], _advance_rate(sims["numba"], 20, dt))
            best["numpy"] = max(best["numpy"], _advance_rate(sims["numpy"], 4, dt))
        print(f"numba {best['numba']:.3g}, numpy {best['numpy']:.3g} cell-steps/s, ratio {best['numba'] / best['numpy']:.2f} "
              f"(model {type(sims['numba'].model).__name__})")
    if 5 in parts:
        print("\n5. FiPy IMEX vs the compiled explicit path: cluster_2d 64^2 to s = 20; error = max over n, U, T of "
              "|f - f_ref| / |f_ref - mean f_ref| (L2)")
        for label, steps, w, err, s_end in imex_vs_explicit(64, 10.0 if quick else 20.0):
            print(f"  {label:44s} {steps:5d} steps {w:8.2f} s  error {err:.2e}  (s = {s_end:.4g})", flush=True)
    print(f"load average {os.getloadavg()[0]:.1f} {os.getloadavg()[1]:.1f} {os.getloadavg()[2]:.1f} at the end")
    if "--fe" in sys.argv:  # the forward-Euler baseline's step factor for equal shear-rate accuracy (issue 6)
        err_solver, fe = shear_error()
        print(f"shear-rate error at the default step: solver (SSP-RK3) {err_solver:.3e}; forward Euler baseline:")
        for f, e in fe:
            print(f"   dt factor {f:<8g} error {e:.3e}")


if __name__ == "__main__":
    main()
