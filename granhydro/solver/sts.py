"""Super-time-stepped diffusion (``numerics.diffusion = "sts"``): RKL2 for the viscous and heat fluxes.

Why: in the late cluster stage the explicit step collapses in the hot, dilute voids.  The diffusion
limit ``dt <= fourier / (2 D sum 1/dx^2)`` with ``D ~ eta/n, lam/n ~ sqrt(T)/n`` falls 60-100x below
the CFL and collision limits (docs/accuracy.md, "The late stage": 2D dx = 2 l, s = 177-181, ~1100 of
3600 cells have a diffusion limit below the CFL one; the worst, n = 0.003-0.008 <n>, sets dt* ~ 1e-3
against a CFL dt* of 0.09 and a collision dt* of 0.06).

The step (Strang splitting of ``dQ/dt = H(Q) + D(Q)``, :mod:`granhydro.solver.diffusion`)::

    Q -> D for dt/2 (RKL2, s stages) -> H for dt (the SSP Runge-Kutta scheme, its positivity
      machinery) -> D for dt/2 (RKL2)

``dt`` is set by the CFL, collision and ``dt_max`` limits only (the ``diffusion`` limit is not a
step limit any more; the ``sts`` limit caps dt so that a half step needs at most
``numerics.sts_max_stages`` stages).  Second order in time (Strang; RKL2 is second order), which
``tests/test_solver_sts.py`` fits.

**RKL2** (Meyer, Balsara & Aslam 2012, MNRAS 422, 2102; 2014, J. Comput. Phys. 257, 594): the
s-stage Runge-Kutta-Legendre scheme, whose stability polynomial is a shifted Legendre combination
with a stable real interval that grows as s^2: a step ``tau <= dt_FE (s^2 + s - 2)/4`` with
``dt_FE`` the forward-Euler limit of D, here ``fourier / (2 D_max sum 1/dx^2)`` (the explicit rule's
``diffusion`` limit, so ``numerics.fourier`` keeps its meaning: the safety factor of one stage).
With ``s`` stages a half step costs ``s`` evaluations of D, against ``tau / dt_FE ~ s^2/4`` explicit
steps of three full right-hand sides each.

Why RKL2 (and not RKC or an implicit solve): it is explicit (the same face functions, no linear
solver, no Jacobian of the nonlinear, anisotropic coupled viscous/heat operator with its
temperature-dependent coefficients, so it runs unchanged in 1D-3D and has a compiled twin), it is
second order with a stability interval ~s^2/2 whose polynomial is bounded by 1 on the whole interval
without a damping parameter to tune (RKC's interval is ~0.65 s^2 but it needs one).  It is not
positivity preserving: the safeguards below catch that.  The implicit alternative, FiPy's IMEX path
(``time_scheme = "fipy_imex"``), exists and is 2-3 orders of magnitude slower per cell-step
(docs/numerics.md).

**Safeguards.** D changes no density.  In D the face heat flux carries a free-streaming bound
(:func:`granhydro.solver.diffusion.diffusive_rhs` with ``free_streaming``; ``O((q/q_fs)^4)`` in
resolved flows).  A sweep is redone as two half sweeps (recursively, :data:`MAX_SPLITS` deep) when a
stage has ``T <= 0`` or a non-finite velocity, when it would need more than ``sts_max_stages``
stages, or when a stage's largest diffusivity exceeds :data:`DMAX_GROWTH` times the first stage's (a
void heating within the sweep, outside the chosen stages' stable interval).  The H part goes through
:class:`granhydro.solver.positivity.PositivityLimiter` exactly as the explicit step (troubled-cell
Rusanov fallback, half-step splits, energy floor); in H its correction adds only the Rusanov
dissipation (the heat flux is in D).  A whole split step that ends in an invalid state is retaken as
two half steps (:data:`MAX_STEP_SPLITS` deep); then the model's ``StateError`` stops the run cleanly
(error checkpoint of the last good state, ``error.txt``).

Where it pays: smooth, diffusion-limited runs (fine cells), at the explicit accuracy.  In the late
cluster stage it does not yet (docs/accuracy.md, "The late stage"): the split lets near-empty voids
empty further in the inviscid H step, and the D evaluations cost as much as the explicit steps saved.

Counters: :attr:`SuperTimeStepper.stages` (D evaluations), :attr:`SuperTimeStepper.splits` (D
sweep splits), in the diagnostics CSV as ``sts_stages`` and ``sts_splits``;
:attr:`~SuperTimeStepper.step_splits` (whole-step retakes), :attr:`~SuperTimeStepper.regrown`
(sweeps split for diffusivity growth), :attr:`~SuperTimeStepper.bad_stages` (sweeps split for T <= 0).
"""
from __future__ import annotations

import math

import numpy as np

from .diffusion import diffusive_rhs

#: Recursive halvings of a whole split step that ended in an invalid state.
MAX_STEP_SPLITS = 6
#: A sweep is redone as two half steps when a stage's largest diffusivity exceeds this multiple of the
#: first stage's (the stage count was chosen for the first; ``numerics.fourier`` <= 1 leaves the margin).
DMAX_GROWTH = 1.5
#: Recursive halvings of one diffusive half step whose stages drive T non-positive.
MAX_SPLITS = 6


def rkl2_coefficients(s: int):
    """Per stage j = 1..s: ``(mu, nu, mu_tilde, gamma_tilde)`` of RKL2 (Meyer, Balsara & Aslam 2014, eq. 16-17).

    ``Y_j = mu_j Y_{j-1} + nu_j Y_{j-2} + (1 - mu_j - nu_j) Y_0 + mu~_j tau D(Y_{j-1}) + gamma~_j tau D(Y_0)``
    (stage 1: ``Y_1 = Y_0 + mu~_1 tau D(Y_0)``).
    """
    if s < 2:
        raise ValueError(f"RKL2 needs s >= 2 stages, got {s}")
    b = [1.0 / 3.0] * 3 + [(j * j + j - 2.0) / (2.0 * j * (j + 1.0)) for j in range(3, s + 1)]
    w1 = 4.0 / (s * s + s - 2.0)
    out = [(1.0, 0.0, b[1] * w1, 0.0)]
    for j in range(2, s + 1):
        mu = (2.0 * j - 1.0) / j * b[j] / b[j - 1]
        nu = -(j - 1.0) / j * b[j] / b[j - 2]
        mt = mu * w1
        gt = -(1.0 - b[j - 1]) * mt
        out.append((mu, nu, mt, gt))
    return out


def rkl2_stages_for(ratio: float) -> int:
    """The fewest RKL2 stages for a step ``ratio`` times the forward-Euler limit: ``(s^2 + s - 2)/4 >= ratio``."""
    if not ratio > 0:
        return 2
    s = int(math.ceil(0.5 * (-1.0 + math.sqrt(9.0 + 16.0 * ratio)) - 1e-12))
    return max(s, 2)


def rkl2_ratio(s: int) -> float:
    """The largest step of s RKL2 stages, in units of the forward-Euler limit: ``(s^2 + s - 2)/4``."""
    return (s * s + s - 2.0) / 4.0


def check_scene(sim) -> None:
    """Refuse (``SceneError``, before any work) a scene the split step does not apply to (the scene
    refuses walls, drives, the kinetic level and 0D already; this catches a subclass built directly)."""
    from ..scene import SceneError
    from .simulation import Simulation

    if type(sim) is not Simulation or not sim.box.dimension:
        raise SceneError(f"numerics.diffusion = 'sts' is for periodic freely cooling scenes of dimension >= 1, not a "
                         f"{type(sim).__name__} of dimension {sim.box.dimension}; valid here: 'explicit'")


class SuperTimeStepper:
    """The split step of one :class:`granhydro.solver.Simulation` (see the module docstring)."""

    def __init__(self, sim):
        self.sim = sim
        nm = sim.scene.numerics
        self.fourier = float(nm.fourier)
        self.max_stages = int(nm.sts_max_stages)
        self.stages = 0
        self.splits = 0
        self.bad_stages = 0
        self.regrown = 0
        self.step_splits = 0
        self.last_stages = 0
        box = sim.box
        self._inv = sum(1.0 / h**2 for h in box.dx)
        self._coef = {}
        # the compiled D (granhydro/solver/_diffusion_nb.py) on the compiled path with the default transport set
        self._compiled = None
        from ..transport import get_transport

        if sim.kernel == "numba" and sim.model.transport is get_transport(None):
            from ._diffusion_nb import CompiledDiffusion

            self._compiled = CompiledDiffusion(sim.model)

    def diffusive_rhs(self, Q, primitives=None, free_streaming=False):
        """``(D(Q), D_max)``: compiled where available, else the numpy reference (:mod:`granhydro.solver.diffusion`)."""
        if self._compiled is not None:
            return self._compiled(Q, free_streaming)
        return diffusive_rhs(self.sim.model, Q, primitives=primitives, free_streaming=free_streaming)

    # --- the step limits ----------------------------------------------------------------------
    def limits(self, lim: dict) -> dict:
        """The explicit ``diffusion`` limit is replaced by ``sts``: a half step of at most ``sts_max_stages`` stages."""
        lim = dict(lim)
        dif = lim.pop("diffusion", None)
        if dif is not None:
            lim["sts"] = 2.0 * dif * rkl2_ratio(self.max_stages)
        return lim

    # --- D: the RKL2 sweep --------------------------------------------------------------------------
    def _D(self, Q, prim):
        self.stages += 1
        return self.diffusive_rhs(Q, prim, free_streaming=True)

    def diffusion(self, Q0, tau: float, depth: int = 0):
        """``Q0`` advanced by ``tau`` under D alone (RKL2), or None if T cannot be kept positive.

        A sweep with a stage whose T is not positive (or that needs more than ``sts_max_stages``
        stages, or whose diffusivity grows past :data:`DMAX_GROWTH`) is redone as two half steps,
        recursively up to :data:`MAX_SPLITS` deep.
        """
        Y, bad = self._sweep(Q0, tau)
        if bad is None:
            return Y
        if bad is not True:
            self.bad_stages += 1
        if depth >= MAX_SPLITS:
            return None
        self.splits += 1
        Qh = self.diffusion(Q0, 0.5 * tau, depth + 1)
        if Qh is None:
            return None
        return self.diffusion(Qh, 0.5 * tau, depth + 1)

    def _sweep(self, Q0, tau):
        """One RKL2 sweep: ``(Y, None)``, or ``(None, bad cells)`` where a stage's T is not positive
        (``(None, True)``: the step needs more than ``sts_max_stages`` stages, or the diffusivity grew
        past :data:`DMAX_GROWTH` within the sweep)."""
        prim, bad = self._bad(Q0)
        if bad is not None:
            return None, bad
        L0, Dmax = self._D(Q0, prim)
        if Dmax <= 0.0:
            return Q0, None
        dt_fe = self.fourier / (2.0 * Dmax * self._inv)
        s = rkl2_stages_for(tau / dt_fe)
        if s > self.max_stages:
            return None, True
        coef = self._coef.get(s)
        if coef is None:
            coef = self._coef[s] = rkl2_coefficients(s)
        self.last_stages = max(self.last_stages, s)
        Ym2, Ym1 = Q0, Q0 + (coef[0][2] * tau) * L0
        for j in range(2, s + 1):
            prim, bad = self._bad(Ym1)
            if bad is not None:
                return None, bad
            mu, nu, mt, gt = coef[j - 1]
            L, Dj = self._D(Ym1, prim)
            if Dj > DMAX_GROWTH * Dmax:  # a void heating within the sweep: outside the stages' stable interval
                self.regrown += 1
                return None, True
            Y = mu * Ym1 + nu * Ym2 + (1.0 - mu - nu) * Q0 + (mt * tau) * L + (gt * tau) * L0
            Ym2, Ym1 = Ym1, Y
        _, bad = self._bad(Ym1)
        if bad is not None:
            return None, bad
        Ym1[0] = Q0[0]  # D changes no density (exactly, not to round-off)
        return Ym1, None

    def _bad(self, Q):
        """``(primitives, None)`` if every cell has a finite U and a positive finite T, else ``(None, bad cells)``."""
        n, U, T = self.sim.model.primitives(Q)
        with np.errstate(all="ignore"):
            ok = np.isfinite(T) & (T > 0.0)
            if U.size:
                ok &= np.all(np.isfinite(U), axis=0)
        if ok.all():
            return (n, U, T), None
        self._failed = Q
        return None, ~ok

    def _diffuse_or_raise(self, Q0, tau):
        self._failed = None
        Q = self.diffusion(Q0, tau)
        if Q is None:
            if self._failed is not None:
                # T non-positive at every split: the model's StateError (field, cell, value of the failing stage)
                self.sim.model.check(self._failed)
            # the diffusivity outgrew every split (a near-empty void heating): an unphysical state, a clean stop
            n = Q0[0]
            i = int(np.argmin(n))
            raise FloatingPointError(
                f"super-time-stepped diffusion: the diffusivity grows without bound within a sweep even at "
                f"tau = {tau / 2**MAX_SPLITS:.3g} (a near-empty void, n = {n[i] / self.sim.n_mean:.3g} <n> in cell {i}): "
                "outside Navier-Stokes; numerics.diffusion = 'explicit' resolves it with small steps")
        return Q

    # --- H: the full right-hand side minus D ----------------------------------------------------
    def hyperbolic_rhs(self, Q):
        """``(H(Q), collision rate)``: the full right-hand side (numpy or compiled, validated) minus D."""
        model = self.sim.model
        dQ, rate = model.rhs(Q)
        L, _ = self.diffusive_rhs(Q)
        return dQ - L, rate

    # --- the split step --------------------------------------------------------------------------
    def step(self, Q0, dt: float, depth: int = 0):
        """One Strang step ``D(dt/2) H(dt) D(dt/2)``: ``(Q, collisions per particle)``.

        A step that ends in an invalid state (H's positivity fallback could not repair a stage: a cold
        hypersonic stream emptying a void cell at the CFL step) is retaken as two half steps, up to
        :data:`MAX_STEP_SPLITS` deep; then the model's ``StateError`` stops the run (error checkpoint).
        """
        from .model import StateError

        try:
            return self._split_step(Q0, dt)
        except (StateError, FloatingPointError):
            if depth >= MAX_STEP_SPLITS:
                raise
        self.step_splits += 1
        Qh, c1 = self.step(Q0, 0.5 * dt, depth + 1)
        Q, c2 = self.step(Qh, 0.5 * dt, depth + 1)
        return Q, c1 + c2

    def _split_step(self, Q0, dt):
        sim = self.sim
        self.last_stages = 0
        Q = self._diffuse_or_raise(Q0, 0.5 * dt)
        lim = sim.limiter
        if lim is not None:
            lim.limit_heat_flux = False  # the heat flux is in D: H's fallback adds only the Rusanov dissipation
        try:
            Q, cstage = sim._ssp_step(Q, dt, None, rhs=self.hyperbolic_rhs)
        finally:
            if lim is not None:
                lim.limit_heat_flux = True
        getattr(sim.model, "validate", sim.model.check)(Q)
        Q = self._diffuse_or_raise(Q, 0.5 * dt)
        return Q, cstage
