"""DSMC walls and gravity: free flight with a body force, specular and diffuse thermal walls.

Arrays follow :mod:`dsmc.engine`: positions ``x`` and velocities ``v`` of shape ``(3, N)`` (code
units ``m = sigma = k_B = 1``; physical velocities, i.e. an engine that rescales velocities must
keep ``log_scale = 0`` in a wall scene or pass ``T_w`` and ``g`` in its internal units:
``T_w exp(-2 log_scale)``, ``g exp(-2 log_scale)``).

One call, :func:`free_flight`, replaces the periodic ``x += v dt`` of the engine for a box with
walls on some axes: each particle flies ballistically under gravity ``g`` (a vector, eps/sigma),
and a particle that reaches a wall during the step is reflected there at its exact crossing time
and flies on for the rest of the step:

* ``"specular"``: the normal velocity is reversed (elastic smooth wall);
* ``"no_slip"``: bounce-back, every velocity component reversed (elastic and adiabatic like the
  hydrodynamic no-slip wall, and the mean tangential velocity at the wall is 0);
* ``"thermal"``: diffuse re-emission from a wall at rest at temperature ``T_w``: the normal speed from
  the flux-weighted Maxwellian ``p(v_n) = (v_n / T_w) exp(-v_n^2 / (2 T_w))`` (so the wall's
  outgoing flux is a half Maxwellian at ``T_w``), tangential components Gaussian with variance ``T_w``.

A wall kind ``"periodic"`` wraps the axis.  ``sides[a] = (lo_kind, hi_kind)`` for a = 0, 1, 2 (a
kind per side, or ``("periodic", "periodic")``), ``lengths[a]`` the box side.  Several wall hits in
one step are handled (loop until no particle is outside); the step should still be small against
the crossing time ``dx / v0`` for the collision cells' sake.

The energy exchanged with the thermal walls is returned (per wall, summed over the step), the
DSMC's measure of the wall heat flux (to compare with the hydro column ``wall_heat_x_lo`` etc.).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

PERIODIC, SPECULAR, THERMAL, NO_SLIP = "periodic", "specular", "thermal", "no_slip"
KINDS = (PERIODIC, SPECULAR, THERMAL, NO_SLIP)


def emit_thermal(rng, count: int, T_w: float, normal_sign: float, axis: int):
    """Velocities (3, count) of particles re-emitted by a thermal wall at ``T_w`` into ``normal_sign * e_axis``."""
    v = rng.normal(0.0, np.sqrt(T_w), size=(3, count))
    u = rng.random(count)
    v[axis] = normal_sign * np.sqrt(-2.0 * T_w * np.log1p(-u))  # flux-weighted (Rayleigh) normal speed
    return v


def _crossing_time(x0, v0, g, wall):
    """Smallest t > 0 with ``x0 + v0 t + g t^2 / 2 = wall`` (inf if none), for arrays x0, v0 and a scalar g."""
    c = x0 - wall
    if g == 0.0:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -c / v0
        return np.where(t > 0, t, np.inf)
    disc = np.sqrt(np.maximum(v0 * v0 - 2.0 * g * c, 0.0))
    q = -0.5 * (v0 + np.where(v0 >= 0, 1.0, -1.0) * disc)  # the stable pair of roots: q / (g/2) and c / q
    with np.errstate(divide="ignore", invalid="ignore"):
        roots = np.stack([q / (0.5 * g), np.where(q != 0, c / q, np.inf)])
    roots = np.where(roots > 0, roots, np.inf)
    return roots.min(axis=0)


def free_flight(x, v, dt: float, lengths, sides, g=(0.0, 0.0, 0.0), T_w: float = 1.0, rng=None, max_bounces: int = 100,
                impulse: dict | None = None):
    """Advance ``x, v`` in place by ``dt`` with gravity and walls; returns the wall energy input per wall.

    ``x`` has shape ``(d, N)`` (the resolved axes, d <= 3), ``v`` shape ``(3, N)``; ``g`` is a
    3-vector (only its resolved components move positions; every component changes ``v``).
    Returns ``{"x_lo": E, ...}``: kinetic energy carried INTO the gas by each thermal wall during the
    step (emitted minus absorbed, total over particles, m = 1).  ``impulse``: a dict that receives,
    per wall, the normal momentum the wall gave the gas during the step (``sum (v_out - v_in)_n``,
    m = 1; the wall's pressure times area and dt).  On return every position on a walled axis
    lies in ``[0, L)`` (a particle left exactly on the upper wall is moved to the largest float
    below ``L``, so a cell index ``floor(x n / L)`` never wraps it to the other wall).
    """
    heat = _fly(x, v, dt, lengths, sides, g, T_w, rng, max_bounces, impulse)
    _wrap(x, lengths, sides)
    return heat


def _fly(x, v, dt, lengths, sides, g, T_w, rng, max_bounces, impulse):
    """:func:`free_flight` without the final wrap/clip of the positions (the caller does it once)."""
    d = x.shape[0]
    g = np.asarray(g, float)
    gd = g[:d, None]
    remaining = np.full(x.shape[1], float(dt))
    heat = {}
    active = np.arange(x.shape[1])
    nax = min(d, len(sides))
    for _bounce in range(max_bounces + 1):
        xa, va, ra = x[:, active], v[:, active], remaining[active]
        xn = xa + va[:d] * ra + 0.5 * gd * ra * ra
        vn = va + g[:, None] * ra
        # first wall crossed by each particle (smallest crossing time over walled axes)
        t_hit = np.full(active.size, np.inf)
        which = np.full(active.size, -1)
        for a in range(nax):
            lo_k, hi_k = sides[a]
            L = float(lengths[a])
            if lo_k == PERIODIC:
                continue
            for side, wall, out in ((0, 0.0, xn[a] < 0.0), (1, L, xn[a] > L)):
                if not np.any(out):
                    continue
                idx = np.nonzero(out)[0]
                t = _crossing_time(xa[a, idx], va[a, idx], g[a], wall)
                t = np.clip(np.nan_to_num(t, nan=0.0, posinf=ra[idx]), 0.0, ra[idx])
                better = t < t_hit[idx]
                t_hit[idx[better]] = t[better]
                which[idx[better]] = 2 * a + side
        hit = which >= 0
        miss = ~hit
        x[:, active[miss]] = xn[:, miss]
        v[:, active[miss]] = vn[:, miss]
        if not np.any(hit):
            break
        hi_idx = np.nonzero(hit)[0]
        th = t_hit[hi_idx]
        xh = xa[:, hi_idx] + va[:d, hi_idx] * th + 0.5 * gd * th * th
        vh = va[:, hi_idx] + g[:, None] * th
        for code in np.unique(which[hi_idx]):
            a, side = divmod(int(code), 2)
            sel = which[hi_idx] == code
            kind = sides[a][side]
            key = f"{'xyz'[a]}_{'lo' if side == 0 else 'hi'}"
            xh[a, sel] = 0.0 if side == 0 else float(lengths[a])
            vn_in = vh[a, sel].copy()
            if kind == SPECULAR:
                vh[a, sel] = -vh[a, sel]
            elif kind == NO_SLIP:  # bounce-back: every component reversed (no slip on average, adiabatic)
                vh[:, sel] = -vh[:, sel]
            elif kind == THERMAL:
                if rng is None:
                    raise ValueError("a thermal wall needs rng (a numpy Generator)")
                e_in = 0.5 * np.sum(vh[:, sel] ** 2)
                vh[:, sel] = emit_thermal(rng, int(np.sum(sel)), T_w, 1.0 if side == 0 else -1.0, a)
                heat[key] = heat.get(key, 0.0) + float(0.5 * np.sum(vh[:, sel] ** 2) - e_in)
            else:  # pragma: no cover - validated by the scene
                raise ValueError(f"wall kind {kind!r} is not one of {KINDS}")
            if impulse is not None:
                impulse[key] = impulse.get(key, 0.0) + float(np.sum(vh[a, sel] - vn_in))
        x[:, active[hi_idx]] = xh
        v[:, active[hi_idx]] = vh
        remaining[active[hi_idx]] = ra[hi_idx] - th
        active = active[hi_idx]
    else:  # pragma: no cover
        raise RuntimeError(f"more than {max_bounces} wall hits in one step: the step is far too long")
    return heat


def _wrap(x, lengths, sides) -> None:
    """Periodic axes wrapped into ``[0, L)``; walled axes clipped to ``[0, L)`` (round-off), in place."""
    for a in range(min(x.shape[0], len(sides))):
        L = float(lengths[a])
        if sides[a][0] == PERIODIC:
            x[a] %= L
        else:  # round-off: keep every position in [0, L)
            np.clip(x[a], 0.0, np.nextafter(L, 0.0), out=x[a])


# --- the engine's wall hook (dsmc.engine.SceneDSMC.walls) ------------------------------------------------


@dataclass
class WallStep:
    """What one step's flight would add to the wall counters (:meth:`DSMCWalls.flight`): the energy and the normal
    impulse per wall (simulated units), and the generator state before the step's re-emissions."""

    rng_state: dict
    energy: dict = field(default_factory=dict)
    impulse: dict = field(default_factory=dict)


class WallClock:
    """The clock of a wall scene: ``s = nu_0 t`` with ``nu_0 = nu(<n>, T0)`` of the scene's transport set,
    the same clock as the hydrodynamic wall solver (:class:`granhydro.walls.simulation.WallClock`), and a
    constant reference temperature ``T_w`` in place of Haff's ``T_H`` (so ``theta = T / T_w`` and the
    sampler's scaled units are fixed).  Stands in for :class:`granhydro.hcs.HCS` in the engine."""

    zeta_star = 0.0

    def __init__(self, hcs, nu0: float, T_ref: float):
        self.transport = hcs.transport
        self.nu0 = float(nu0)
        self.T_ref = float(T_ref)
        self.t0 = float("nan")  # no Haff time

    def nu_H(self, t=None):
        return self.nu0

    def scaled_time(self, t):
        return self.nu0 * np.asarray(t, float)

    def physical_time(self, s):
        return np.asarray(s, float) / self.nu0

    def temperature(self, t):
        return self.T_ref + 0.0 * np.asarray(t, float)


class DSMCWalls:
    """What the DSMC engine needs for a scene with ``[walls]`` (docs/walls.md, "DSMC walls").

    The engine (:class:`dsmc.engine.SceneDSMC`) holds one as ``self.walls`` (``None`` in a periodic
    scene) and calls it at three points of a step, in this order:

    1. :meth:`flight` instead of the periodic streaming: ballistic flight under gravity with the
       walls (:func:`free_flight`, bit for bit) into the hook's buffers, ``x, v`` left as they are; the
       compiled sort then runs with ``dt = 0``.  The step's wall counters come back with it
       (:class:`WallStep`): once the step has passed the engine's phi check the engine calls
       :meth:`add`; a step refused there (:class:`dsmc.engine.DSMCError`) calls :meth:`discard`,
       which puts the generator back to its state before the re-emissions, so the error checkpoint
       holds the counters and the random stream of the last good step.
    2. :meth:`enskog_args` on the arguments of the compiled Enskog stage: the collision grid padded
       with empty ghost cells (``ceil(1/dx) + 1`` per walled side, positions shifted), so that a
       contact point ``x_i - sigma w`` beyond a wall finds an empty cell and the candidate is
       **rejected**: the density outside the box is 0, so the Enskog collision integral has no
       partner there (no periodic wrap across a wall).  The contact point may lie in the box
       within ``sigma`` of the wall (point particles, the wall at the centres' boundary): the
       particles there collide only with partners on the inner side, which is the Enskog
       equation on ``[0, L]`` with ``f = 0`` outside.
    3. :meth:`row` adds the wall columns to the diagnostics row (cumulative energies, impulses).

    Energies and impulses are accumulated in simulated-particle units (m = 1) and reported per
    unit wall area (1D) or per unit length in z (2D), as the hydrodynamic diagnostics.
    """

    def __init__(self, scene, grid, n_mean: float, N: int):
        from granhydro.closures import nu
        from granhydro.scene import AXES, WallKind

        w = scene.walls
        d = scene.domain.dimension
        if d not in (1, 2):
            raise ValueError(f"domain.dimension = {d}: the DSMC walls need a 1D or 2D scene")
        self.cfg = w
        self.d = d
        self.lengths = tuple(float(L) for L in grid.lengths)
        self.sides = tuple((w.kinds(a)[0].value, w.kinds(a)[1].value) for a in range(d))
        self.walled = tuple(w.kinds(a)[0] is not WallKind.PERIODIC for a in range(d))
        self.T_w = float(w.T_w)
        self.g = np.zeros(3)
        if w.gravity > 0:
            self.g[AXES.index(w.gravity_axis)] = -float(w.gravity)
        self.gravity_axis = AXES.index(w.gravity_axis)
        m = scene.material
        self.nu0 = float(nu(n_mean, m.T0, m.closure_obj, m.transport_obj))
        self.wbox = n_mean * float(np.prod(self.lengths)) / N  # particles (per unit area / length) one carries
        self.keys = [f"{'xyz'[a]}_{s}" for a in range(d) if self.walled[a] for s in ("lo", "hi")]
        self.energy = {k: 0.0 for k in self.keys}  # into the gas since the start (simulated units)
        self.impulse = {k: 0.0 for k in self.keys}  # normal momentum given to the gas since the start
        self._pad_key = None  # the collision grid the ghost padding was built for (automatic cells change it)
        self._padded: dict = {}  # per-argument padded buffers of that grid (see _pad)
        self._xbuf = self._vbuf = self._out = self._tmp = self._xpad = None  # per-step buffers, reused

    def _pad_tables(self, shape, inv_dx) -> None:
        """Ghost padding of the collision grid ``shape`` (``ceil(1/dx) + 1`` empty cells beyond each wall)."""
        key = tuple(int(n) for n in shape)
        if key == self._pad_key:
            return
        dx = [1.0 / float(i) for i in inv_dx]
        self.ghost = tuple(int(math.ceil(1.0 / h - 1e-12)) + 1 if self.walled[a] else 0 for a, h in enumerate(dx))
        self.pad_shape = np.array([n + 2 * G for n, G in zip(key, self.ghost)], dtype=np.int64)
        self.shift = np.array([G * h for G, h in zip(self.ghost, dx)])[:, None]
        ncells = int(np.prod(key))
        ids = np.arange(ncells)
        flat = np.zeros(ncells, dtype=np.int64)
        stride_r, stride_p = 1, 1
        for a in range(self.d):
            i = (ids // stride_r) % key[a]
            flat += stride_p * (i + self.ghost[a])
            stride_r *= key[a]
            stride_p *= int(self.pad_shape[a])
        self.pad_index = flat
        self.pad_ncells = int(np.prod(self.pad_shape))
        # the same placement as a strided view (flat index: axis 0 fastest, i.e. Fortran order): no temporaries
        self._inner = tuple(slice(G, G + n) for G, n in zip(self.ghost, key))
        self._padded = {}
        self._pad_key = key

    def clock(self, hcs) -> WallClock:
        return WallClock(hcs, self.nu0, self.T_w)

    # --- 1. free flight -----------------------------------------------------------------------------
    def flight(self, x, v, dt: float, rng):
        """``(x_new, v_new, step)``: ``x, v`` advanced by ``dt`` (gravity, walls) into the hook's own buffers
        (reused every step; the engine only reads them, in its sort), and the step's :class:`WallStep`:
        its wall energy and impulse and the generator state before its re-emissions.  Nothing of the hook
        changes here: the engine calls :meth:`add` once the step has passed its checks, or :meth:`discard`
        (the generator back to that state) when the step is refused.

        Bit for bit :func:`free_flight` on copies: every particle flies ballistically in one vectorised pass,
        and only the particles that end it beyond a wall fly again through :func:`free_flight`'s hit loop
        (in index order: the same re-emissions, in the same order, from the same random numbers)."""
        step = WallStep(rng_state=rng.bit_generator.state)
        d, N = self.d, x.shape[1]
        if self._xbuf is None or self._xbuf.shape != (d, N):
            self._xbuf, self._vbuf = np.empty((d, N)), np.empty((3, N))
            self._out, self._tmp = np.empty(N, dtype=bool), np.empty(N, dtype=bool)
        xn, vn, out, tmp = self._xbuf, self._vbuf, self._out, self._tmp
        dt = float(dt)
        g = self.g
        out[:] = False
        for a in range(d):  # x + v dt + g dt^2 / 2, in free_flight's order of operations
            np.multiply(v[a], dt, out=xn[a])
            xn[a] += x[a]
            xn[a] += 0.5 * g[a] * dt * dt
            if self.walled[a]:
                np.less(xn[a], 0.0, out=tmp)
                out |= tmp
                np.greater(xn[a], self.lengths[a], out=tmp)
                out |= tmp
        for q in range(3):
            np.add(v[q], g[q] * dt, out=vn[q])
        hit = np.flatnonzero(out)
        if hit.size:
            xh, vh = x[:, hit], v[:, hit]
            step.energy = _fly(xh, vh, dt, self.lengths, self.sides, g, self.T_w, rng, 100, step.impulse)
            xn[:, hit] = xh
            vn[:, hit] = vh
        _wrap(xn, self.lengths, self.sides)
        return xn, vn, step

    def add(self, step: WallStep) -> None:
        """Add a step's wall energy and impulse to the cumulative counters (the step is committed)."""
        for k, e in step.energy.items():
            self.energy[k] += e
        for k, p in step.impulse.items():
            self.impulse[k] += p

    @staticmethod
    def discard(step: WallStep, rng) -> None:
        """A refused step: the generator back to its state before the step's re-emissions (nothing was added)."""
        rng.bit_generator.state = step.rng_state

    # --- 2. the Enskog stage on the padded grid -----------------------------------------------------
    def _pad(self, name, a):
        """``a`` (one value per collision cell) on the padded grid, in a buffer kept per argument: the ghost
        cells are zero from its creation and are never written (the compiled stage only reads these)."""
        a = np.asarray(a)
        out = self._padded.get(name)
        if out is None or out.dtype != a.dtype:
            out = self._padded[name] = np.zeros(self.pad_ncells, dtype=a.dtype)
        out.reshape(tuple(self.pad_shape), order="F")[self._inner] = a.reshape(self._pad_key, order="F")
        return out

    def enskog_args(self, v, x, start, count, inv_dx, shape, chi_cell, w_coll, bound, chi_nb, vmax_cell, dt, alpha,
                    parent, coll_sums, record):
        """The arguments of :func:`dsmc.kernels.enskog_stage_threaded` (after the seed, before ``subcells``) on the padded grid: the
        same particles and cells, plus empty ghost cells beyond each wall (a contact point there is rejected).
        The shifted positions and padded arrays live in buffers reused every step (rebuilt when the grid changes)."""
        self._pad_tables(shape, inv_dx)
        if self._xpad is None or self._xpad.shape != x.shape:
            self._xpad = np.empty(x.shape)
        xs = np.add(x, self.shift, out=self._xpad)
        p = self._pad
        return (v, xs, p("start", start), p("count", count), inv_dx, self.pad_shape,
                p("chi_cell", chi_cell), w_coll, p("bound", bound), p("chi_nb", chi_nb), p("vmax_cell", vmax_cell), dt,
                alpha, p("parent", parent), coll_sums, record)

    # --- 3. diagnostics, state ----------------------------------------------------------------------
    def row(self, sim) -> dict:
        """Cumulative wall columns (per unit wall area in 1D, per unit length in z in 2D)."""
        wb = self.wbox
        out = {"wall_energy_in": wb * sum(self.energy.values()),
               "collisional_loss": wb * float(sim.counters.energy_lost)}
        for k in self.keys:
            out[f"wall_energy_{k}"] = wb * self.energy[k]
        for k in self.keys:
            out[f"wall_impulse_{k}"] = wb * self.impulse[k]
        a = self.gravity_axis
        out["potential_energy"] = wb * float(-self.g[a]) * float(np.sum(sim.x[a])) if a < self.d else 0.0
        out["outside"] = int(sum(np.count_nonzero((sim.x[b] < 0) | (sim.x[b] >= self.lengths[b]))
                                 for b in range(self.d) if self.walled[b]))
        return out

    def meta(self) -> dict:
        c = self.cfg
        return {"walls": " ".join(f"{s}={getattr(c, s).value}" for s in ("x_lo", "x_hi", "y_lo", "y_hi")),
                "T_w": self.T_w, "gravity": float(c.gravity), "gravity_axis": c.gravity_axis,
                "theta_unit": "T/T_w", "enskog_at_walls": "contact points beyond a wall rejected (f = 0 outside)",
                "time_unit": "time: physical t (code units); scaled_time: s = nu_0 t, nu_0 = nu(<n>, T0)"}

    def state(self) -> dict:
        return {"energy": dict(self.energy), "impulse": dict(self.impulse)}

    def restore(self, meta) -> None:
        if meta:
            self.energy.update(meta.get("energy", {}))
            self.impulse.update(meta.get("impulse", {}))


def engine_walls(scene, grid, n_mean: float, N: int, kernel: str = "numba"):
    """The engine's wall hook for ``scene`` (``None`` without ``[walls]``); walls run on the compiled kernel."""
    if scene.walls is None:
        return None
    if kernel != "numba":
        raise ValueError(f"dsmc.kernel = {kernel!r}: a scene with [walls] runs on the compiled kernel only (valid: auto, numba)")
    return DSMCWalls(scene, grid, n_mean, N)
