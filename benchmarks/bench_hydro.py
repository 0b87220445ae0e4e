"""Benchmark of the hydrodynamic solver (printed, not asserted).

For 64^2, 128^2, 256^2 and 32^3 cells: cell-steps per second of granhydro.solver (FiPy periodic
grid, neighbour tables from FiPy's face connectivity, SSP-RK3) beside a baseline measured in the
same run: a plain explicit numpy finite-volume update of the same equations (np.roll on the
structured array, forward Euler, the textbook update).  Forward Euler is first order, so to reach
the same accuracy of the shear growth rate as the solver's default step it needs a smaller
step: the factor is measured here on the 1D shear scene and used for the time to solution.

Run:  FIPY_SOLVERS=scipy python benchmarks/bench_hydro.py [--quick]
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


def cell_steps(cells, dim, steps):
    sc = load_scene("cluster_2d.toml" if dim == 2 else "cluster_3d.toml",
                    [f"domain.cells={cells}", f"stop.max_steps={steps}", "output.progress=false"])
    sim = build(sc)
    dt = min(sim.step_limits().values())
    t = time.perf_counter()
    for _ in range(steps):
        sim.advance(dt)
    ts = time.perf_counter() - t
    base = Baseline(build(sc))
    t = time.perf_counter()
    for _ in range(steps):
        base.step(dt)
    tb = time.perf_counter() - t
    N = sim.box.ncells
    return N * steps / ts, N * steps / tb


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
    quick = "--quick" in sys.argv
    print("granhydro hydro benchmark (2 cores shared; numbers vary by machine load)")
    err_solver, fe = shear_error()
    f_match = fe[-1][0]
    print(f"shear-rate error at the default step: solver (SSP-RK3) {err_solver:.3e}; forward Euler baseline:")
    for f, e in fe:
        print(f"   dt factor {f:<8g} error {e:.3e}")
    print(f"=> baseline needs dt x {f_match:g} (i.e. {1 / f_match:g}x the steps) for the same rate accuracy")
    print(f"{'grid':>8} {'solver cell-steps/s':>20} {'baseline cell-steps/s':>22} {'ratio':>7}")
    for cells, dim, steps in ((64, 2, 40), (128, 2, 20), (256, 2, 6 if quick else 10), (32, 3, 6 if quick else 10)):
        s, b = cell_steps(cells, dim, steps)
        print(f"{f'{cells}^{dim}':>8} {s:20.3g} {b:22.3g} {s / b:7.2f}   (per RK3 step the solver does 3 RHS evaluations)")
    # time to solution of the default cluster scene
    sc = load_scene(None, ["output.progress=false"])
    sim = build(sc)
    t = time.perf_counter()
    summ = sim.run(progress=False)
    t_solver = time.perf_counter() - t
    steps = summ["steps"]
    base = Baseline(build(sc))
    dt = min(build(sc).step_limits().values()) * f_match
    nb = 20
    t = time.perf_counter()
    for _ in range(nb):
        base.step(dt)
    per_step = (time.perf_counter() - t) / nb
    t_base = per_step * steps / f_match
    print(f"default cluster scene ({summ['cells']} cells, to s = {summ['scaled_time']:.4g}, {summ['reason']}): "
          f"solver {t_solver:.1f} s ({steps} steps); baseline (estimated from {nb} steps x {steps / f_match:.0f}) "
          f"{t_base:.1f} s; ratio {t_base / t_solver:.2f}")


if __name__ == "__main__":
    main()
