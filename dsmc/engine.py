"""The DSMC engine of a granhydro scene: one replica as an integrator (``SceneDSMC``).

``SceneDSMC(scene, replica)`` builds one replica from a :class:`granhydro.scene.Scene` (sections
material, domain, initial, stop, output and ``[dsmc]``, :class:`granhydro.scene.DSMCSettings`)
and exposes what a run loop needs: ``step()``, the clocks (``step_count``, ``time``, ``s``,
``collisions_per_particle``), ``state_arrays()``/``state_meta()`` and a checkpoint ``state`` to
build from, ``diagnostics()``, ``sample()`` (the window step), ``window()``/``snapshot()``.
Set-up: :mod:`dsmc.setup`; observables: :mod:`dsmc.observables`; the loop of one replica:
:mod:`dsmc.replica_loop`; replicas: :mod:`dsmc.ensemble`.

Code units ``m = sigma = k_B = 1``, physical velocities and time (time unit ``sigma sqrt(m/T0)``).

Clock.  The step is fixed in the scene's HCS scaled time, ``ds = step / collisions_per_nu`` of the scene's
transport set (5c/4 for the kinetic model, 5/4 for enskog) (``step`` Enskog
collisions per particle per step at the mean density and Haff's ``T_H``), and the physical
time follows ``t = t_H(s)``: every replica has the same time grid, so diagnostics rows and
snapshots line up across replicas.  (In a dense cluster the local collision rate per step is
larger; the collision stage is exact for any step, only the streaming/collision splitting is not.)

The homogeneous scene (``domain.dimension = 0``, what ``dsmc hcs`` runs: :mod:`dsmc.hcs`) steps on
its own measured temperature instead (``dt = step / omega_E(T)``, ``s`` by the same fixed ``ds``)
and keeps internal velocities rescaled exactly to ``T ~ 1`` (physical ``v = exp(log_scale) v``),
so however far it cools ``ln T`` stays finite and the collisions per step stay ``step``.

Collision cells: ``dsmc.subcells = 0`` follows the local density (every
:data:`dsmc.cellsize.REGRID_EVERY` steps, ``l/4`` at the densest smoothed output cell,
:meth:`SceneDSMC._follow_density`); an explicit value is kept.

Two implementations of the step (``[dsmc] kernel``, same physics, statistically equal,
``tests/test_dsmc_engine.py``):

* ``numba`` (default when importable, :mod:`dsmc.kernels`): streaming and a counting sort by
  collision cell in one scatter (particles stored in cell order, :meth:`SceneDSMC._stream_sorted`);
  smoothed densities ``n_bar``
  (:class:`dsmc.spatial.CellDensity`) and the phi check; per-cell majorants (ntc: the cell's
  speed maximum; enskog: velocity-aware bounds over the output cells within ``sigma``,
  :func:`dsmc.kernels.enskog_stage`); candidates drawn, thinned, accepted and collided cell by
  cell in the compiled loop, the collisional transfer summed there.
* ``numpy`` (the readable reference): streaming, argsort by cell, one global majorant
  ``g_max = 2 max|v|``, ``(chi n)_max``, a Poisson number of i.i.d. candidates over the box
  (:func:`dsmc.spatial.enskog_candidates` / :func:`dsmc.spatial.ntc_candidates`), processed in
  order in conflict-free rounds (:func:`dsmc.collisions.process_candidates`, collisions recorded).

A step that would push the smoothed phi beyond the closure's range raises :class:`DSMCError`
before any state changes (the last good state stays checkpointable).
"""
from __future__ import annotations

import math

import numpy as np

from granhydro.closures import ContactClosure, collision_frequency, n_from_phi, phi_from_n
from granhydro.hcs import HCS
from granhydro.scene import DSMCKernel, DSMCScheme, Scene, scene_to_toml

from .collisions import RoundStats
from .sampling import CellSampler, collision_rows
from .setup import Init, box_of, initial_particles, mode_projector
from .spatial import CellDensity, CellGrid, CellIndex, enskog_candidates, ntc_candidates, process_recorded, stream
from .spatial import SortedCellIndex, box_halfwidths, box_mean

__all__ = ["SceneDSMC", "DSMCError", "resolve_scheme", "resolve_kernel"]


class DSMCError(RuntimeError):
    """A run that cannot go on (local phi beyond the closure's range, ...); the message says where."""


def resolve_scheme(scene: Scene) -> DSMCScheme:
    """``auto``: ntc for the boltzmann closure (chi = 1, no collisional transfer), enskog otherwise."""
    sch = scene.dsmc.scheme
    if sch is DSMCScheme.AUTO:
        return DSMCScheme.NTC if not scene.material.closure_obj.collisional_transfer else DSMCScheme.ENSKOG
    return sch


def resolve_kernel(scene: Scene) -> DSMCKernel:
    """``auto``: numba (:mod:`dsmc.kernels`) if importable, else numpy; ``numba`` without numba: ValueError."""
    from . import compiled

    k = scene.dsmc.kernel
    if k is DSMCKernel.NUMBA:
        compiled.require()
        return k
    if k is DSMCKernel.AUTO:
        return DSMCKernel.NUMBA if compiled.available() else DSMCKernel.NUMPY
    return k


class SceneDSMC:
    """One replica of the DSMC of a scene (build, ``step()``, ``run()``)."""

    def __init__(self, scene: Scene, replica: int = 0, state: tuple[dict, dict] | None = None, *,
                 particles: bool = True, init: Init = Init.MAXWELLIAN):
        """Replica ``replica`` (seed ``[dsmc] seed + replica``) of ``scene``.

        ``state``: ``(arrays, meta)`` of a checkpoint of this replica (:meth:`state_arrays`,
        :meth:`state_meta` plus the writer's clock fields): the replica continues from it, bit for
        bit (positions, velocities, smoothed densities, window sums, counters, generator state).
        ``particles=False``: no particles (scales, grids and metadata for the combined outputs).
        ``init``: the initial velocity distribution about the local flow (:class:`dsmc.setup.Init`:
        Maxwellian, or all speeds equal for a relaxation test).
        """
        self.scene = scene
        self.cfg = cfg = scene.dsmc
        m = scene.material
        self.closure = m.closure_obj
        self.alpha = float(m.alpha)
        self.T0 = float(m.T0)
        self.n_mean = float(n_from_phi(m.phi))
        self.hcs = HCS(m.alpha, m.phi, m.T0, self.closure, m.transport_obj)  # the scene's transport set: its nu and zeta
        self.scheme = resolve_scheme(scene)
        d = scene.domain.dimension
        lengths = tuple(scene.box_sigma()) if d else ()
        self.out_grid = CellGrid(tuple(scene.domain.shape()) if d else (), lengths)
        from .cellsize import resolve_subcells

        # the automatic cells (dsmc.subcells = 0) follow the local density during the run (_follow_density)
        self.adaptive = bool(d) and not cfg.subcells
        self._cap_warned = False
        self._step_warned = False
        self.kernel = resolve_kernel(scene)
        self.box = box_of(self.out_grid)
        self.replica = int(replica)
        self.seed = int(cfg.seed) + self.replica
        self.rng = np.random.default_rng(self.seed)
        N = int(cfg.particles)
        self.N = N
        self.w_out = self.n_mean * self.out_grid.ncells / N  # density one particle carries in an output cell
        self._set_grid(resolve_subcells(scene, warn=False))  # run_scene warns once
        # walls and gravity (dsmc/walls.py): None in a periodic scene; a wall scene's clock is s = nu_0 t
        from .walls import engine_walls

        self.walls = engine_walls(scene, self.out_grid, self.n_mean, N, self.kernel.value)
        if self.walls is not None:
            self.hcs = self.walls.clock(self.hcs)
        self.ds = cfg.step / self.hcs.transport.collisions_per_nu  # Enskog collisions per particle per unit scaled time
        self.step_count = 0
        self.s = 0.0
        self.time = 0.0
        self.collisions = 0
        self.counters = RoundStats()
        self.omega_max = 0.0
        self.kept_fraction = float("nan")
        self.last_collisions = None
        self.last_coll_rows = None
        # the homogeneous (0D) scene: its clock follows the measured temperature, its velocities are
        # internal ones rescaled to T ~ 1 (physical v = exp(log_scale) v), see _homogeneous_clock
        self.homogeneous = d == 0
        self.log_scale = 0.0
        self.expected_collisions = 0.0  # 0D: Enskog-Maxwellian expected collisions per particle so far
        self._tracked = None  # 0D: the internal T, see _refresh_tracked
        self.omega_coef = float(collision_frequency(self.n_mean, 1.0, self.closure))  # 4 sqrt(pi) chi n
        if not particles:  # scales, grids and metadata only (what the combined outputs need)
            self.x = self.v = self.density = self.index = self.sampler = self._mode = None
            return
        self._scratch = np.full(N, np.iinfo(np.int64).max, dtype=np.int64) if self.kernel is DSMCKernel.NUMPY else None
        if state is None:
            self.x, self.v, n0_cells = initial_particles(self, Init(init))
        else:
            self.x, self.v, n0_cells = self._state_from(*state)
        self._x_spare = None if self.x is None else np.empty_like(self.x)
        self.density = CellDensity(n0_cells, cfg.step, cfg.chi_relax)
        self.index = CellIndex.build(self.coll_grid, self.x, N)
        self.sampler = CellSampler(self.out_grid.ncells, cfg.blocks, self.n_mean, self.w_out)
        if state is not None:
            self._restore_sampler(*state)
        self._mode = mode_projector(self)
        if self.kernel is DSMCKernel.NUMBA:
            self._compiled_setup()

    # --- collision cells ------------------------------------------------------------------
    def _set_grid(self, subcells: int) -> None:
        """The collision grid of ``subcells`` cells per output cell per axis and what depends on it."""
        self.subcells = int(subcells)
        self.coll_grid = self.out_grid.refine(self.subcells) if self.out_grid.dimension else self.out_grid
        self.parent = self.out_grid.parent(self.coll_grid)
        self.w_coll = self.n_mean * self.coll_grid.ncells / self.N  # density one particle carries in a collision cell
        # density one particle adds to a partner's cell: in 0D the one cell always holds all N particles (no
        # count fluctuations), so the N - 1 partners of a particle carry the whole density n
        self.w_partner = self.n_mean / (self.N - 1) if self.out_grid.dimension == 0 else self.w_coll
        if getattr(self, "_K", None) is not None:
            g = self.coll_grid
            self._shape = np.array(g.shape, dtype=np.int64)
            self._inv_dx = np.array([n / L for n, L in zip(g.shape, g.lengths)], dtype=float)

    def out_density(self) -> np.ndarray:
        """The smoothed density of each output cell (the mean of its collision cells' ``n_bar``)."""
        nb = self.density.n_bar
        return np.bincount(self.parent, nb, minlength=self.out_grid.ncells) * (self.out_grid.ncells / nb.size)

    def _follow_density(self) -> None:
        """Automatic cells: every :data:`dsmc.cellsize.REGRID_EVERY` steps, the subdivision that keeps the cells
        ``<= l/4`` at the densest smoothed output cell (:func:`dsmc.cellsize.local_subcells`); the smoothed
        densities carry over as their output cells' means.  Capped by the particle floor: one warning."""
        from .cellsize import REGRID_EVERY, local_subcells

        if not self.adaptive or self.step_count % REGRID_EVERY:
            return
        sub, want = local_subcells(self.scene, float(self.out_density().max()), self.subcells, max(self.out_grid.dx))
        if want > sub and not self._cap_warned:
            self._cap_warned = True
            import warnings

            from .cellsize import CellSizeWarning, viscosity_bias, viscosity_bias_se

            r = want / sub * 0.25
            warnings.warn(
                f"dsmc.subcells = 0 (auto): the densest region needs {want} collision cells per output cell per axis "
                f"(l/4 there) at step {self.step_count}, the particles allow {sub} ({self.cfg.particles} particles, 2 "
                f"per collision cell at least): cells of about {r:.2g} l there; expect the viscosity there about "
                f"{100 * viscosity_bias(r):+.0f} % (+-{100 * viscosity_bias_se(r):.0f} %) too large (docs/accuracy.md); "
                f"raise dsmc.particles",
                CellSizeWarning, stacklevel=2)
        if sub != self.subcells:
            self._regrid(sub)

    def _regrid(self, subcells: int) -> None:
        """Switch to ``subcells`` collision cells per output cell per axis (between two steps)."""
        n_out = self.out_density()
        self._set_grid(subcells)
        self.density.n_bar = n_out[self.parent].copy()
        self.index = CellIndex.build(self.coll_grid, self.x, self.N)

    # --- scales --------------------------------------------------------------------------
    def T_H(self, t=None) -> float:
        return float(self.hcs.temperature(self.time if t is None else t))

    @property
    def scaled_time(self) -> float:
        return self.s

    @property
    def collisions_per_particle(self) -> float:
        return 2.0 * self.collisions / self.N

    # --- the integrator protocol of granhydro.run.RunLoop ---------------------------------------
    #: a step that would leave the closure's range raises this, with the state unchanged
    unphysical = (DSMCError,)
    error_type = DSMCError

    def take_step(self, s_end: float = math.inf) -> None:
        """One fixed step (``ds``); the loop stops at ``s_end`` (the step is never cut)."""
        self.step()

    def clock(self):
        from granhydro.output import Clock

        return Clock(self.step_count, self.time, self.s, self.collisions_per_particle)

    def max_phi(self) -> float:
        """The largest smoothed collision-cell phi (``nan`` before the first step)."""
        if not self.step_count or self.density is None:
            return float("nan")
        return float(phi_from_n(self.density.n_bar.max()))

    def failure_message(self, exc) -> str:
        return f"{type(exc).__name__}: {exc}"

    def progress_text(self) -> str:
        return f"coll/p={self.collisions_per_particle:.3g}"

    # --- one step ------------------------------------------------------------------------
    def step(self) -> RoundStats:
        self._follow_density()
        if self.homogeneous:
            s1, t1, dt = self._homogeneous_clock()
        else:
            s1 = (self.step_count + 1) * self.ds
            t1 = float(self.hcs.physical_time(s1))
            dt = t1 - self.time
        if self.kernel is DSMCKernel.NUMBA:
            st = self._step_compiled(s1, t1, dt)
        else:
            st = self._step_numpy(s1, t1, dt)
        if self.homogeneous:
            self._homogeneous_after(st, dt)
        else:
            self._watch_step()
        return st

    def _watch_step(self) -> None:
        """Every :data:`dsmc.cellsize.REGRID_EVERY` steps, the step in local collision times at the densest output
        cell (:func:`dsmc.stepsize.local_step`); one :class:`dsmc.stepsize.StepSizeWarning` per replica above
        :data:`dsmc.stepsize.STEP_WARN_ABOVE`."""
        from .cellsize import REGRID_EVERY

        if self._step_warned or self.step_count % REGRID_EVERY:
            return
        from . import stepsize

        step_local, phi, theta = stepsize.local_step(self)
        if step_local > stepsize.STEP_WARN_ABOVE:
            self._step_warned = True
            import warnings

            warnings.warn(stepsize.step_warning(self.cfg.step, step_local, phi, theta, self.step_count, self.s),
                          stepsize.StepSizeWarning, stacklevel=3)

    # --- the homogeneous scene's clock and rescaling -------------------------------------------
    #: rescale the internal velocities to T = 1 when their temperature falls below this
    RESCALE_BELOW = 0.7
    #: 0D: steps between exact recomputations of the tracked temperature
    REFRESH_EVERY = 10
    #: Mean particles per collision cell above which the Enskog step uses the cell-maximum bound
    #: (:func:`dsmc.kernels.enskog_stage_threaded`) instead of :func:`dsmc.kernels.enskog_stage`, whose exact
    #: partner-cell sums cost a pass over the partner cell per candidate (docs/dsmc.md "Performance").
    #: Both sample the same collision process (tests/test_dsmc_enskog_stage.py).
    ENSKOG_CELL_BOUND_ABOVE = 80

    def internal_T(self) -> float:
        """``<|v|^2>/3`` of the internal velocities (0D: the mean velocity is zero to round-off)."""
        v = self.v
        return float(np.einsum("ij,ij->", v, v)) / (3.0 * self.N)

    def _homogeneous_clock(self) -> tuple[float, float, float]:
        """0D: the step is ``step`` Enskog collisions per particle at the *measured* temperature.

        ``dt = step / omega_E(T)`` (internal units, ``omega_E = 4 sqrt(pi) chi n sqrt(T)``), the
        scaled time grows by the fixed ``ds`` (so replicas share the s grid, and ``ds = nu dt`` with
        the measured T: the scaled time of the gas itself), the physical time by ``dt exp(-log_scale)``.
        A clock on Haff's T_H would drift from the gas's own T by the error of the theory's cooling
        rate (exponentially in s), and with it the collisions per step.
        """
        if self._tracked is None or self.step_count % self.REFRESH_EVERY == 0:
            self._refresh_tracked()
        T = self._tracked
        self._T_start = T
        dt = self.cfg.step / (self.omega_coef * math.sqrt(T))
        return (self.step_count + 1) * self.ds, self.time + dt * math.exp(-self.log_scale), dt

    def _homogeneous_after(self, st: RoundStats, dt: float) -> None:
        """0D bookkeeping after a step: expected Enskog-Maxwellian collisions over the step (Haff profile
        between the start and end temperatures), then the exact rescaling to ``T = 1`` (mean velocity,
        pure round-off, removed first: cooling amplifies it as ``T^-1/2`` relative to the thermal speed)."""
        T_s = self._T_start
        T_e = T_s - st.energy_lost / (1.5 * self.N)
        r = math.sqrt(T_s / T_e) if T_e > 0 else 1.0
        f = 1.0 if abs(r - 1.0) < 1e-12 else math.log(r) / (r - 1.0)
        self.expected_collisions += self.omega_coef * math.sqrt(T_s) * dt * f
        self._tracked = T_e
        if T_e < self.RESCALE_BELOW:
            v = self.v
            v -= v.mean(axis=1, keepdims=True)
            factor = 1.0 / math.sqrt(self.internal_T())
            v *= factor
            self.log_scale -= math.log(factor)
            self._refresh_tracked()

    def _refresh_tracked(self) -> None:
        """0D: the exact internal temperature, from the particles (one pass).  Between refreshes (every
        :attr:`REFRESH_EVERY` steps and at each rescaling) it is tracked by the energy each step loses.
        (The compiled 0D stage bounds the speeds itself, per group: no speed bound is tracked.)"""
        v = self.v
        sp2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
        self._tracked = float(sp2.sum()) / (3.0 * self.N)

    def physical_velocities(self) -> np.ndarray:
        """The physical velocities (``v`` itself except in a rescaled homogeneous scene)."""
        return self.v if self.log_scale == 0.0 else self.v * math.exp(self.log_scale)

    def _step_numpy(self, s1: float, t1: float, dt: float) -> RoundStats:
        # streaming and densities into spare buffers: committed only after the phi check, so a run
        # stopped by DSMCError keeps (and checkpoints) the state of the last good step
        x_new = None
        if self.x is not None:
            x_new = self._x_spare
            np.copyto(x_new, self.x)
            stream(x_new, self.v, dt, self.out_grid.lengths)
        idx = CellIndex.build(self.coll_grid, x_new, self.N)
        n_cell = idx.count * self.w_coll
        n_bar, phi_bar = self._smoothed(n_cell, s1)
        if x_new is not None:
            self._x_spare, self.x = self.x, x_new
        self.index = idx
        self.density.n_bar = n_bar
        chi_c = np.asarray(self.closure.chi(phi_bar), dtype=float)
        chin_max = float(chi_c.max()) * float(idx.count.max()) * self.w_partner
        v = self.v
        sp2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
        g_max = 2.0 * math.sqrt(float(sp2.max()))
        enskog = self.scheme is DSMCScheme.ENSKOG
        solid = 2.0 * math.pi if enskog else 0.5 * math.pi
        mcand = int(self.rng.poisson(solid * self.N * chin_max * g_max * dt))
        if enskog:
            i, j, u, w, kept = enskog_candidates(self.rng, self.x, idx, self.coll_grid, chi_c, self.w_partner, chin_max,
                                                 mcand)
        else:
            i, j, u, w, kept = ntc_candidates(self.rng, idx, chi_c, self.w_partner, chin_max, mcand)
        st, coll = process_recorded(v, i, j, u, w, g_max, self.alpha, self._scratch, kernel=not enskog)
        st.candidates = mcand
        self.counters.add(st)
        self.kept_fraction = kept
        self.omega_max = max(self.omega_max, 4.0 * math.pi * chin_max * g_max * dt)
        self.collisions += st.accepted
        self.step_count += 1
        self.s = s1
        self.time = t1
        self.last_collisions = coll
        self.last_dt = dt
        return st

    @property
    def periodic_axes(self) -> tuple[bool, ...]:
        """Per axis of the box: periodic (True) or walled."""
        walls = getattr(self, "walls", None)
        d = self.out_grid.dimension
        return tuple(not w for w in walls.walled) if walls is not None else (True,) * d

    def _chi_box(self):
        """``(shape, h, periodic)`` of the box of collision cells whose mean smoothed density chi sees
        (``dsmc.chi_width``: :func:`dsmc.spatial.box_halfwidths`; symmetric and shrinking at walls); ``h = None``: the
        cell alone."""
        g = self.coll_grid
        if not g.dimension or getattr(self.closure, "kind", None) is ContactClosure.BOLTZMANN:  # chi = 1 anyway
            return None, None, None
        h = box_halfwidths(self.cfg.chi_width, g.dx)
        if not any(h):
            return None, None, None
        return tuple(int(n) for n in g.shape), h, self.periodic_axes

    def _smoothed(self, n_cell: np.ndarray, s1: float) -> tuple[np.ndarray, np.ndarray]:
        """The relaxed cell densities ``n_bar`` for the step to ``s1`` (not yet committed) and the ``phi`` chi sees
        (of their box means, :meth:`_chi_box`); :class:`DSMCError` when that phi leaves the closure's range."""
        n_bar = self.density.relaxed(n_cell)
        shape, h, periodic = self._chi_box()
        phi_bar = phi_from_n(n_bar if h is None else box_mean(n_bar, shape, h, periodic))
        self._check_phi(float(np.max(phi_bar)), s1)
        return n_bar, phi_bar

    def _check_phi(self, phi_max: float, s1: float) -> None:
        if phi_max > self.closure.phi_max:
            raise DSMCError(
                f"smoothed local phi = {phi_max:.4g} exceeds the {self.closure.name} closure's range "
                f"{self.closure.valid_range} at step {self.step_count + 1}, s = {s1:.6g}"
            )

    def _smoothed_chi(self, count: np.ndarray, s1: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_smoothed` of ``count * w_coll`` and the closure's chi of its phi, in one compiled pass
        (:func:`dsmc.kernels.smoothed_cells`; the same floats): ``(n_bar, phi_bar, chi)``."""
        cs = getattr(self.closure, "kind", None) is ContactClosure.CARNAHAN_STARLING  # other closures: their chi
        n_bar, phi_bar, chi_c, phi_top = self._K.smoothed_cells(count, self.w_coll, self.density.n_bar,
                                                                 self.density.eps, cs, *self._chi_box(),
                                                                 work=self._box_work)
        self._check_phi(phi_top, s1)
        if chi_c is None:
            chi_c = np.ascontiguousarray(self.closure.chi(phi_bar), dtype=float)
        return n_bar, phi_bar, chi_c

    # --- the compiled step (dsmc.kernels): per-cell majorants, particles sorted by cell ----------
    def _compiled_setup(self) -> None:
        from . import kernels

        # compile or load from the cache now, not inside the first step (0D: only the one-cell stage)
        kernels.warm_up(scene_stages=bool(self.out_grid.dimension))
        g, N = self.coll_grid, self.N
        d = g.dimension
        self._K = kernels
        self._order_id = np.arange(N, dtype=np.int64)
        self._v_spare = np.empty_like(self.v)
        # the 0D stage's regrouping labels (the inhomogeneous steps store the particles in cell order: no cell ids)
        self._cell_tmp = None if d else np.empty(N, dtype=np.int64)
        if d:
            self._lengths = np.array(g.lengths, dtype=float)
            self._set_grid(self.subcells)  # _shape, _inv_dx
        self._coll_rows = np.zeros((9, self.out_grid.ncells))
        self._box_work = [None, None]  # the chi box passes' buffers, kept between steps (_smoothed_chi)

    def _step_compiled(self, s1: float, t1: float, dt: float) -> RoundStats:
        K, g, N = self._K, self.coll_grid, self.N
        if g.dimension:  # dilute: _step_ntc; enskog: _step_enskog (both: streaming fused into the sort)
            return self._step_ntc(s1, t1, dt) if self.scheme is not DSMCScheme.ENSKOG else self._step_enskog(s1, t1, dt)
        # the 0D scene: threaded groups, regrouped about once per collision per particle
        count = np.array([N], dtype=np.int64)
        n_bar, phi_bar = self._smoothed(count * self.w_coll, s1)
        self.index = CellIndex(self.index.cell, self._order_id, np.zeros(1, dtype=np.int64), count)
        self.density.n_bar = n_bar
        chi_c = np.ascontiguousarray(self.closure.chi(phi_bar), dtype=float)
        enskog = self.scheme is DSMCScheme.ENSKOG
        rows = self._coll_rows
        rows[:] = 0.0
        res = K.homogeneous_stage(K.seed_state(self.rng), self.v, self._v_spare, self._cell_tmp, K.HOMOGENEOUS_GROUP,
                                  self.step_count % max(1, math.ceil(1.0 / self.cfg.step)) == 0, chi_c[0],
                                  self.w_partner, dt, self.alpha, rows, enskog)
        return self._account(res[:5], res[5], rows if enskog else None, s1, t1, dt)

    def _stream_sorted(self, s1: float, dt: float):
        """Streaming and the counting sort of the compiled inhomogeneous steps, and the densities with the phi check:
        ``(start, count, n_bar, phi_bar, chi)``, the streamed particles (``x``, ``v``) committed in cell order.

        1. the cell counts of the streamed particles (:func:`dsmc.kernels.stream_counts`); the dilute step's
           collision pass made them already (its ``StreamPlan``), unless walls, another grid or a change of
           ``x``/``v`` between the steps (the sort then finds the counts wrong and they are redone);
        2. the densities and the phi check (``DSMCError`` before any state changes: the wall counters and the
           generator as before the step), then streaming and the stable counting sort in one scatter
           (:func:`dsmc.kernels.stream_sort_planned`) into the spares, which become the particles."""
        K, g = self._K, self.coll_grid
        xs, vs, dts = self.x, self.v, dt
        wall_step = None  # a wall scene: the flight's counters, added once the step passes the phi check
        if self.walls is not None:  # free flight with gravity and walls, then the sort alone
            xs, vs, wall_step = self.walls.flight(self.x, self.v, dt, self.rng)
            dts = 0.0
        plan = getattr(self, "_plan", None)
        if plan is None:
            plan = self._plan = K.StreamPlan()
        grid = (self._lengths, self._inv_dx, self._shape)
        start = np.empty(g.ncells, dtype=np.int64)
        for attempt in range(2):
            count = K.stream_counts(plan, xs, vs, dts, *grid)
            try:
                n_bar, phi_bar, chi_c = self._smoothed_chi(count, s1)
            except DSMCError:
                if attempt:
                    if wall_step is not None:  # the refused step's re-emissions undone: the generator as before it
                        self.walls.discard(wall_step, self.rng)
                    raise
                plan.clear()  # planned counts may be of other particles: the particles' own counts decide
                continue
            if K.stream_sort_planned(plan, xs, vs, dts, *grid, self._x_spare, self._v_spare, count, start):
                break
            plan.clear()  # counts of other particles (x or v changed since they were made): count these
        else:
            raise RuntimeError("dsmc.kernels.stream_sort_planned refused the counts it had just made")
        if wall_step is not None:
            self.walls.add(wall_step)
        self._x_spare, self.x = self.x, self._x_spare
        self._v_spare, self.v = self.v, self._v_spare
        self.index = SortedCellIndex(start, count, self._order_id)
        self.density.n_bar = n_bar
        return start, count, n_bar, phi_bar, chi_c

    def _step_enskog(self, s1: float, t1: float, dt: float) -> RoundStats:
        """The compiled Enskog step: :meth:`_stream_sorted` (stream and sort in one scatter, the phi check), then
        the collision stage: :func:`dsmc.kernels.enskog_stage` (velocity-aware bounds; its per-step arrays in the
        engine's :class:`dsmc.kernels.EnskogWork`), or above :attr:`ENSKOG_CELL_BOUND_ABOVE` particles per
        collision cell :func:`dsmc.kernels.enskog_stage_threaded` (the cell-maximum bound).  Wall scenes: the
        stage runs on the grid padded with ghost cells (``walls.enskog_args``)."""
        K, g, N = self._K, self.coll_grid, self.N
        start, count, n_bar, phi_bar, chi_c = self._stream_sorted(s1, dt)
        # the collision pass makes no counts for the next step: the plan's (of the arrays just sorted) could match a
        # later step's (the wall flight's reused buffers, dt = 0) and cost a refused sort; the next step counts anew
        self._plan.clear()
        v = self.v
        rows = self._coll_rows
        rows[:] = 0.0
        seed = K.seed_state(self.rng)
        og = self.out_grid
        if N > self.ENSKOG_CELL_BOUND_ABOVE * g.ncells:  # crowded cells: the cell-maximum bound
            n_cell = count * self.w_coll
            vmax_c = np.empty(g.ncells)
            K.cell_vmax(v, start, count, vmax_c)
            vmax_nb = K.neighbourhood_max(vmax_c, self.parent, og.shape, og.dx)[self.parent]
            chi_nb = K.neighbourhood_max(chi_c, self.parent, og.shape, og.dx)[self.parent]
            n_nb = K.neighbourhood_max(n_cell, self.parent, og.shape, og.dx)[self.parent]
            bound = np.ascontiguousarray(chi_nb * n_nb * (vmax_c + vmax_nb))
            args = (v, self.x, start, count, self._inv_dx, self._shape, chi_c, self.w_coll, bound,
                    np.ascontiguousarray(chi_nb), vmax_c, dt, self.alpha, self.parent, rows, True)
            if self.walls is not None:  # ghost cells beyond the walls: no partner across a wall
                args = self.walls.enskog_args(*args)
            res = K.enskog_stage_threaded(seed, *args, self.subcells)
            omax_step = 4.0 * math.pi * float(np.max(bound)) * dt
        else:  # contact-point partners; velocity-aware bounds per output-cell neighbourhood (in the stage)
            x, start_, count_, inv_dx, shape, chi_, parent = (self.x, start, count, self._inv_dx, self._shape, chi_c,
                                                              self.parent)
            if self.walls is not None:  # ghost cells beyond the walls: no partner across a wall
                nil = np.zeros(g.ncells)
                (_, x, start_, count_, inv_dx, shape, chi_, _, _, _, _, _, _, parent, _, _) = self.walls.enskog_args(
                    v, x, start, count, inv_dx, shape, chi_c, self.w_coll, nil, nil, nil, dt, self.alpha, parent,
                    rows, True)
            work = getattr(self, "_enskog_work", None)
            if work is None:
                work = self._enskog_work = K.EnskogWork()
            res = K.enskog_stage(seed, v, x, start_, count_, inv_dx, shape, chi_, self.w_coll, dt, self.alpha, parent,
                                 rows, True, og.shape, og.dx, self.subcells, work)
            omax_step = res[5]
        return self._account(res[:5], omax_step, rows, s1, t1, dt)

    def _account(self, res, omax: float, rows, s1: float, t1: float, dt: float) -> RoundStats:
        """The bookkeeping after a compiled collision stage: counters, clocks, the step's transfer rows."""
        cand, acc, viol, energy, vmax2 = res
        st = RoundStats(candidates=int(cand), accepted=int(acc), energy_lost=float(energy), violations=int(viol),
                        rounds=1, max_speed2=float(vmax2))
        self.counters.add(st)
        self.kept_fraction = acc / cand if cand else float("nan")
        self.omega_max = max(self.omega_max, float(omax))
        self.collisions += st.accepted
        self.step_count += 1
        self.s = s1
        self.time = t1
        self.last_collisions = None
        self.last_coll_rows = rows
        self.last_dt = dt
        return st

    def _step_ntc(self, s1: float, t1: float, dt: float) -> RoundStats:
        """The compiled dilute (NTC) step, in the engine's order (stream, sort, densities and the phi check,
        collisions), in three passes over the particles instead of five (docs/dsmc.md "Performance"):

        1. the cell counts of the streamed particles (:func:`dsmc.kernels.stream_counts`); the previous
           step's collision pass counted them already (its ``StreamPlan``), unless walls, another grid or a
           change of ``x``/``v`` between the steps (the sort then finds the counts wrong and they are redone);
        2. the densities and the phi check (``DSMCError`` before any state changes), then streaming and the
           stable counting sort in one scatter (:func:`dsmc.kernels.stream_sort_planned`) into the spares;
        3. NTC cell by cell (:func:`dsmc.kernels.ntc_stage_next`), which also counts the cells of the next
           step's streaming while each cell's particles are in the cache.

        The particles are then stored in cell order (``index.order`` is the identity)."""
        K = self._K
        grid = (self._lengths, self._inv_dx, self._shape)
        start, count, n_bar, phi_bar, chi_c = self._stream_sorted(s1, dt)
        plan = self._plan
        # the next step's dt, as step() will compute it (walls: their flight comes first, nothing to plan)
        dt_next = None if self.walls is not None else float(self.hcs.physical_time((self.step_count + 2) * self.ds)) - t1
        res = K.ntc_stage_next(K.seed_state(self.rng), self.v, self.x, start, count, chi_c, self.w_coll, dt,
                               self.alpha, plan, dt_next, *grid)
        return self._account(res[:5], res[5], None, s1, t1, dt)

    def out_cells(self) -> np.ndarray:
        return self.parent[self.index.cell]

    def _internal_scales(self) -> tuple[float, float]:
        """``(v0_H, T_H)`` in the units of the internal velocities ``v`` (the physical ones when not rescaled)."""
        T_H = self.T_H()
        return math.sqrt(2.0 * T_H) * math.exp(-self.log_scale), T_H * math.exp(-2.0 * self.log_scale)

    def sample(self, with_collisions: bool = True) -> None:
        """Add the current state (and the last step's collisions) to the window sums."""
        v0H, T_H = self._internal_scales()
        cells = self.out_cells()
        rows = None
        if with_collisions and self.scheme is DSMCScheme.ENSKOG:
            rows = self.last_coll_rows
            if rows is None and self.last_collisions is not None:
                coll = self.last_collisions
                rows = collision_rows(coll, cells[coll.a], cells[coll.b], self.out_grid.ncells)
        self.sampler.add(cells, self.v, v0H, T_H, getattr(self, "last_dt", None), rows)

    # --- diagnostics ---------------------------------------------------------------------
    def diagnostics(self) -> dict:
        from .observables import diagnostics

        return diagnostics(self)

    # --- window fields -------------------------------------------------------------------
    def window(self) -> tuple[dict, dict, int]:
        """``(scaled fields, block errors, steps)`` of the current window (the instant if empty);
        computed once per (step, window state): every writer of a step reads the same arrays."""
        key = (self.step_count, self.sampler.k, id(self.sampler.sums))
        if getattr(self, "_wcache", (None,))[0] != key:
            self._wcache = (key, self._window())
        return self._wcache[1]

    def _window(self) -> tuple[dict, dict, int]:
        if self.sampler.empty:  # the instant, in a scratch sampler (writers only read the state)
            tmp = CellSampler(self.out_grid.ncells, self.cfg.blocks, self.n_mean, self.w_out)
            v0H, T_H = self._internal_scales()
            tmp.add(self.out_cells(), self.v, v0H, T_H)
            f, e = tmp.fields()
            return f, e, 1
        f, e = self.sampler.fields()
        return f, e, self.sampler.k

    def snapshot_from(self, scaled: dict, err: dict, steps: int, replicas: int = 1):
        from .observables import make_snapshot

        return make_snapshot(self, scaled, err, steps, replicas, self.step_count, self.time, self.s,
                             self.collisions_per_particle)

    def snapshot(self):
        f, e, k = self.window()
        return self.snapshot_from(f, e, k)

    # --- state (checkpoint) -----------------------------------------------------------------
    def state_arrays(self) -> dict:
        """The arrays a bitwise continuation needs: ``x`` (if resolved), ``v``, ``n_bar``, the window sums."""
        out = {"v": self.v.copy(), "n_bar": self.density.n_bar.copy(),
               "sampler_sums": self.sampler.sums.copy(), "sampler_steps": self.sampler.steps.copy()}
        if self.x is not None:
            out["x"] = self.x.copy()
        return out

    def state_meta(self) -> dict:
        """JSON-able counters and the generator state (the writer adds step, time, scaled_time)."""
        from dataclasses import asdict

        from granhydro.output import rng_state

        return {"rng_state": rng_state(self.rng), "step_count": self.step_count, "collisions": self.collisions,
                "replica": self.replica, "seed": self.seed, "particles": self.N, "counters": asdict(self.counters),
                "omega_max": self.omega_max, "kept_fraction": self.kept_fraction,
                "sampler_k": self.sampler.k, "sampler_expected": self.sampler.expected,
                "log_scale": self.log_scale, "expected_collisions": self.expected_collisions,
                "subcells": self.subcells, "tracked": self._tracked,
                "warned": {"cell_cap": self._cap_warned, "step": self._step_warned},
                **({"walls": self.walls.state()} if self.walls is not None else {})}

    def _state_from(self, arrays: dict, meta: dict):
        """Positions, velocities, n_bar and counters from a checkpoint of this replica (checked first)."""
        from granhydro.output import CheckpointError, rng_from_state

        d, N = self.out_grid.dimension, self.N
        if int(meta.get("subcells", self.subcells)) != self.subcells:  # automatic cells refined during the run
            self._set_grid(int(meta["subcells"]))
        want = {"v": (3, N), "n_bar": (self.coll_grid.ncells,), "sampler_sums": None, "sampler_steps": (self.cfg.blocks,)}
        if d:
            want["x"] = (d, N)
        for k, shape in want.items():
            if k not in arrays:
                raise CheckpointError(f"checkpoint lacks the dsmc array {k!r} (has {sorted(arrays)})")
            if shape is not None and tuple(arrays[k].shape) != shape:
                raise CheckpointError(f"checkpoint array {k} has shape {tuple(arrays[k].shape)}, this run needs {shape}")
        if int(meta.get("replica", -1)) != self.replica or int(meta.get("seed", -1)) != self.seed:
            raise CheckpointError(f"checkpoint is of replica {meta.get('replica')} (seed {meta.get('seed')}), "
                                  f"not replica {self.replica} (seed {self.seed})")
        self.rng = rng_from_state(meta["rng_state"])
        self.step_count = int(meta["step_count"])
        self.s = float(meta["scaled_time"])
        self.time = float(meta["time"])
        self.collisions = int(meta["collisions"])
        self.counters = RoundStats(**meta["counters"])
        self.omega_max = float(meta["omega_max"])
        self.kept_fraction = float(meta["kept_fraction"])
        self.log_scale = float(meta.get("log_scale", 0.0))
        self.expected_collisions = float(meta.get("expected_collisions", 0.0))
        tr = meta.get("tracked")  # the tracked 0D temperature (older checkpoints: [T, max |v|^2], the bound unused)
        self._tracked = None if tr is None else float(tr[0] if isinstance(tr, (list, tuple)) else tr)
        warned = meta.get("warned", {})  # once-per-replica warnings already given (a resumed run does not repeat them)
        self._cap_warned = bool(warned.get("cell_cap", False))
        self._step_warned = bool(warned.get("step", False))
        if self.walls is not None:
            self.walls.restore(meta.get("walls"))
        x = np.array(arrays["x"], dtype=float, order="C") if d else None
        return x, np.array(arrays["v"], dtype=float, order="C"), np.array(arrays["n_bar"], dtype=float)

    def _restore_sampler(self, arrays: dict, meta: dict) -> None:
        from granhydro.output import CheckpointError

        sums = np.array(arrays["sampler_sums"], dtype=float)
        if sums.shape != self.sampler.sums.shape:
            raise CheckpointError(f"checkpoint array sampler_sums has shape {sums.shape}, "
                                  f"this run needs {self.sampler.sums.shape}")
        self.sampler.sums = sums
        self.sampler.steps = np.array(arrays["sampler_steps"], dtype=np.int64)
        self.sampler.k = int(meta["sampler_k"])
        self.sampler.expected = int(meta["sampler_expected"])

    def record_subcells_used(self, lo: int, hi: int) -> None:
        """Automatic cells: the range of subdivisions a run used (its rows' ``subcells``), for :meth:`meta`."""
        self._subcells_used = (int(lo), int(hi))

    def _cells_meta(self) -> dict:
        """``subcells`` and ``collision_cells`` of :meth:`meta`: the values, or with automatic cells ``"auto"`` and
        ``subcells_used``: the range of a finished run (:meth:`record_subcells_used`), else the current one."""
        if not self.adaptive:
            return {"subcells": self.subcells, "collision_cells": self.coll_grid.ncells}
        used = getattr(self, "_subcells_used", None)
        if used is None:
            text = f"{self.subcells} at step {self.step_count}"
        else:
            text = str(used[0]) if used[0] == used[1] else f"{used[0]}-{used[1]}"
        return {"subcells": "auto", "subcells_used": f"{text} (automatic cells, dsmc.cellsize; per row: the column subcells)",
                "collision_cells": f"{self.out_grid.ncells} x subcells^{self.out_grid.dimension}"}

    def resolved_toml(self) -> str:
        return scene_to_toml(self.scene, header="resolved scene of a dsmc run (every key, defaults filled in)")

    def meta(self) -> dict:
        from granhydro.output import cools_freely, run_metadata

        from .compiled import kernel_meta as compiled_meta

        c = self.cfg
        out = run_metadata(
            self.alpha, self.scene.material.phi, self.closure, T0=self.T0, transport=self.hcs.transport, code_run="dsmc",
            hcs_cooling=cools_freely(self.scene),
            scheme=self.scheme.value, kernel=self.kernel.value, particles=self.N, replicas=c.replicas,
            step_mean_free_times=c.step, window_s=c.window,
            chi_density=(f"smoothed density (chi_relax = {c.chi_relax} mean free times) of the contact midpoint's "
                         f"collision cell, averaged over a box of chi_width = {c.chi_width:g} sigma about it"),
            cells=self.out_grid.ncells, **self._cells_meta(),
            box_sigma=" x ".join(f"{L:.6g}" for L in self.out_grid.lengths) or "homogeneous",
            time_unit="time: physical t (code units); scaled_time: s with ds = nu_H dt (Haff reference)",
        )
        out.update(compiled_meta(self.kernel.value))
        if self.walls is not None:
            out.update(self.walls.meta())
        else:  # a seeded mode: its linear-theory rate, as the hydro's header has it (granhydro plot draws it)
            from .rates import linear_rate

            rate = linear_rate(self.scene)
            if math.isfinite(rate):
                out.update(mode_growth_rate=rate, mode_growth_rate_source="granhydro.stability.LinearHCS")
        return out
