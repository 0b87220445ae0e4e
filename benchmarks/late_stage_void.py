"""The void diffusion limit of the late cluster stage: how stiff the voids are, and what an implicit
treatment of the void cells alone would buy (issue 13; a measurement, not a solver option).

From a late-stage state (a checkpoint, or an ``np.savez`` of ``Simulation.state_arrays()`` beside a
``case.toml``) it prints

1. **the stiffness of the state**: the step limits (CFL, collision, explicit diffusion), the cells whose
   own explicit diffusion limit ``fourier / (2 D_i sum 1/dx^2)`` lies below the CFL/collision step
   (``D_i = max((4/3 eta + kappa)/n, 2 lam/(3 n))``, the step rule's diffusivity), as a fraction of the
   grid and in quantiles of ``dt_hyperbolic / dt_i``;
2. **a prototype run** (``--run``): the same state stepped for ``--wall`` CPU seconds twice, (a) the
   explicit scheme as shipped, (b) the explicit scheme with a locally implicit (residual-smoothed)
   update of the void cells: the step is ``min(cfl, collision, dt_max, max(dt_diffusion, dt_void))``,
   ``dt_void`` the explicit diffusion limit of ``K`` times the mean state's diffusivity (``--k``, default
   2), and on every face whose diffusivity ``D_f`` (the face-averaged ``4/3 eta + kappa`` and ``2/3 lam``
   over the lighter cell's density) exceeds the largest stable one at that step, ``D_stab = fourier / (2 dt sum 1/dx^2)``, each stage's increment is smoothed implicitly,
   ``(I - L_beta) dQ~ = dQ`` with ``L_beta`` the conservative face Laplacian of weights
   ``beta_f / dx^2 = dt (D_f - D_stab) / dx^2`` (backward Euler on the part of the diffusion the step
   cannot carry explicitly: for a linear diffusion the stage factor ``z~ = y / (1 + y - m) <= 1``,
   stable at any dt; long waves keep their rate; faces below ``D_stab`` are untouched, so a state
   without such a face is stepped bit for bit as before, and mass, momentum and energy stay
   conservative: ``L_beta`` has zero column sums).  The solve is ``scipy.sparse`` (SuperLU, once per
   step, all variables and stages) on the cells those faces touch.  Printed per run: s reached, max
   phi, steps, CPU seconds, the implicit cells per step and the share of the CPU time in the solve.

Run:  FIPY_SOLVERS=scipy NUMBA_NUM_THREADS=1 nice -n 10 python benchmarks/late_stage_void.py STATE.npz
      [--case CASE.toml] [--run] [--wall S] [--k K] [key=value ...]
(STATE.npz: a checkpoint ``OUT/checkpoints/checkpoint_*.npz`` (its case: ``OUT/case.toml``), or
``late_stage_knudsen.py --save`` output with ``--case``.)  One thread, CPU time: fair on a loaded machine.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np


def _option(argv, flag, default):
    if flag not in argv:
        return argv, default
    i = argv.index(flag)
    return argv[:i] + argv[i + 2:], argv[i + 1]


def load(path, case, over):
    from granhydro.scene import load_scene
    from granhydro.solver.simulation import Simulation

    if case is None:
        from granhydro.output.checkpoint import load_checkpoint

        arrays, _ = load_checkpoint(path)
        case = Path(path).parent.parent / "case.toml"
    else:
        arrays = dict(np.load(path))
    sc = load_scene(str(case), ["stop.max_phi=1", *over])
    return Simulation.from_state(sc, arrays)


def diffusivity(sim, Q):
    """Per cell: the step rule's diffusivity D (Model.dt_limits), from the model's own coefficients."""
    m = sim.model
    n, U, T = m.primitives(Q)
    tr = m.coefficients(n, T)
    return np.maximum((4.0 / 3.0 * tr.eta + tr.kappa) / n, 2.0 * tr.lam / (3.0 * n))


def stiffness(sim):
    nm = sim.scene.numerics
    inv = sum(1.0 / h**2 for h in sim.box.dx)
    lim = sim.step_limits()
    D = diffusivity(sim, sim.Q)
    dt_i = nm.fourier / (2.0 * D * inv)
    dt_h = min(lim["cfl"], lim["collision"])
    r = dt_h / dt_i
    nu = sim.nu_ref
    q = np.quantile(r, [0.5, 0.9, 0.99, 1.0])
    print(f"# s = {sim.scaled_time:.2f}, max phi {sim.max_phi():.3f}, {sim.box.ncells} cells; limits*: cfl {lim['cfl'] * nu:.3e}, "
          f"collision {lim['collision'] * nu:.3e}, diffusion {lim['diffusion'] * nu:.3e} (dt_hyp / dt_diff = {dt_h / lim['diffusion']:.1f})")
    print(f"# cells with their explicit diffusion limit below the CFL/collision step: {np.mean(r > 1):.3f} of the grid; "
          f"dt_hyp/dt_i quantiles 50/90/99/100 %: {q[0]:.2f} / {q[1]:.2f} / {q[2]:.1f} / {q[3]:.1f}; "
          f"cells above 2, 10: {np.mean(r > 2):.3f}, {np.mean(r > 10):.4f}")


class VoidSmoother:
    """The locally implicit smoothing of the prototype (module docstring)."""

    def __init__(self, sim, k_void):
        from granhydro.closures import transport

        self.sim = sim
        box = sim.box
        self.inv = sum(1.0 / h**2 for h in box.dx)
        nmean, Tref = np.array([sim.n_mean]), np.array([sim.T_ref])
        tr = transport(nmean, Tref, sim.alpha, sim.closure, sim.model.transport)
        D_ref = float(np.maximum((4.0 / 3.0 * tr.eta + tr.kappa) / nmean, 2.0 * tr.lam / (3.0 * nmean))[0])
        self.dt_void = sim.scene.numerics.fourier / (2.0 * k_void * D_ref * self.inv)
        self.solve_s, self.cells, self.steps = 0.0, 0, 0
        self.op = None

    def build(self, Q, dt):
        """The factorised ``I - L_beta`` on the touched cells for this step (None: no face above D_stab)."""
        import scipy.sparse as sp
        from scipy.sparse.linalg import splu

        t = time.process_time()
        sim, box = self.sim, self.sim.box
        m = sim.model
        n, U, T = m.primitives(Q)
        tr = m.coefficients(n, T)
        visc = 4.0 / 3.0 * tr.eta + tr.kappa
        D_stab = sim.scene.numerics.fourier / (2.0 * dt * self.inv)
        ii, jj, ww = [], [], []
        for a in range(box.dimension):
            P = box.plus[a]
            # the face's diffusivity as the face flux sees it: face-averaged coefficients over the lighter cell's density
            n_f = np.minimum(n, n[P])
            Df = np.maximum(0.5 * (visc + visc[P]), (2.0 / 3.0) * 0.5 * (tr.lam + tr.lam[P])) / n_f
            act = np.flatnonzero(Df > D_stab)
            ii.append(act)
            jj.append(P[act])
            ww.append(dt * (Df[act] - D_stab) / box.dx[a] ** 2)
        i, j, w = (np.concatenate(x) for x in (ii, jj, ww))
        self.op = None
        if i.size:
            cells = np.unique(np.concatenate([i, j]))
            loc = np.full(box.ncells, -1)
            loc[cells] = np.arange(cells.size)
            li, lj, K = loc[i], loc[j], cells.size
            diag = np.ones(K)
            np.add.at(diag, li, w)
            np.add.at(diag, lj, w)
            A = sp.coo_matrix((np.concatenate([diag, -w, -w]), (np.concatenate([np.arange(K), li, lj]),
                                                                 np.concatenate([np.arange(K), lj, li]))), shape=(K, K)).tocsc()
            self.op = (cells, splu(A))
            self.cells += K
        self.steps += 1
        self.solve_s += time.process_time() - t

    def smooth(self, dQ):
        if self.op is None:
            return dQ
        t = time.process_time()
        cells, lu = self.op
        out = dQ.copy()
        out[:, cells] = lu.solve(np.ascontiguousarray(dQ[:, cells].T)).T
        self.solve_s += time.process_time() - t
        return out


def run(sim, wall, smoother=None):
    from granhydro.solver.model import StateError

    phi_stop = min(sim.closure.phi_max, sim.model.transport.phi_max)
    sim.model.rhs(sim.Q)
    s0, c0, steps, reason = sim.scaled_time, time.process_time(), 0, "CPU cap"
    rhs = sim.model.rhs
    while time.process_time() - c0 < wall:
        first = rhs(sim.Q)
        lim = sim.step_limits(cached=sim.model.last_check)
        if smoother is not None:
            lim["diffusion"] = max(lim["diffusion"], smoother.dt_void)
        dt = min(lim.values())
        try:
            if smoother is None:
                sim.advance(dt, first=first)
            else:
                smoother.build(sim.Q, dt)
                sm = smoother.smooth

                def srhs(Q):
                    dQ, rate = rhs(Q)
                    return sm(dQ), rate

                Q, cst = sim._ssp_step(sim.Q, dt, (sm(first[0]), first[1]), rhs=srhs)
                sim.model.validate(Q)
                sim.Q, sim.step, sim.time, sim.collisions, sim.last_dt = Q, sim.step + 1, sim.time + dt, sim.collisions + cst, dt
        except (StateError, FloatingPointError) as exc:
            reason = f"{type(exc).__name__}: {str(exc)[:90]}"
            break
        steps += 1
        if sim.max_phi() >= phi_stop:
            reason = f"closure limit (max phi {sim.max_phi():.4f})"
            break
    cpu = time.process_time() - c0
    lim_obj = sim.limiter
    extra = ""
    if smoother is not None:
        extra = f", implicit cells per step {smoother.cells / max(smoother.steps, 1):.0f}, solve {100 * smoother.solve_s / cpu:.0f} % of the CPU"
    print(f"| {'void-implicit' if smoother else 'explicit'} | {s0:.2f} -> {sim.scaled_time:.3f} | {sim.max_phi():.3f} | {reason} | {steps} | "
          f"{cpu:.0f} | {60 * (sim.scaled_time - s0) / cpu:.2f} | {lim_obj.limited_cells if lim_obj else 0} / {lim_obj.splits if lim_obj else 0} / "
          f"{lim_obj.floored_cells if lim_obj else 0}{extra} |", flush=True)


def main(argv):
    argv, case = _option(argv, "--case", None)
    argv, wall = _option(argv, "--wall", "300")
    argv, k = _option(argv, "--k", "2")
    go = "--run" in argv
    argv = [a for a in argv if a != "--run"]
    path, over = argv[0], argv[1:]
    sim = load(path, case, over)
    stiffness(sim)
    if not go:
        return
    print(f"| run | s | max phi | stop | steps | CPU (s) | s per CPU min | troubled / splits / floors |")
    print("|---|---|---|---|---|---|---|---|")
    run(load(path, case, over), float(wall))
    run(sim, float(wall), VoidSmoother(sim, float(k)))


if __name__ == "__main__":
    main(sys.argv[1:])
