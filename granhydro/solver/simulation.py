"""``build(scene)`` -> :class:`Simulation`; ``Simulation.run()`` runs it through the one run loop.

The loop (order, stops, Ctrl-C/SIGTERM, error checkpoints, progress bar) is
:class:`granhydro.run.RunLoop`; this class is its hydrodynamic integrator: ``take_step(s_end)``
(step limits, then one SSP Runge-Kutta or FiPy IMEX step, every stage validated; the state
changes only on success), ``clock()``, ``max_phi()``, ``diagnostics()``, ``snapshot()``,
``state_arrays()``/``from_state()``.  On an unphysical state the loop writes the last good state
(an ``error`` checkpoint + a VTK snapshot, ``error.txt``) and raises :class:`SimulationError`.
A stop signal (Ctrl-C or SIGTERM) is taken at the end of the step it came in: an ``interrupt``
checkpoint of that completed step, then :class:`RunInterrupted` (a ``KeyboardInterrupt``); a
second signal inside a step stops at once without one.

State: ``Q`` (conservative variables, ``(nvar, ncells)``), ``step``, ``time`` (internal clock
``t'``), ``collisions``; with the resolved scene this is all a restart needs
(:meth:`Simulation.state_arrays` / :meth:`Simulation.from_state`).

Internal units: code units with the reference temperature ``T_ref = material.T0``.  In scaled
variables the fields are ``theta T_ref`` and ``u v0_ref`` and the clock is ``t' = s / nu_ref``;
in physical variables they are the physical fields and the physical time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..closures import n_from_phi, phi_from_n, transport
from ..fields import cell_fields, conserved_row, history_columns
from ..hcs import HCS
from ..run.loop import RunFailed
from ..scene import InitialKind, Scene, Variables, scene_to_toml
from .mesh import periodic_box
from .model import ORDER, Model, StateError, frame_rate, sspr_stages
from .positivity import EPS as _POS_EPS
from .positivity import MAX_SPLITS as _MAX_SPLITS

AXES = ("x", "y", "z")


class SimulationError(RunFailed):
    """A run stopped on an unphysical state; the message gives time, place and value."""


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped a run at the end of a step; its checkpoint is written (``summary``: as :meth:`Simulation.run`)."""

    def __init__(self, summary: dict):
        self.signum = summary.get("signum")
        super().__init__(f"interrupted at s = {summary['scaled_time']:.6g} (step {summary['steps']} of this run)")
        self.summary = summary


def _combine(Q0, Q, dQ, a, b, dt):
    """One SSP stage ``a Q0 + b (Q + dt dQ)`` (numpy)."""
    return (a * Q0 + b * (Q + dt * dQ)) if a else (Q + dt * dQ)


def _resolve_kernel(kernel: str) -> str:
    from .kernels import resolve

    try:
        return resolve(kernel)
    except ValueError as exc:
        from ..scene import SceneError

        raise SceneError(str(exc)) from None


def carried_components(scene: Scene) -> tuple[int, ...]:
    """The velocity components a scene needs (see docs/numerics.md)."""
    d = scene.domain.dimension
    ini = scene.initial
    if d == 0:
        return ()
    if ini.kind is InitialKind.SHEAR:
        return (AXES.index(ini.component),)
    if ini.kind is InitialKind.LONGITUDINAL:
        return (AXES.index(ini.direction),)
    return tuple(range(d))


@dataclass
class StepInfo:
    dt: float
    limits: dict


class Simulation:
    """A hydrodynamic run of one scene (build with :func:`build`)."""

    #: numerics.diffusion = "sts": the :class:`granhydro.solver.sts.SuperTimeStepper` (None: explicit diffusion)
    sts = None

    def __new__(cls, scene=None, *args, **kwargs):
        # a driven ([drive]) or walled ([walls]) scene builds its hydro subclass (granhydro.integrators):
        # same interface, same run loop
        if cls is Simulation and isinstance(scene, Scene):
            from ..integrators import hydro_class

            cls = hydro_class(scene)
        return super().__new__(cls)

    def __init__(self, scene: Scene, Q: np.ndarray | None = None, step: int = 0, time: float = 0.0, collisions: float = 0.0):
        self._take_material(scene)
        m = scene.material
        self.hcs = HCS(m.alpha, m.phi, m.T0, self.closure, self.transport)
        self.nu_ref = self.hcs.nu0
        self.scaled = scene.numerics.variables is Variables.SCALED
        self.box = periodic_box(scene.domain.shape() if scene.domain.dimension else (), scene.box_sigma() if scene.domain.dimension else ())
        self.comps = carried_components(scene)
        gamma = frame_rate(self.alpha, self.n_mean, self.T_ref, self.closure, self.transport) if self.scaled else 0.0
        # the compiled right-hand side: explicit schemes on a grid (the FiPy IMEX path and the homogeneous
        # ODE, and models wrapping it such as the driven USF, read Model.last_check's coefficient arrays)
        self.kernel = ("numpy" if scene.numerics.time_scheme.value.startswith("fipy_") or not scene.domain.dimension
                       else _resolve_kernel(scene.numerics.kernel))
        ModelClass = Model
        from .knudsen import knudsen_length
        if self.kernel == "numba":  # the compiled fused right-hand side (granhydro.solver.kernels)
            from .kernels import CompiledModel as ModelClass
        self.model = ModelClass(self.box, self.comps, self.alpha, self.closure, gamma, scene.numerics.rhie_chow,
                                convection=scene.numerics.convection, transport=self.transport,
                                knudsen_length=knudsen_length(scene.numerics.knudsen_cap, self.box.dx))
        self.imex = None
        if scene.numerics.time_scheme.value.startswith("fipy_"):  # the FiPy implicit path (fipy_terms.py)
            from .fipy_terms import FipyIMEX

            self.imex = FipyIMEX(self)
            self.stages, self.order = (), self.imex.order
        else:
            self.stages = sspr_stages(scene.numerics.time_scheme.value)
            self.order = ORDER[scene.numerics.time_scheme.value]
        self._l_sigma = None
        self.limiter = None
        if scene.numerics.positivity and self.stages and self.box.dimension:
            from .positivity import limiter_for  # compiled with the compiled right-hand side (solver/_positivity_nb.py)

            self.limiter = limiter_for(self.model, self.n_mean, compiled=self.kernel == "numba")
        self.sts = None
        if scene.numerics.diffusion.value == "sts":  # super-time-stepped diffusion (granhydro.solver.sts)
            from .sts import SuperTimeStepper, check_scene

            check_scene(self)
            self.sts = SuperTimeStepper(self)
        self._mode = None
        if Q is None:
            from .initial import initial_state

            Q, self._mode = initial_state(self)
        else:
            from .initial import mode_projector

            self._mode = mode_projector(self)
        self._take_state(Q, step, time, collisions)
        from .steprule import check_step_rule

        check_step_rule(self)  # refuse a linearly unstable explicit step choice, before any work

    def _take_material(self, scene: Scene) -> None:
        """``scene`` and its ``[material]``: closure, transport, alpha, T_ref = T0, n_mean = n(phi)."""
        self.scene = scene
        m = scene.material
        self.closure = m.closure_obj
        self.transport = m.transport_obj
        self.alpha = float(m.alpha)
        self.T_ref = float(m.T0)
        self.n_mean = float(n_from_phi(m.phi))

    def _take_state(self, Q, step: int, time: float, collisions: float) -> None:
        """The state (checked by the model) and fresh run bookkeeping (history, last dt, the take_step cache)."""
        self.Q = np.array(Q, dtype=float)
        self.step = int(step)
        self.time = float(time)
        self.collisions = float(collisions)
        self.model.check(self.Q)
        self.history: list[dict] = []
        self.last_dt = float("nan")
        self._t_end = None

    # --- restart ------------------------------------------------------------------------
    def state_arrays(self) -> dict:
        """Everything a bitwise restart needs besides the resolved scene."""
        return {
            "Q": self.Q.copy(),
            "step": np.int64(self.step),
            "time": np.float64(self.time),
            "collisions": np.float64(self.collisions),
        }

    @classmethod
    def from_state(cls, scene: Scene, arrays: dict) -> "Simulation":
        return cls(scene, Q=arrays["Q"], step=int(arrays["step"]), time=float(arrays["time"]), collisions=float(arrays["collisions"]))

    # --- clocks and scales ----------------------------------------------------------------
    @property
    def scaled_time(self) -> float:
        """HCS scaled time s (``ds = nu_H dt``)."""
        return self.nu_ref * self.time if self.scaled else float(self.hcs.scaled_time(self.time))

    @property
    def physical_time(self) -> float:
        return float(self.hcs.physical_time(self.scaled_time)) if self.scaled else self.time

    def temperature_factor(self) -> float:
        """``T_H(t)/T_ref`` if the state is scaled (to get physical T), else 1."""
        return math.exp(-self.hcs.zeta_star * self.scaled_time) if self.scaled else 1.0

    def T_H(self) -> float:
        """The reference HCS temperature at the current time (physical units)."""
        return self.T_ref * math.exp(-self.hcs.zeta_star * self.scaled_time)

    # --- fields ---------------------------------------------------------------------------
    def fields(self) -> dict:
        """Physical fields n, U (ncells, 3), T, p and the scaled rho, u, theta (cell arrays)."""
        n, U, T = self.model.primitives(self.Q)
        fT = self.temperature_factor()
        Tp = T * fT
        U3 = np.zeros((3, self.box.ncells))
        for jj, j in enumerate(self.comps):
            U3[j] = U[jj]
        Up = U3 * math.sqrt(fT)
        p = transport(n, Tp, self.alpha, self.closure, self.transport).p
        return cell_fields(n, Tp, Up, p, self.n_mean, self.T_H())

    def diagnostics(self) -> dict:
        f = self.fields()
        row = {
            "step": self.step,
            "scaled_time": self.scaled_time,
            "time": self.physical_time,
            "collisions_per_particle": self.collisions,
            "dt_scaled": self.last_dt * (self.nu_ref if self.scaled else float(self.hcs.nu_H(self.time))),
            **conserved_row(f["n"], f["T"], f["U"], self.box.cell_volume, self.T_H()),
        }
        if self._mode is not None:
            row["mode_amplitude"] = float(abs(self._mode(f)))
        if self.box.dimension >= 2:  # cluster statistics (granhydro.analysis.clusters)
            from ..analysis.clusters import cluster_columns

            if self._l_sigma is None:
                self._l_sigma = float(self.scene.linear().l)
            row.update(cluster_columns(self, self._l_sigma))
        if self.limiter is not None:
            row["limited_cells"] = self.limiter.limited_cells
            row["step_splits"] = self.limiter.splits
            row["floored_cells"] = self.limiter.floored_cells
        if self.sts is not None:
            row["sts_stages"] = self.sts.stages
            row["sts_splits"] = self.sts.splits
        return row

    def snapshot(self):
        from ..output import Snapshot, run_metadata

        f = self.fields()
        box = self.box
        g = box.to_grid
        cd = {
            "n": g(f["n"]),
            "phi": g(phi_from_n(f["n"])),
            "T": g(f["T"]),
            "theta": g(f["theta"]),
            "U": np.moveaxis(g(f["U"]), 0, -1),
            "p": g(f["p"]),
            "rho": g(f["rho"]),  # density contrast n/<n> - 1 (the cluster pattern)
        }
        if box.dimension in (1, 2):  # the z component (dU_y/dx - dU_x/dy), a scalar (docs/output.md)
            cd["vorticity"] = g(self._vorticity(f["U"])[2])
        elif box.dimension == 3:
            cd["vorticity"] = np.moveaxis(g(self._vorticity(f["U"])), 0, -1)
        meta = run_metadata(
            self.alpha,
            self.scene.material.phi,
            self.closure,
            T0=self.T_ref,
            transport=self.transport,
            variables=self.scene.numerics.variables.value,
            step=self.step,
            time=self.physical_time,
            scaled_time=self.scaled_time,
            T_H=self.T_H(),
        )
        return Snapshot(
            step=self.step,
            time=self.physical_time,
            scaled_time=self.scaled_time,
            collisions_per_particle=self.collisions,
            lengths=box.lengths,
            shape=box.shape,
            cell_data=cd,
            field_data=meta,
        )

    def _vorticity(self, U):
        box = self.box
        d = box.dimension

        def grad(q, b):
            if b >= d:
                return np.zeros_like(q)
            return (q[box.plus[b]] - q[box.minus[b]]) / (2.0 * box.dx[b])

        w = np.zeros_like(U)
        w[0] = grad(U[2], 1) - grad(U[1], 2)
        w[1] = grad(U[0], 2) - grad(U[2], 0)
        w[2] = grad(U[1], 0) - grad(U[0], 1)
        return w

    # --- stepping -------------------------------------------------------------------------
    def step_limits(self, cached=None) -> dict:
        nm = self.scene.numerics
        lim = self.model.dt_limits(self.Q, nm.cfl, nm.fourier, nm.collision_dt, cached)
        if math.isfinite(nm.dt_max):
            nu_now = self.nu_ref if self.scaled else float(self.hcs.nu_H(self.time))
            lim["dt_max"] = nm.dt_max / nu_now
        if self.imex is not None:
            lim = self.imex.limits(lim)
        if self.sts is not None:
            lim = self.sts.limits(lim)
        return lim

    def advance(self, dt: float, first=None) -> None:
        """One SSP Runge-Kutta step of length dt (internal clock); the state changes only on success.

        ``first``: ``rhs(Q)`` at the current state if already evaluated (the run loop evaluates it
        once for both the step limits and the first stage).
        """
        Q0 = self.Q
        model = self.model
        if self.imex is not None:
            Q, cstage = self.imex.advance(Q0, dt, first)
        elif self.sts is not None:  # numerics.diffusion = "sts": D(dt/2) H(dt) D(dt/2) (granhydro.solver.sts)
            Q, cstage = self.sts.step(Q0, dt)
        else:
            Q, cstage = self._ssp_step(Q0, dt, first)
        getattr(model, "validate", model.check)(Q)
        self.Q = Q
        self.step += 1
        self.time += dt
        self.collisions += cstage
        self.last_dt = dt

    def _ssp_step(self, Q0, dt, first=None, depth=0, rhs=None):
        """One SSP-RK step from Q0: ``(Q, collisions per particle)``; with ``numerics.positivity`` every
        stage goes through :class:`granhydro.solver.positivity.PositivityLimiter` (a stage it cannot
        repair splits the step in two halves, up to ``positivity.MAX_SPLITS`` deep)."""
        model, lim = self.model, self.limiter
        whole = getattr(model, "ssp_step", None)  # the compiled 2D central kernel: the whole step in one call
        if whole is not None and rhs is None:
            got = whole(Q0, dt, self.stages, first, None if lim is None else (lim.n_floor, _POS_EPS))
            if got is not None:
                return got
        rhs = rhs or model.rhs  # numerics.diffusion = "sts": the hyperbolic part (granhydro.solver.sts)
        combine = getattr(model, "combine", None) or _combine  # the compiled model fuses the stage update
        Q, cstage = Q0, 0.0
        for i, (a, b) in enumerate(self.stages):
            dQ, rate = first if (i == 0 and first is not None) else rhs(Q)
            Qs = combine(Q0, Q, dQ, a, b, dt)
            if lim is not None:
                Qs, ok = lim.stage(combine, Q0, Q, dQ, a, b, dt, Qs)
                if not ok and depth < _MAX_SPLITS:
                    lim.splits += 1
                    Qh, c1 = self._ssp_step(Q0, 0.5 * dt, None, depth + 1, rhs)
                    model.validate(Qh) if hasattr(model, "validate") else model.check(Qh)
                    Q2, c2 = self._ssp_step(Qh, 0.5 * dt, None, depth + 1, rhs)
                    return Q2, c1 + c2
                if not ok:
                    Qs = lim.energy_floor(Q, Qs)
            Q = Qs
            cstage = b * (cstage + dt * rate)  # the collision clock (a linear ODE: a * 0 + ...)
        return Q, cstage

    def _target_time(self, s_end: float) -> float:
        if not math.isfinite(s_end):
            return math.inf
        if self.scaled:
            return s_end / self.nu_ref
        return float(self.hcs.physical_time(s_end))

    # --- the run-loop protocol (granhydro/run/loop.py) ---------------------------------------
    #: exceptions of take_step that mean an unphysical state (the state is left as it was)
    unphysical = (StateError, FloatingPointError)
    #: what the run loop raises on an unphysical state (after the error checkpoint)
    error_type = SimulationError

    def clock(self):
        """``Clock(step, physical time t, scaled time s, collisions per particle)``."""
        from ..output import Clock

        return Clock(self.step, self.physical_time, self.scaled_time, self.collisions)

    def take_step(self, s_end: float) -> None:
        """One step: dt from the step limits (CFL, Fourier, collision, dt_max), never past scaled time ``s_end``."""
        if self._t_end is None or self._t_end[0] != s_end:
            self._t_end = (s_end, self._target_time(s_end))
        t_end = self._t_end[1]
        first = self.model.rhs(self.Q)
        lim = self.step_limits(cached=self.model.last_check)
        dt = min(lim.values())
        if self.time + dt > t_end:
            dt = t_end - self.time
        self.advance(dt, first=first)

    def max_phi(self) -> float:
        """The largest cell solid fraction (the ``stop.max_phi`` condition)."""
        return float(phi_from_n(np.max(self.Q[0])))

    def progress_text(self) -> str:
        nu = self.nu_ref if self.scaled else float(self.hcs.nu_H(self.time))
        return f"coll/p={self.collisions:.3g} dt*={self.last_dt * nu:.3g}"

    def run(self, out: str | Path | None = None, progress: bool | None = None, force: bool = True, restart: bool = False,
            restart_meta: dict | None = None) -> dict:
        """Run to the scene's stop condition through the one run loop; write outputs under ``out`` (None: no files).

        ``restart``: continue the run in ``out``; ``restart_meta``: the meta of the checkpoint the
        state was loaded from (:func:`granhydro.output.load_restart`), so that the writers resume
        their schedules exactly where the uninterrupted run would be.  ``progress``: None = the
        scene's ``output.progress``.

        Returns a summary dict (cells, steps, wall time, cell-steps per second, reason); a stop
        signal raises :class:`RunInterrupted` after its checkpoint, an unphysical state
        :class:`SimulationError` after the error checkpoint.
        """
        from .writers import RunWriter

        output = RunWriter(self, out, force=force, restart=restart) if out is not None else None
        cw = getattr(output, "cluster_writer", None)  # the in-run cluster statistics against linear theory
        try:
            return run_to_stop(self, output, progress, restart_meta, "granhydro run ",
                               extra=None if cw is None else (lambda res: {"clusters": cw.summary}))
        except SimulationError as exc:  # the late stage often ends here (phi beyond the closure): keep the comparison
            exc.clusters = None if cw is None else cw.summary
            raise

    def history_columns(self) -> dict:
        return history_columns(self.history)

    def resolved_toml(self) -> str:
        return resolved_toml(self.scene)


def run_to_stop(sim, output, progress, restart_meta, desc: str, extra=None) -> dict:
    """Run ``sim`` (hydro or kinetic) through the one run loop to its scene's stop condition; its summary.

    ``output``: the writers (None: no files); ``progress``: None = the scene's ``output.progress``;
    ``extra(res)``: level-specific summary entries, placed after ``cell_steps_per_s``.  A stop signal
    raises :class:`RunInterrupted` with the summary.
    """
    from ..run import RunLoop, Stops

    progress = sim.scene.output.progress if progress is None else progress
    sim.history = []
    loop = RunLoop(sim, Stops.from_scene(sim.scene), output=output, rows=sim.history,
                   rows_every=sim.scene.output.diagnostics_every, progress=progress, desc=desc)
    res = loop.run(restart_meta)
    wall = res.wall_time_s
    summary = {
        "cells": sim.box.ncells,
        "steps": res.steps,
        "wall_time_s": wall,
        "cell_steps_per_s": sim.box.ncells * res.steps / wall if wall > 0 else float("nan"),
        **(extra(res) if extra is not None else {}),
        "reason": res.reason,
        "scaled_time": sim.scaled_time,
        "collisions_per_particle": sim.collisions,
        "signal": res.signal,
        "signum": res.signum,
    }
    if res.reason == "interrupt":
        raise RunInterrupted(summary)
    return summary


def resolved_toml(scene: Scene) -> str:
    """The resolved scene's TOML as written to ``OUTDIR/case.toml`` (the identity of a run's case)."""
    return scene_to_toml(scene, header="resolved granhydro scene (every key, defaults filled in)")


def build(scene: Scene | str | Path | None = None, overrides=()):
    """Build the integrator of a scene (a :class:`Scene`, a case path, or None for the default): a
    :class:`Simulation` or the class :func:`granhydro.integrators.integrator_class` picks."""
    if not isinstance(scene, Scene):
        from ..scene import load_scene

        scene = load_scene(scene, overrides)
    elif overrides:
        raise ValueError("overrides apply to case files; pass a path or apply them with scene.apply_overrides")
    from ..integrators import integrator_class

    return integrator_class(scene)(scene)  # the scene's level and kind (the kinetic level included)
