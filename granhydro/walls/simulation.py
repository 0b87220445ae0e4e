"""``WallSimulation``: a hydrodynamic run of a scene with ``[walls]`` (the periodic solver's interface).

Same state, clocks, diagnostics, snapshot and restart arrays as
:class:`granhydro.solver.Simulation` (it is one: ``take_step``, ``clock``, ``max_phi`` of the run-loop
protocol, :mod:`granhydro.run`), and the same run loop and writers (``Simulation.run``):
``Simulation(scene)`` (hence ``granhydro run CASE`` and :func:`granhydro.solver.build`) builds one
when the scene has a ``[walls]`` section (``Simulation.__new__``).

Clock: physical time ``t`` (code units, ``T_ref = material.T0``); the "scaled time" of the stop
condition and the CSV is ``s = nu_0 t`` with ``nu_0`` the kinetic-model collision frequency at the
initial mean state ``(<n>, T0)`` (a wall scene has no HCS frame).  Initial state: uniform ``n = <n>``
(``material.phi``), ``U = 0``, ``T = T0``.
"""
from __future__ import annotations

import math

import numpy as np

from ..closures import nu, phi_from_n, transport
from ..fields import cell_fields, conserved_row
from ..hcs import mean_free_path_l
from ..scene import AXES, Scene
from ..solver.fixed_clock import FixedClock
from ..solver.simulation import Simulation
from .grid import wall_grid
from .model import ORDER, TABLEAUX, FipyWallTerms, WallModel, imex_step


class WallClock:
    """``s = nu_0 t``: the wall scene's stand-in for the HCS clock (``nu_H`` constant); ``l = v0/nu`` at <n>."""

    def __init__(self, nu0: float, l: float):
        self.nu0 = float(nu0)
        self.l = float(l)  # the length unit l (sigma), as granhydro.hcs.HCS.l
        self.zeta_star = 0.0

    def nu_H(self, t):
        return self.nu0

    def scaled_time(self, t):
        return self.nu0 * np.asarray(t, float)

    def physical_time(self, s):
        return np.asarray(s, float) / self.nu0


class WallSimulation(FixedClock, Simulation):
    """A run on a box with walls (1D or 2D FiPy grid); see :mod:`granhydro.walls.model`."""

    def __init__(self, scene: Scene, Q: np.ndarray | None = None, step: int = 0, time: float = 0.0, collisions: float = 0.0):
        walls = scene.walls
        if walls is None:
            raise ValueError("WallSimulation needs a scene with a [walls] section")
        self._take_material(scene)
        self.walls = walls
        self.nu_ref = self.nu0 = float(nu(self.n_mean, self.T_ref, self.closure, self.transport))  # nu0: the FixedClock rate
        self.hcs = WallClock(self.nu_ref, mean_free_path_l(self.n_mean, self.closure, self.transport))
        self.scaled = False
        d = scene.domain.dimension
        self.box = self.grid = wall_grid(scene.domain.shape(), scene.box_sigma(), tuple(walls.periodic(a) for a in range(d)))
        self.comps = tuple(range(d))
        gvec = np.zeros(d)
        if walls.gravity > 0:
            gvec[AXES.index(walls.gravity_axis)] = -walls.gravity
        nm = scene.numerics
        # the FiPy terms apply the wall conditions; the explicit model reads what they return
        self.model = WallModel(self.grid, self.alpha, self.closure, [], gvec, nm.rhie_chow, self.transport)
        self.terms = FipyWallTerms(self.model, walls, nm.solver.value, float(nm.tolerance))
        self.model.sides = self.terms.sides
        self.imex = None
        self.tableau = TABLEAUX[nm.time_scheme.value]
        self.stages, self.order = (), ORDER[nm.time_scheme.value]
        self._mode = None
        if Q is None:
            N = self.grid.ncells
            Q = np.zeros((2 + d, N))
            Q[0] = self.n_mean
            Q[-1] = 1.5 * self.n_mean * self.T_ref
        self._take_state(Q, step, time, collisions)
        self.model.update_jump(self.Q)  # a restart recomputes the jump's wall value from its state

    # clocks: s = nu_0 t, physical variables (FixedClock, rate nu0 = nu_ref)

    # --- fields and diagnostics ---------------------------------------------------------------
    def fields(self) -> dict:
        n, U, T = self.model.primitives(self.Q)
        U3 = np.zeros((3, self.grid.ncells))
        U3[: self.grid.dimension] = U
        p = transport(n, T, self.alpha, self.closure, self.transport).p
        return cell_fields(n, T, U3, p, self.n_mean, self.walls.T_w)

    def energy_budget(self) -> dict:
        """Wall heat input, bulk dissipation ``int 3/2 n zeta T`` and gravity work (1D: per unit wall area)."""
        return self.model.balance(self.Q)

    def diagnostics(self) -> dict:
        f = self.fields()
        dQ, _ = self.model.rhs(self.Q)
        b = self.energy_budget()
        row = {
            "step": self.step,
            "scaled_time": self.scaled_time,
            "time": self.physical_time,
            "collisions_per_particle": self.collisions,
            "dt_scaled": self.last_dt * self.nu_ref,
            **conserved_row(f["n"], f["T"], f["U"], self.grid.cell_volume, self.T_ref),  # momentum_z: U_z = 0
            "wall_heat_flux": b["wall_heat"],
            "dissipation": b["dissipation"],
            "gravity_work": b["gravity_work"],
            "energy_imbalance": b["wall_heat"] - b["dissipation"] + b["gravity_work"],
            "steady_residual": self.steady_residual(dQ),
        }
        for k, v in b["walls"].items():
            row[f"wall_heat_{k}"] = v
        return row

    def steady_residual(self, dQ=None) -> float:
        """``max |dT/dt| / (nu_0 T_w)`` and ``max |dn/dt| / (nu_0 <n>)``, the larger: 0 in a steady state."""
        if dQ is None:
            dQ, _ = self.model.rhs(self.Q)
        n, U, T = self.model.primitives(self.Q)
        dn = dQ[0]
        dU = (dQ[1:-1] - U * dn) / n
        dT = (2.0 / 3.0) * (dQ[-1] - 0.5 * np.sum(U * U, axis=0) * dn - n * np.sum(U * dU, axis=0) - 1.5 * T * dn) / n
        return float(max(np.max(np.abs(dT)) / (self.nu_ref * self.walls.T_w), np.max(np.abs(dn)) / (self.nu_ref * self.n_mean)))

    def snapshot(self):
        from ..output import Snapshot, run_metadata

        f = self.fields()
        g = self.grid.to_grid
        cd = {"n": g(f["n"]), "phi": g(phi_from_n(f["n"])), "T": g(f["T"]), "theta": g(f["theta"]),
              "U": np.moveaxis(g(f["U"]), 0, -1), "p": g(f["p"])}
        meta = run_metadata(self.alpha, self.scene.material.phi, self.closure, T0=self.T_ref, hcs_cooling=False,
                            variables="physical",
                            step=self.step, time=self.physical_time, scaled_time=self.scaled_time, T_H=self.T_ref,
                            T_w=self.walls.T_w, gravity=self.walls.gravity, gravity_axis=self.walls.gravity_axis,
                            walls=" ".join(f"{s}={getattr(self.walls, s).value}" for s in ("x_lo", "x_hi", "y_lo", "y_hi")),
                            theta_unit="T/T_w", scaled_time_unit="s = nu_0 t, nu_0 = nu(<n>, T0)")
        return Snapshot(step=self.step, time=self.physical_time, scaled_time=self.scaled_time,
                        collisions_per_particle=self.collisions, lengths=self.grid.lengths, shape=self.grid.shape,
                        cell_data=cd, field_data=meta)

    # --- stepping -------------------------------------------------------------------------------
    def step_limits(self, cached=None) -> dict:
        nm = self.scene.numerics
        n, U, T, tr = cached if cached is not None else (None, None, None, None)
        if cached is None:
            n, U, T = self.model.check(self.Q)
            tr = transport(n, T, self.alpha, self.closure, self.transport)
        from ..solver.model import sound_speed

        c = sound_speed(n, T, tr, self.closure)
        s = sum((c + np.abs(U[a])) / h for a, h in enumerate(self.grid.dx))
        lim = {"cfl": nm.cfl / float(np.max(s))}
        if math.isfinite(nm.dt_max):
            lim["dt_max"] = nm.dt_max / self.nu_ref
        return lim

    def advance(self, dt: float, first=None) -> None:
        Q, coll = imex_step(self.model, self.terms, self.Q, dt, first, self.tableau)
        self.model.check(Q)
        self.Q = Q
        self.model.update_jump(Q)  # the temperature jump's wall value for the next step (no-op without)
        self.step += 1
        self.time += dt
        self.collisions += coll
        self.last_dt = dt

    def march(self, tol: float = 1e-8, max_steps: int = 200000, check_every: int = 20) -> int:
        """Step at the scene's step rule until :meth:`steady_residual` < tol; the number of steps taken."""
        for k in range(max_steps):
            first = self.model.rhs(self.Q)
            if k % check_every == 0 and self.steady_residual(first[0]) < tol:
                return k
            self.advance(min(self.step_limits(cached=self.model.last_check).values()), first=first)
        raise RuntimeError(f"no steady state within {max_steps} steps (residual {self.steady_residual():.3g} >= {tol})")
