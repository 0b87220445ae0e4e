"""Observables of a scene DSMC replica: the diagnostics row and the window snapshot (read-only).

Code units ``m = sigma = k_B = 1``; ``theta = T/T_H`` and the mode amplitude in granhydro's
scaled units (``u = U / v0_H``), ``T_H`` Haff's law of the scene's reference HCS.
"""
from __future__ import annotations

import math

import numpy as np

from granhydro.closures import phi_from_n

from .sampling import to_physical
from .cellsize import cell_over_l
from .stepsize import local_step

__all__ = ["diagnostics", "make_snapshot"]


def diagnostics(sim) -> dict:
    """One diagnostics row of replica ``sim`` (read-only): conservation, temperatures, a2, mode, counters."""
    v = sim.physical_velocities()
    N = sim.N
    T_H = sim.T_H()
    v0H = math.sqrt(2.0 * T_H)
    wbox = sim.n_mean * (float(np.prod(sim.out_grid.lengths)) if sim.out_grid.lengths else 1.0) / N
    cells = sim.out_cells()
    nc = sim.out_grid.ncells
    cnt = np.bincount(cells, minlength=nc)
    sv = np.stack([np.bincount(cells, v[q], minlength=nc) for q in range(3)])
    sp2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
    occ = cnt > 0
    Uc2 = np.sum(sv[:, occ] ** 2, axis=0) / cnt[occ]  # N_c |U_c|^2
    dof = N - int(np.count_nonzero(occ))
    mean_T = (float(sp2.sum()) - float(Uc2.sum())) / (3.0 * max(dof, 1))
    flow = 0.5 * wbox * max(float(Uc2.sum()) - 3.0 * mean_T * int(np.count_nonzero(occ)), 0.0)
    vbar = v.mean(axis=1, keepdims=True)
    V2 = np.sum((v - vbar) ** 2, axis=0)
    m2 = float(V2.mean())
    n_cells = cnt * sim.w_out
    row = {
        "step": sim.step_count,
        "scaled_time": sim.s,
        "time": sim.time,
        "collisions_per_particle": sim.collisions_per_particle,
        "dt_scaled": sim.ds,
        "mass": N * wbox,
        "momentum_x": float(v[0].sum()) * wbox,
        "momentum_y": float(v[1].sum()) * wbox,
        "momentum_z": float(v[2].sum()) * wbox,
        "energy": 0.5 * float(sp2.sum()) * wbox,
        "mean_T": mean_T,
        "T_H": T_H,
        "min_n": float(n_cells.min()),
        "max_n": float(n_cells.max()),
        "max_phi": float(phi_from_n(n_cells.max())),
        "flow_kinetic_energy": flow,
    }
    if sim._mode is not None:
        A = sim._mode(sim.x, v, v0H, T_H)
        row["mode_amplitude"] = abs(A)
        row["mode_real"] = A.real
    row.update({
        "theta_mean": mean_T / T_H,
        "a2": 0.6 * float(np.dot(V2, V2)) / N / (m2 * m2) - 1.0,
        "collisions": sim.collisions,
        "candidates": sim.counters.candidates,
        "violations": sim.counters.violations,
        "omega_max": sim.omega_max,
        "max_phi_smoothed": float(phi_from_n(sim.density.n_bar.max())),
        "cell_over_l": cell_over_l(sim),
        "step_local": local_step(sim)[0],
        "subcells": sim.subcells,
    })
    if getattr(sim, "walls", None) is not None:  # cumulative wall energies and impulses (dsmc/walls.py)
        row.update(sim.walls.row(sim))
    return row


def make_snapshot(sim, scaled: dict, err: dict, steps: int, replicas: int, step: int, time: float,
                  s: float, cpp: float):
    """A granhydro :class:`~granhydro.output.Snapshot` of window fields with ``<name>_stderr`` arrays."""
    from granhydro.output import Snapshot

    T_H = sim.T_H(time)
    val, se = to_physical(scaled, err, sim.n_mean, T_H, phi_from_n)
    g = sim.box.to_grid
    cd = {}
    for name in ("n", "phi", "T", "theta", "U", "p", "count", "P_kinetic_diag", "P_kinetic_off",
                 "P_collisional_diag", "P_collisional_off", "q_kinetic", "q_collisional"):
        for key, src in ((name, val), (f"{name}_stderr", se)):
            a = np.asarray(src[name], dtype=float)
            a = g(a)
            if a.ndim == sim.out_grid.dimension + 1 and np.asarray(src[name]).ndim == 2:
                a = np.moveaxis(a, 0, -1)
            cd[key] = a
    meta = sim.meta()
    meta.update(step=step, time=time, scaled_time=s, T_H=T_H, window_steps=steps, window_replicas=replicas,
                stderr="across replicas" if replicas > 1 else (
                    f"over {sim.cfg.blocks} sub-blocks of the window, treated as independent: a LOWER BOUND (at the "
                    f"defaults 0.24-0.5x the true error, docs/accuracy.md); error bars need replicas (--replicas >= 3)"))
    return Snapshot(step=step, time=time, scaled_time=s, collisions_per_particle=cpp,
                    lengths=sim.out_grid.lengths, shape=sim.out_grid.shape, cell_data=cd, field_data=meta)
