"""``build(scene)`` -> :class:`KineticSimulation`: the kinetic-model level of a scene.

Same shape as :class:`granhydro.solver.simulation.Simulation` (step, time, scaled_time, collisions,
fields(), diagnostics(), snapshot(), state_arrays(), from_state(), advance(), run()), so the same
writers (diagnostics CSV, VTK, checkpoints, bitwise restart, Ctrl-C) serve both levels.

What a scene maps to (model only what it requires; anything else is a :class:`SceneError`):

=================================  ==============================================  ==============
scene                              kinetic problem                                 reduction
=================================  ==============================================  ==============
dimension 0, initial hcs           homogeneous (one cell)                          chu
dimension 1, hcs / longitudinal /  fields of x, flow along x                       chu
noise (u only along x)
dimension 1, shear (direction x)   u_perp(x): the transverse component is c_y      plane
=================================  ==============================================  ==============

Internal clock ``time`` as the hydro solver: scaled variables ``t' = s / nu_ref``; physical
variables the physical time.  The model itself runs in units of ``1/nu_ref`` and ``l_ref``.
Run-loop order, fixed: (1) step limits, (2) one ARS(2,2,2) step (validated), (3) clocks,
(4) stop conditions, (5) writers (read only).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..closures import C_KINETIC_MODEL, n_from_phi, phi_from_n, transport
from ..fields import cell_fields, conserved_row, history_columns
from ..hcs import HCS
from ..scene import InitialKind, Scene, SceneError, Variables, drive_settings, kinetic_settings
from ..solver.mesh import periodic_box
from .operator import KineticModel
from .space import Homogeneous, PeriodicLine
from .velocity import Reduction, VelocityGrid, moment_error_estimate

__all__ = ["KineticSimulation", "KineticStateError", "build", "plan"]

AXES = ("x", "y", "z")


class KineticStateError(ValueError):
    """An unphysical kinetic state (negative density or temperature, non-finite values)."""


def plan(scene: Scene) -> tuple[Reduction, tuple[int, ...]]:
    """``(reduction, carried velocity components)`` of a scene, or SceneError naming the key."""
    d = scene.domain.dimension
    ini = scene.initial
    tr = getattr(scene.material, "transport", "kinetic_model")
    if tr != "kinetic_model":
        raise SceneError(f"material.transport = {tr!r} is outside the valid range of model.level = 'kinetic': "
                         "kinetic_model (the kinetic model is tied to its own coefficients, eqs. 40-46)")
    if d > 1:
        raise SceneError(f"domain.dimension = {d} is outside the valid range of model.level = 'kinetic': 0 <= dimension <= 1 "
                         "(the kinetic level solves homogeneous and 1D scenes)")
    if scene.walls is not None:
        raise SceneError("[walls] is outside the valid range of model.level = 'kinetic': periodic boxes only "
                         "(the wall scenes run at the hydro level, docs/walls.md)")
    drive = drive_settings(scene)
    if drive is not None:  # uniform shear flow (granhydro.driven's [drive]): homogeneous in the sheared frame
        if drive.thermostat:
            raise SceneError("drive.thermostat = true is outside the valid range of model.level = 'kinetic': false "
                             "(the kinetic level has no Gaussian thermostat; the inelastic gas reaches its own steady state)")
        return Reduction.PLANE, (0, 1)
    if d == 0:
        if scene.numerics.variables is Variables.PHYSICAL and not math.isfinite(kinetic_settings(scene).collision_dt):
            raise SceneError("kinetic.collision_dt = inf is outside the valid range of a homogeneous kinetic scene in "
                             "physical variables: 0 < collision_dt < inf (there is no streaming and no velocity-space "
                             "term, so collision_dt is the only step limit)")
        return Reduction.CHU, (0,)
    if ini.kind is InitialKind.SHEAR:
        return Reduction.PLANE, (0, AXES.index(ini.component))
    return Reduction.CHU, (0,)  # hcs, longitudinal, noise: in 1D the carried velocity is u_x


class _Fields:
    """Adapter: what :mod:`granhydro.solver.initial` reads from a simulation."""

    def __init__(self, scene, box, n_mean, T_ref, comps):
        self.scene, self.box, self.n_mean, self.T_ref, self.comps = scene, box, n_mean, T_ref, comps


class KineticSimulation:
    """A kinetic-model run of one scene (build with :func:`build`)."""

    level = "kinetic"

    def __init__(self, scene: Scene, F: np.ndarray | None = None, step: int = 0, time: float = 0.0, collisions: float = 0.0):
        self.scene = scene
        self.settings = ks = kinetic_settings(scene)
        m = scene.material
        self.closure = m.closure_obj
        self.reduction, self.vcomps = plan(scene)  # refuses what this level cannot model, first
        self.transport = m.transport_obj  # kinetic_model (plan refuses another set)
        self.alpha = float(m.alpha)
        self.T_ref = float(m.T0)
        self.n_mean = float(n_from_phi(m.phi))
        self.hcs = HCS(m.alpha, m.phi, m.T0, self.closure)
        self.nu_ref = self.hcs.nu0
        self.scaled = scene.numerics.variables is Variables.SCALED
        d = scene.domain.dimension
        self.box = periodic_box(scene.domain.shape() if d else (), scene.box_sigma() if d else ())
        self.comps = (0,) if d == 0 else tuple(sorted(set(self.vcomps)))
        self.grid = VelocityGrid(self.reduction, ks.nodes, ks.cutoff)
        self.l_ref = self.hcs.l
        if d:
            self.dx = self.box.dx[0] / self.l_ref
            space = PeriodicLine(self.box.ncells, self.dx, ks.flux.value)
        else:
            self.dx = None
            space = Homogeneous()
        self.drive = drive_settings(scene)
        # [drive] uniform_shear: a = drive.shear_rate nu(n, T0) = shear_rate in the model's unit nu_ref (physical variables)
        self.model = KineticModel(self.grid, space, self.alpha, m.phi, self.closure,
                                  frame=self.hcs.zeta_star if self.scaled else 0.0,
                                  shear_rate=self.drive.shear_rate if self.drive is not None else 0.0)
        for c in ks.distribution_cells:
            if c >= self.box.ncells:
                raise SceneError(f"kinetic.distribution_cells = {list(ks.distribution_cells)!r}: cell {c} is outside the valid "
                                 f"range 0 <= cell < {self.box.ncells}")
        self._mode = None
        from ..solver.initial import mode_projector

        adapter = _Fields(scene, self.box, self.n_mean, self.T_ref, self.comps)
        if F is None:
            F = self._initial(adapter)
        self._mode = mode_projector(adapter) if d else None
        self.F = np.array(F, dtype=float)
        self.cache = None
        self.check_grid()
        self.step = int(step)
        self.time = float(time)
        self.collisions = float(collisions)
        self._check(self.F)
        self.history: list[dict] = []
        self.last_dt = float("nan")

    # --- initial state and checks ------------------------------------------------------------
    def _initial(self, adapter):
        from ..solver.initial import initial_state

        Q, _ = initial_state(adapter)
        G = self.grid
        n = Q[0]
        rho = n / self.n_mean
        v0 = math.sqrt(2.0 * self.T_ref)
        u = np.zeros((G.dim, n.size))
        ke = np.zeros(n.size)
        for jj, j in enumerate(self.comps):
            U = Q[1 + jj] / n
            ke += 0.5 * n * U * U
            slot = self.vcomps.index(j)
            u[slot] = U / v0
        T = (Q[-1] - ke) / (1.5 * n)
        theta = T / self.T_ref
        M = np.zeros((G.nmom, n.size))
        M[0] = rho
        M[1:1 + G.dim] = rho * u
        M[-1] = 0.5 * rho * (np.sum(u * u, axis=0) + 1.5 * theta)
        E, _, _ = G.equilibrium(G.maxwellian(rho, u, theta), M)
        return E

    def theta_range(self) -> tuple[float, float, float]:
        """``(theta_min, theta_max, |u|_max)`` the run will hold, estimated before it starts."""
        G = self.grid
        rho, u, theta = G.primitives(G.moments(self.F))
        amp = max(self.scene.initial.amplitude, 0.0)
        lo, hi = float(np.min(theta)) * (1 - 2 * amp), float(np.max(theta)) * (1 + 2 * amp)
        umax = float(np.max(np.abs(u))) * 2 + 2 * amp
        if self.drive is not None:  # uniform shear: T goes to the steady a*^2 = 3 zeta*/(2 (1 - zeta*)) (dilute model)
            z = self.hcs.zeta_star
            Ts = self.drive.shear_rate ** 2 * 2.0 * (1.0 - z) / (3.0 * z) if z > 0 else math.inf
            lo, hi = min(lo, Ts), max(hi, Ts * (1.0 + 2.0 * z))  # P_xx = nT (1 + 2 zeta*): the widest direction
        elif not self.scaled:  # physical variables: T falls by Haff's law, the grid does not follow it
            lo *= math.exp(-self.hcs.zeta_star * min(self.scene.stop.scaled_time, 1e6))
        return lo, hi, umax

    def check_grid(self) -> None:
        """Refuse a velocity grid too coarse or too narrow for the scene's temperatures (SceneError)."""
        ks = self.settings
        lo, hi, umax = self.theta_range()
        est = moment_error_estimate(self.grid, (lo, hi), umax)
        err = max(est["mass"], est["energy"])
        if err <= ks.moment_tolerance:
            return
        def err_of(nodes, cutoff):
            e = moment_error_estimate(VelocityGrid(self.reduction, nodes, cutoff), (lo, hi), umax)
            return max(e["mass"], e["energy"])

        # which knob fixes it: more nodes at this cut-off, or a wider cut-off at this spacing
        need_nodes = next((n for n in range(ks.nodes + 1, 257) if err_of(n, ks.cutoff) <= ks.moment_tolerance), None)
        if est["worst_theta"] == lo and lo < hi:  # the coldest Maxwellian is under-resolved
            need = f"nodes >= {need_nodes}" if need_nodes else "no nodes <= 256 suffice"
            raise SceneError(
                f"kinetic.nodes = {ks.nodes} is too coarse for the scene's temperatures (theta down to {lo:.3g} T_ref): "
                f"estimated moment error {err:.2g} > kinetic.moment_tolerance = {ks.moment_tolerance:g}; valid range here: "
                f"{need} at cutoff {ks.cutoff:g} (the grid is fixed: in physical variables T falls by Haff's law, a driven "
                "scene goes to its steady T; scaled variables keep theta near 1)")
        dc = self.grid.dc
        need_cut = next((c for c in np.arange(ks.cutoff + 0.25, 12.01, 0.25)
                         if 2 * c / dc <= 256 and err_of(int(round(2 * c / dc)), float(c)) <= ks.moment_tolerance), None)
        hint = f"cutoff >= {need_cut:g} with nodes scaled to keep the spacing" if need_cut is not None else \
            "no grid up to 256 nodes and cutoff 12 suffices (raise kinetic.moment_tolerance or use scaled variables)"
        raise SceneError(
            f"kinetic.cutoff = {ks.cutoff:g} v0 is too narrow for the scene's temperatures (theta up to {hi:.3g}, |u| up to "
            f"{umax:.3g} v0; nodes = {ks.nodes}): estimated moment error {err:.2g} > kinetic.moment_tolerance = "
            f"{ks.moment_tolerance:g}; valid range here: {hint}")

    def _check(self, F) -> None:
        if not np.all(np.isfinite(F)):
            raise KineticStateError("non-finite distribution values")
        rho, u, theta = self.grid.primitives(self.grid.moments(F))
        if np.any(rho <= 0) or np.any(theta <= 0):
            i = int(np.argmin(np.minimum(rho, theta)))
            raise KineticStateError(f"cell {i}: rho = {rho[i]:.6g}, theta = {theta[i]:.6g} (valid: both > 0)")
        phi = self.scene.material.phi * rho
        try:
            self.closure.check_phi(phi, "local phi")
        except ValueError as exc:
            raise KineticStateError(str(exc)) from None

    # --- restart ------------------------------------------------------------------------------
    def state_arrays(self) -> dict:
        return {"F": self.F.copy(), "step": np.int64(self.step), "time": np.float64(self.time),
                "collisions": np.float64(self.collisions)}

    @classmethod
    def from_state(cls, scene: Scene, arrays: dict) -> "KineticSimulation":
        return cls(scene, F=arrays["F"], step=int(arrays["step"]), time=float(arrays["time"]),
                   collisions=float(arrays["collisions"]))

    # --- clocks -------------------------------------------------------------------------------
    @property
    def scaled_time(self) -> float:
        """HCS scaled time s; a driven scene's clock is s = nu(n, T0) t (no HCS)."""
        if self.scaled or self.drive is not None:
            return self.nu_ref * self.time
        return float(self.hcs.scaled_time(self.time))

    @property
    def physical_time(self) -> float:
        if self.drive is not None:
            return self.time
        return float(self.hcs.physical_time(self.scaled_time)) if self.scaled else self.time

    def T_H(self) -> float:
        """The reference temperature of the scaled fields: T_H(t) of the HCS (T0 for a driven scene)."""
        if self.drive is not None:
            return self.T_ref
        return self.T_ref * math.exp(-self.hcs.zeta_star * self.scaled_time)

    def _frame(self):
        """(temperature unit, velocity unit) of the model's theta and c at the current time."""
        Tu = self.T_H() if self.scaled else self.T_ref
        return Tu, math.sqrt(2.0 * Tu)

    # --- fields -------------------------------------------------------------------------------
    def primitives(self):
        return self.grid.primitives(self.grid.moments(self.F))

    def fields(self) -> dict:
        rho, u, theta = self.primitives()
        Tu, vu = self._frame()
        n = rho * self.n_mean
        T = theta * Tu
        U = np.zeros((3, rho.size))
        for slot, j in enumerate(self.vcomps):
            U[j] = u[slot] * vu
        p = transport(n, T, self.alpha, self.closure).p
        return cell_fields(n, T, U, p, self.n_mean, self.T_H())

    def kurtosis(self) -> np.ndarray:
        """``a2 = K[F] / K[E] - 1`` per cell, ``K = <C_x^4> / (3 <C_x^2>^2)``, E the discrete local equilibrium.

        In the continuum ``K[E] = 1`` and ``K - 1`` is the kurtosis ``(3/5)<C^4>/<C^2>^2 - 1`` of an isotropic
        distribution; dividing by the discrete ``K[E]`` makes a2 = 0 exact for the discrete Maxwellian.
        """
        G = self.grid
        E, M, (rho, u, theta) = G.equilibrium(self.F)
        C = G.axes_c[0] - u[0].reshape(u[0].shape + (1,) * G.dim)

        def K(X):
            m2 = G._sum(C ** 2 * X[0])
            return G._sum(C ** 4 * X[0]) * rho / (3.0 * m2 * m2)

        return K(self.F) / K(E) - 1.0

    def diagnostics(self) -> dict:
        f = self.fields()
        n = f["n"]
        row = {
            "step": self.step,
            "scaled_time": self.scaled_time,
            "time": self.physical_time,
            "collisions_per_particle": self.collisions,
            "dt_scaled": self.last_dt * (self.nu_ref if (self.scaled or self.drive is not None) else float(self.hcs.nu_H(self.time))),
            **conserved_row(n, f["T"], f["U"], self.box.cell_volume, self.T_H()),
            "a2": float(np.sum(self.kurtosis() * n) / np.sum(n)),
        }
        if self._mode is not None:
            row["mode_amplitude"] = float(abs(self._mode(f)))
        if self.drive is not None:  # uniform shear flow: the kinetic pressure tensor in units of n T and a* = a / nu(T)
            G = self.grid
            rho, u, theta = self.primitives()
            P = G.pressure_tensor(self.F, u)
            nT = 0.5 * rho[0] * theta[0]  # in n_ref m v0_ref^2
            row.update(a_star=float(self.drive.shear_rate / self.model.nu_hat(rho, theta)[0]),
                       P_xx_star=float(P[0, 0][0] / nT), P_yy_star=float(P[1, 1][0] / nT),
                       P_zz_star=float(G._sum(self.F[1])[0] / nT), P_xy_star=float(P[0, 1][0] / nT))
        return row

    def metadata(self) -> dict:
        ks = self.settings
        return {"level": "kinetic", "kinetic_reduction": self.reduction.value, "kinetic_nodes": ks.nodes,
                "kinetic_cutoff_v0": ks.cutoff, "kinetic_flux": ks.flux.value,
                "kinetic_model": "eq. (35) with the local-transfer closure (docs/theory.md, section 9)"}

    def snapshot(self):
        from ..output import Snapshot, run_metadata

        f = self.fields()
        box = self.box
        g = box.to_grid
        cd = {"n": g(f["n"]), "phi": g(phi_from_n(f["n"])), "T": g(f["T"]), "theta": g(f["theta"]),
              "U": np.moveaxis(g(f["U"]), 0, -1), "p": g(f["p"]), "a2": g(self.kurtosis())}
        meta = run_metadata(self.alpha, self.scene.material.phi, self.closure, T0=self.T_ref, transport=self.transport,
                            variables=self.scene.numerics.variables.value, step=self.step, time=self.physical_time,
                            scaled_time=self.scaled_time, T_H=self.T_H(), **self.metadata())
        return Snapshot(step=self.step, time=self.physical_time, scaled_time=self.scaled_time,
                        collisions_per_particle=self.collisions, lengths=box.lengths, shape=box.shape,
                        cell_data=cd, field_data=meta)

    def distribution(self, cell: int) -> dict:
        """The reduced distribution of one cell in physical velocity units (columns for a CSV)."""
        G = self.grid
        Tu, vu = self._frame()
        out = {}
        scale = self.n_mean / vu ** G.dim
        if G.dim == 1:
            out["v_x"] = G.c * vu
        else:
            out["v_x"] = G.axes_c[0].ravel() * vu
            out[f"v_{AXES[self.vcomps[1]]}"] = G.axes_c[1].ravel() * vu
        out["g"] = self.F[0, cell].ravel() * scale
        out["h"] = self.F[1, cell].ravel() * scale * vu * vu
        rho, u, theta = self.primitives()
        Mw = G.maxwellian(rho[cell:cell + 1], u[:, cell:cell + 1], theta[cell:cell + 1])
        out["g_maxwellian"] = Mw[0, 0].ravel() * scale
        return out

    # --- stepping -----------------------------------------------------------------------------
    def step_limits(self) -> dict:
        """Step limits on the internal clock."""
        ks = self.settings
        rho, u, theta = self.primitives()
        lim = self.model.dt_limit(ks.cfl, self.dx, float(np.max(theta)))
        if math.isfinite(ks.collision_dt):
            lim["collision_dt"] = ks.collision_dt / float(np.max(self.model.nu_hat(rho, theta)))
        return {k: v / self.nu_ref for k, v in lim.items()}  # the model's time unit is 1/nu_ref

    def advance(self, dt: float) -> None:
        """One ARS(2,2,2) step of length dt (internal clock); the state changes only on success."""
        dtm = dt * self.nu_ref
        F, cache = self.model.step(self.F, dtm, None)  # E recomputed from F: a restart is bitwise
        self._check(F)
        rho, u, theta = cache[2], cache[3], cache[4]
        rate = (5.0 * C_KINETIC_MODEL / 4.0) * float(np.sum(rho * self.model.nu_hat(rho, theta)) / np.sum(rho))
        self.F = F
        self.cache = cache
        self.step += 1
        self.time += dt
        self.collisions += rate * dtm
        self.last_dt = dt

    def _target_time(self, s_end: float) -> float:
        if self.scaled or self.drive is not None:
            return s_end / self.nu_ref
        return float(self.hcs.physical_time(s_end))

    # --- the integrator protocol of granhydro.run.RunLoop --------------------------------------
    #: exceptions of take_step that mean an unphysical state (the state is left as it was)
    unphysical = (KineticStateError, FloatingPointError)

    @property
    def error_type(self):
        from ..solver.simulation import SimulationError

        return SimulationError

    def clock(self):
        from ..output import Clock

        return Clock(self.step, self.physical_time, self.scaled_time, self.collisions)

    def take_step(self, s_end: float) -> None:
        """One step: dt from the step limits, never past scaled time ``s_end``."""
        t_end = self._target_time(s_end) if math.isfinite(s_end) else math.inf
        dt = min(self.step_limits().values())
        if self.time + dt > t_end:
            dt = t_end - self.time
        self.advance(dt)

    def max_phi(self) -> float:
        return float(np.max(phi_from_n(self.grid.moments(self.F)[0] * self.n_mean)))

    def progress_text(self) -> str:
        return f"coll/p={self.collisions:.3g} dt*={self.last_dt * self.nu_ref:.3g} max_phi={self.max_phi():.3g}"

    def run(self, out: str | Path | None = None, progress: bool | None = None, force: bool = True, restart: bool = False,
            restart_meta: dict | None = None) -> dict:
        """Run to the scene's stop condition through the one run loop (granhydro.run), with the hydro writers
        plus the velocity distribution; returns a summary (as the hydro Simulation's, plus
        cell-velocity updates per second)."""
        from ..solver.simulation import run_to_stop
        from .writers import KineticRunWriter

        output = KineticRunWriter(self, out, force=force, restart=restart) if out is not None else None
        ncv = self.box.ncells * self.grid.size

        def extra(res):
            wall = res.wall_time_s
            return {"cell_velocity_updates_per_s": ncv * res.steps / wall if wall > 0 else float("nan"),
                    "velocity_nodes": self.grid.size}

        return run_to_stop(self, output, progress, restart_meta, "granhydro run (kinetic) ", extra)

    def history_columns(self) -> dict:
        return history_columns(self.history)

    def resolved_toml(self) -> str:
        from ..solver.simulation import resolved_toml

        return resolved_toml(self.scene)


def build(scene: Scene | str | Path | None = None, overrides=()) -> KineticSimulation:
    """Build the kinetic-model simulation of a scene (a :class:`Scene` or a case path)."""
    if not isinstance(scene, Scene):
        from ..scene import load_scene

        scene = load_scene(scene, overrides)
    return KineticSimulation(scene)
