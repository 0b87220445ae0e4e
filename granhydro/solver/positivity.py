"""Positivity of n and of the internal energy through the cluster phase (``numerics.positivity``).

The central face fluxes (docs/numerics.md) are second order and non-dissipative: at under-resolved
fronts of the nonlinear cluster phase (a void beside a cluster, a cold supersonic stream at a
cluster edge) their over/undershoots drive ``n`` or ``T = 2/3 (E/n - U^2/2)`` through zero
(docs/accuracy.md, "Robustness").  This module keeps both positive by a local, a posteriori flux
blending on every SSP stage (a MOOD-type fallback, Clain, Diot & Loubere 2011, with the
positivity-preserving first-order flux of Perthame & Shu 1996 as the fallback flux):

1. the stage is computed as usual, ``Q* = a Q0 + b (Q + dt R(Q))``;
2. a cell is *troubled* if ``Q*`` has ``n <= eps <n>`` or ``T <= eps T_mean`` (``eps = 1e-8``), or is
   not finite;
3. on every face of a troubled cell (and, on a second try, of its neighbours, ...) the local
   Lax-Friedrichs (Rusanov) dissipation ``-1/2 a_f (Q_R - Q_L)`` of
   :func:`granhydro.solver.convection.face_dissipation` (``a_f = max(c + |U_a|)``) is added to the
   face flux, and the Navier-Stokes heat flux ``q = -lam_f dT/dx - mu_f dn/dx`` of the face is
   replaced by the flux-limited ``q / (1 + |q| / q_fs)``, ``q_fs = e c / (2 d)`` of the cell it
   leaves (``e = 3/2 n T``; free streaming: a cell cannot lose more than its internal energy in a
   sound-crossing time); the stage is recomputed from the same ``Q``; up to :data:`MAX_WIDEN` widenings;
4. if cells are still troubled, the step is split into two half steps (recursively, up to
   :data:`MAX_SPLITS` times): the CFL/diffusion limits of a first-order scheme then hold with margin;
5. at the deepest split, a cell still below its temperature floor gets half the internal energy it
   had at the stage start (at least :data:`FLOOR_T` of the mean temperature), taken from its face
   neighbours' internal energy (total energy conserved
   exactly): the last resort for cold hypersonic streams, where ``T = 2/3 (E/n - U^2/2)`` is a small
   difference of large numbers that no flux choice keeps positive (:meth:`energy_floor`).

Why the heat-flux limit: the failures at dx ~ 3-4 l are a dense cell next to a hot, dilute void,
where ``mu ~ T^(3/2) / n`` of the void makes ``-mu grad n`` drain the dense cell's internal energy
in less than one step (measured: ``d ln e / dt = -170 nu_H`` with ``dt = 0.0056``); no step split
helps, since the semi-discrete equations themselves empty the cell.  There the gradient length is
below the mean free path of the void, outside Navier-Stokes: the free-streaming limit is the
standard flux-limited-diffusion cure.

The added terms are face fluxes: mass, momentum and energy still telescope (conserved to
round-off).  A stage without a troubled cell is not touched, so smooth runs are bit-for-bit those of
the unlimited scheme (the shear and heat mode rates of tests/test_solver_positivity.py are equal
to ~1e-15, far inside the required 1e-4).  What it does not do: a cell whose ``phi`` leaves the
closure's range, or an instability of the Navier-Stokes operator at every k (alpha <= 0.2), is
physics outside the model: the run stops with the state error as before.

Two implementations of the same algorithm: :class:`PositivityLimiter` (numpy, the readable reference
below) and :class:`CompiledPositivityLimiter` (``solver/_positivity_nb.py``, used with the compiled
right-hand side): the same states to round-off and the same counters (tests/test_positivity_compiled.py),
at a cost proportional to the troubled region instead of the grid (the 3D cluster scene's late stage:
5x less CPU time to the closure's limit with the Knudsen cap, 2.5-3x at equal s without it,
docs/accuracy.md).

Counters: :attr:`PositivityLimiter.limited_cells` (troubled cells found, summed over stages),
:attr:`PositivityLimiter.splits` (half-step splits) and :attr:`PositivityLimiter.floored_cells`
(energy floors); the diagnostics CSV carries them.
"""
from __future__ import annotations

import numpy as np

from .. import equations as eq
from .convection import face_dissipation

#: Relative floors of n (against the mean density) and T (against the mean temperature) below which a cell is troubled.
EPS = 1e-8
#: Widenings of the blended region (troubled cells, then their neighbours, ...) before a step split.
MAX_WIDEN = 4
#: Recursive half-step splits of one step before the energy floor.
MAX_SPLITS = 4
#: Smallest temperature (relative to the mean) the energy floor restores.
FLOOR_T = 1e-3


class PositivityLimiter:
    """The a posteriori fallback of one simulation (see the module docstring)."""

    def __init__(self, model, n_mean: float):
        self.model = model
        self.n_floor = EPS * float(n_mean)
        self.limited_cells = 0
        self.splits = 0
        self.floored_cells = 0
        #: False inside the hyperbolic part of a super-time-stepped step (the heat flux is in the diffusive part)
        self.limit_heat_flux = True
        box = model.box
        self._axes = [(a, model.comps.index(a)) for a in range(box.dimension) if a in model.comps]

    # --- detection ---------------------------------------------------------------------------
    def troubled(self, Q) -> np.ndarray:
        """Boolean per cell: n or T below its floor, or not finite."""
        n = Q[0]
        m = Q[1:-1]
        with np.errstate(all="ignore"):
            e_int = Q[-1] - 0.5 * np.sum(m * m, axis=0) / n  # 3/2 n T
            ok_n = np.isfinite(n) & (n > self.n_floor)
            good = ok_n & np.isfinite(e_int)
            T_mean = (2.0 / 3.0) * float(np.sum(np.where(good, e_int, 0.0)) / max(np.sum(np.where(good, n, 0.0)), 1e-300))
            T = (2.0 / 3.0) * e_int / n
            ok = ok_n & np.isfinite(T) & (T > EPS * T_mean)
            if m.size:
                ok &= np.all(np.isfinite(m), axis=0)
        return ~ok

    def _widen(self, mask):
        box = self.model.box
        out = mask.copy()
        for a in range(box.dimension):
            out |= mask[box.plus[a]] | mask[box.minus[a]]
        return out

    # --- the fallback flux ------------------------------------------------------------------
    def correction(self, Q, cells) -> np.ndarray:
        """``-div`` of the Rusanov dissipation on every face of ``cells`` (bool per cell), at the stage input Q."""
        model, box = self.model, self.model.box
        n, U, T = model.primitives(Q)
        tr = model.coefficients(n, T)  # the coefficients Model.rhs uses (Knudsen-capped if on)
        c = model.sound_speed(n, T, tr)
        dQ = np.zeros_like(Q)
        e_int = 1.5 * n * T
        d = box.dimension
        for a in range(d):
            P, M, h = box.plus[a], box.minus[a], box.dx[a]
            face = cells | cells[P]  # the +a face of cell i touches i and i+1
            if a in model.comps:
                ia = model.comps.index(a)
                D = face_dissipation(Q, c + np.abs(U[ia]), P, M, "upwind")
                D = np.where(face[None, :], D, 0.0)
                dQ -= (D - D[:, M]) / h
            if not self.limit_heat_flux:
                continue
            # the Navier-Stokes heat flux of the face (the one Model.rhs uses), limited to free streaming
            q = eq.heat_flux(eq.Faces(box, a), T, n, tr.lam, tr.mu, model.cooling)
            src = q >= 0.0  # the flux leaves cell i (else cell i+1)
            q_fs = np.where(src, e_int * c, e_int[P] * c[P]) / (2.0 * d)
            dF = np.where(face, q / (1.0 + np.abs(q) / q_fs) - q, 0.0)
            dQ[-1] -= (dF - dF[M]) / h
        return dQ

    # --- one stage -----------------------------------------------------------------------------
    def _stage_troubled(self, Qs):
        """The troubled cells of the stage ``Qs`` (counted in ``limited_cells``), or None if it has none (the
        compiled model's scan of the stage first, when it has one: no numpy pass)."""
        quick = getattr(self.model, "untroubled", None)
        if quick is not None and quick(Qs, self.n_floor, EPS):
            return None
        bad = self.troubled(Qs)
        if not bad.any():
            return None
        self.limited_cells += int(bad.sum())
        return bad

    def stage(self, combine, Q0, Q, dQ, a, b, dt, Qs):
        """``(stage, ok)``: ``Qs`` (computed from ``dQ = R(Q)``) or its limited version; ok False: split the step."""
        bad = self._stage_troubled(Qs)
        if bad is None:
            return Qs, True
        cells = bad
        for _ in range(MAX_WIDEN):
            fix = self.correction(Q, cells)
            Qs = combine(Q0, Q, dQ + fix, a, b, dt)
            bad = self.troubled(Qs)
            if not bad.any():
                return Qs, True
            cells = self._widen(cells | bad)
        return Qs, False

    # --- the last resort: a conservative internal-energy floor ------------------------------
    def energy_floor(self, Q, Qs):
        """Cells of ``Qs`` with ``T`` below its floor get half the internal energy they had in ``Q``
        (the stage input), taken from the internal energy of their face neighbours in proportion to it
        (total energy conserved exactly; mass and momentum untouched).  Cells with ``n`` below its floor,
        or neighbours without enough internal energy, are left alone (the state error follows)."""
        bad = self.troubled(Qs)
        if not bad.any():
            return Qs
        box = self.model.box
        n = Qs[0]
        with np.errstate(all="ignore"):
            ke = 0.5 * np.sum(Qs[1:-1] ** 2, axis=0) / n
            e = Qs[-1] - ke
            ke0 = 0.5 * np.sum(Q[1:-1] ** 2, axis=0) / Q[0]
            e0 = Q[-1] - ke0
        fixable = bad & np.isfinite(e) & (n > self.n_floor) & np.all(np.isfinite(Qs), axis=0)
        good = ~bad & np.isfinite(e)
        T_mean = (2.0 / 3.0) * float(np.sum(e[good]) / max(np.sum(n[good]), 1e-300))
        # half the input T at the new density, and at least FLOOR_T of the mean T
        target = np.maximum(0.5 * e0 * n / Q[0], 1.5 * n * FLOOR_T * T_mean)
        need = np.where(fixable, target - e, 0.0)
        need = np.maximum(need, 0.0)
        donors = [box.plus[a] for a in range(box.dimension)] + [box.minus[a] for a in range(box.dimension)]
        avail = np.where(bad, 0.0, np.maximum(e, 0.0))
        pool = sum(avail[j] for j in donors)
        ok = fixable & (0.5 * pool >= need)
        if not ok.any():
            return Qs
        E = Qs[-1].copy()
        frac = np.where(ok, need / np.where(pool > 0, pool, 1.0), 0.0)
        for j in donors:
            take = frac * avail[j]  # from donor j (a neighbour of cell i), at most half its internal energy in total
            np.subtract.at(E, j, take)
            E += take
        self.floored_cells += int(ok.sum())
        out = Qs.copy()
        out[-1] = E
        return out


class CompiledPositivityLimiter(PositivityLimiter):
    """:class:`PositivityLimiter` with its passes compiled (``solver/_positivity_nb.py``): the same states to
    round-off (tests/test_positivity_compiled.py), at a cost proportional to the troubled region.

    The numpy reference evaluates the fallback flux on the whole grid (the coefficients of every cell, then
    masks) for each widening; here the cell fields of the stage input are gathered on the cells the
    blended faces touch (the widened mask) and evaluated there with the model's own coefficient functions,
    the fallback is summed on those faces only, and the stage is recomputed on those cells only
    (:meth:`stage`).  Used with the compiled right-hand side (``numerics.kernel = "numba"``, the default
    where numba is installed): measured on the 3D cluster scene's late stage, the numpy limiter took
    75-85 % of the wall time (docs/accuracy.md, "The late stage").
    """

    def __init__(self, model, n_mean: float):
        super().__init__(model, n_mean)
        from . import _positivity_nb

        self._nb = _positivity_nb
        box = model.box
        N, d = box.ncells, box.dimension
        self._plus = np.ascontiguousarray(np.array(box.plus, dtype=np.int64).reshape(d, N))
        self._minus = np.ascontiguousarray(np.array(box.minus, dtype=np.int64).reshape(d, N))
        self._dx = np.array(box.dx, dtype=float)
        self._axis_comp = np.array([model.comps.index(a) if a in model.comps else -1 for a in range(d)], dtype=np.int64)
        self._nc = len(model.comps)
        self._loc = np.zeros(N, dtype=np.int64)  # cell -> its index in the gathered cells (read only there)
        self._sums = np.zeros(2)  # sum e, sum n over the good cells of the last troubled() state

    def troubled(self, Q) -> np.ndarray:
        bad = np.empty(Q.shape[1], dtype=np.uint8)
        self._nb.troubled(np.ascontiguousarray(Q, dtype=float), self._nc, self.n_floor, EPS, bad, self._sums)
        return bad.view(bool)

    def _widen(self, mask):
        out = np.empty(mask.shape[0], dtype=np.uint8)
        self._nb.widen(np.ascontiguousarray(mask).view(np.uint8), self._plus, self._minus, out)
        return out.view(bool)

    def _sparse_correction(self, Q, cells):
        """``(sub, fix)``: the cells the fallback flux on the faces of ``cells`` touches, and its ``-div`` there."""
        model = self.model
        sub = np.flatnonzero(self._widen(cells))
        self._loc[sub] = np.arange(sub.size)
        n, U, T = model.primitives(Q[:, sub])
        tr = model.coefficients(n, T)  # the coefficients Model.rhs uses (Knudsen-capped if on), at the gathered cells
        c = model.sound_speed(n, T, tr)
        mu = tr.mu if tr.mu is not None else np.zeros_like(n)
        fix = np.empty((Q.shape[0], sub.size))
        self._nb.correction(Q, np.ascontiguousarray(cells).view(np.uint8), sub, self._loc, self._plus, self._dx, self._axis_comp,
                            np.ascontiguousarray(n), np.ascontiguousarray(T), np.ascontiguousarray(U).reshape(self._nc, -1),
                            np.ascontiguousarray(c), np.ascontiguousarray(tr.lam, dtype=float) * np.ones_like(n),
                            np.ascontiguousarray(mu, dtype=float) * np.ones_like(n), bool(model.cooling), bool(self.limit_heat_flux), fix)
        return sub, fix

    def correction(self, Q, cells) -> np.ndarray:
        Q = np.ascontiguousarray(Q, dtype=float)
        sub, fix = self._sparse_correction(Q, cells)
        dQ = np.zeros_like(Q)
        dQ[:, sub] = fix
        return dQ

    def stage(self, combine, Q0, Q, dQ, a, b, dt, Qs):
        """As :meth:`PositivityLimiter.stage`, with the limited stage recomputed on the blended cells only
        (``combine`` is the SSP stage ``a Q0 + b (Q + dt dQ)``, so every other cell keeps its value in ``Qs``)."""
        bad = self._stage_troubled(Qs)
        if bad is None:
            return Qs, True
        Q0, Q, dQ = (np.ascontiguousarray(x, dtype=float) for x in (Q0, Q, dQ))
        base = np.ascontiguousarray(Qs, dtype=float)
        out = np.empty_like(base)
        cells = bad
        sums = self._sums.copy()  # of base
        newbad = np.empty(base.shape[1], dtype=np.uint8)
        for _ in range(MAX_WIDEN):
            sub, fix = self._sparse_correction(Q, cells)
            self._nb.patch(base, Q0, Q, dQ, fix, sub, float(a), float(b), float(dt), out)
            # sub holds every troubled cell of base (it widens them): only its cells changed, only they are tested
            if not self._nb.retest(out, base, sub, self._nc, self.n_floor, EPS, sums, newbad):
                return out, True
            cells = self._widen(cells | newbad.view(bool))
        return out, False

    def energy_floor(self, Q, Qs):
        Qs = np.ascontiguousarray(Qs, dtype=float)
        bad = self.troubled(Qs)
        if not bad.any():
            return Qs
        out = np.empty_like(Qs)
        got = self._nb.energy_floor(np.ascontiguousarray(Q, dtype=float), Qs, bad.view(np.uint8), self._plus, self._minus,
                                    self.n_floor, FLOOR_T, out)
        if not got:
            return Qs
        self.floored_cells += int(got)
        return out


def limiter_for(model, n_mean: float, compiled: bool) -> PositivityLimiter:
    """The run's limiter: the compiled one (``compiled``: with the compiled right-hand side), else the numpy reference."""
    return (CompiledPositivityLimiter if compiled else PositivityLimiter)(model, n_mean)
