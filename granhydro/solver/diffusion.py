"""The diffusive part of the finite-volume right-hand side on its own (numpy reference; ``numerics.diffusion``).

The semi-discrete balance equations of :mod:`granhydro.equations` split as ``dQ/dt = H(Q) + D(Q)``:

* ``D`` (this module): the viscous stress ``tau`` and the heat flux ``q = -lam grad T - mu grad n``,
  with the viscous work ``-tau.U`` in the energy flux::

      D_n = 0,   D_m_j = div(tau_.j),   D_E = -div(q - tau.U)

* ``H``: everything else (mass flux with its Rhie-Chow correction, convection, pressure and its work,
  added numerical dissipation, cooling ``-3/2 n zeta T``, first-order cooling ``zeta_U div U``, the
  frame terms).  It is *defined* as the full right-hand side (numpy :meth:`Model.rhs` or the compiled
  kernels of :mod:`granhydro.solver.kernels`) minus ``D``, so no flux is written twice.

``D`` is evaluated from the same face functions every path calls (:func:`granhydro.equations.
face_velocity_gradients`, :func:`~granhydro.equations.viscous_stress`,
:func:`~granhydro.equations.diffusive_energy_flux`), on the same faces, so that ``H`` contains no
diffusive flux: ``tests/test_solver_sts.py`` checks ``full - D`` against the full right-hand side
evaluated with ``eta = kappa = lam = mu = 0`` (to round-off, numpy and compiled).

The super-time-stepped diffusion step (:mod:`granhydro.solver.sts`) calls :func:`diffusive_rhs`
``s`` times per half step; it also returns the largest diffusivity ``D = max((4/3 eta + kappa)/n,
2 lam/(3 n))`` of the state (the same estimate as the explicit step rule's ``diffusion`` limit,
:meth:`granhydro.solver.model.Model.dt_limits`).
"""
from __future__ import annotations

import numpy as np

from .. import equations as eq
from ..closures import transport

__all__ = ["diffusive_rhs", "max_diffusivity"]


def max_diffusivity(n, tr) -> float:
    """``max_cells max((4/3 eta + kappa)/n, 2 lam/(3 n))``: the diffusivity of the explicit ``diffusion`` limit."""
    return float(np.max(np.maximum((4.0 / 3.0 * tr.eta + tr.kappa) / n, 2.0 * tr.lam / (3.0 * n))))


def diffusive_rhs(model, Q, tr=None, primitives=None, free_streaming: bool = False):
    """``(D(Q), D_max)``: the viscous and heat-flux tendency of ``model`` at Q, and the largest diffusivity.

    ``model`` a :class:`granhydro.solver.model.Model` (or its compiled subclass: only its box, carried
    components, closure, transport set and flags are read); ``tr`` the coefficients at Q if already
    computed, ``primitives`` ``(n, U, T)`` likewise.  The state is not validated here (the caller does).

    ``free_streaming``: the face heat flux ``q`` is replaced by ``q / (1 + (q/q_fs)^4)^(1/4)``,
    ``q_fs = min(e c)/(2 d)`` of the face's two cells (``e = 3/2 n T``, ``c`` the sound speed): no
    face carries more heat than the free-streaming flux of the thinner side, so a near-empty cell
    beside a cluster cannot gain (and a dense one cannot lose) more than its internal energy per sound
    crossing time.  Where ``|q| << q_fs`` (every resolved, smooth flow: ``|q|/q_fs ~ k l`` times the
    relative amplitude) the change is ``O((q/q_fs)^4)``; it acts at dense/void fronts, where the
    gradient length is below the void's mean free path and Navier-Stokes does not hold (the
    ``-mu grad n`` flux there grows like ``T^(3/2)/n`` of the void and heats it without bound).
    """
    n, U, T = model.primitives(Q) if primitives is None else primitives
    if tr is None:
        tr = transport(n, T, model.alpha, model.closure, model.transport)
    box = model.box
    comps = model.comps
    dQ = np.zeros_like(Q)
    d = box.dimension
    if not d:
        return dQ, 0.0
    cg = eq.cell_gradients(box, U)
    if free_streaming:
        c = eq.sound_speed(n, T, tr, model.closure)
        e_int = 1.5 * n * T
    for a in range(d):
        f = eq.Faces(box, a)
        G, div, ia = eq.face_velocity_gradients(f, box, comps, U, cg)
        eta_f = f.av(tr.eta)
        taus = eq.viscous_stress(f, box, comps, G, div, ia, eta_f, f.av(tr.kappa) if model.transfer else None)
        Uf = [f.av(u) for u in U]
        FE = eq.diffusive_energy_flux(f, T, n, tr.lam, tr.mu, taus, Uf, model.cooling)
        if free_streaming:
            q = eq.heat_flux(f, T, n, tr.lam, tr.mu, model.cooling)
            q_fs = np.minimum(e_int * c, e_int[f.P] * c[f.P]) / (2.0 * d)
            r = (q / q_fs) ** 4
            FE = FE + (q / np.sqrt(np.sqrt(1.0 + r)) - q)
        # the momentum flux of the full right-hand side is -tau (granhydro.equations.momentum_fluxes)
        for jj in range(len(comps)):
            dQ[1 + jj] += f.div(taus[jj])
        dQ[-1] -= f.div(FE)
    return dQ, max_diffusivity(n, tr)
