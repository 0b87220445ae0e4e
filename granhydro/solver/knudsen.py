"""The Knudsen (free-streaming) cap on the diffusivities (``numerics.knudsen_cap``; docs/cases.md, docs/numerics.md).

Navier-Stokes transport assumes the mean free path ``l`` is short against the gradients the grid
resolves.  In the voids of the cluster phase ``l`` reaches 100 dx and more; there the viscous and heat
fluxes of the NS closure exceed free streaming and their explicit limit ``dt ~ dx^2 / (2 d D)`` stalls
the run.  The cap bounds each diffusivity by ``D_max = C dx_min v_T`` (``C = numerics.knudsen_cap``,
``v_T = sqrt(T / m)`` the thermal speed per component, ``m = 1``)::

    D_eff = D / (1 + (D / D_max)^4)^(1/4)

smooth, ``D_eff = D (1 - (D/D_max)^4 / 4 + ...)`` where ``D << D_max`` (``l << C dx``), ``D_eff -> D_max``
where ``D >> D_max``.  Two diffusivities set the factors: the stress ``tau`` (eta and kappa) takes the
factor of the kinematic viscosity ``eta / rho``; the heat flux ``q = -lam grad T - mu grad n`` (lam and
mu) that of the thermal diffusivity ``lam / (n c_v)``, ``c_v = 3/2``.  Each flux is scaled as a whole,
so the ratios within it (bulk to shear, ``mu`` to ``lam``) are kept.  These are the two diffusivities
of the explicit diffusive step limit, which is taken from the capped coefficients.

:func:`knudsen_cap` is the one place the cap is written: the numpy model (granhydro.solver.model), the
compiled kernels (granhydro.solver._kernels_nb, inlined) and the step limits all call it.  It is
elementwise (numpy arrays or scalars) and branch-free: with ``length = inf`` (off) the factors are exactly 1,
so the coefficients come back bit for bit (for n, T > 0).  A branch on ``length`` inside the compiled cell
loops kept LLVM from vectorising them (measured: the compiled step 1.4x slower at 128^2 and 2x at 64^3 on one
thread with the cap off); with the cap off the numpy model skips the call and the cached compiled kernels
are bound to the identity (`_kernels_nb.no_cap`).
"""
from __future__ import annotations

import math

import numpy as np


def knudsen_cap(n, T, eta, kappa, lam, mu, length):
    """``(eta, kappa, lam, mu)`` capped at the free-streaming diffusivity ``length * sqrt(T)``.

    ``length = C dx_min`` (sigma), ``inf``: off.  Elementwise (arrays or scalars, numpy or numba)."""
    inv = 1.0 / (n * (length * np.sqrt(T)))  # 1 / (n D_max); length = inf: 0, factors exactly 1 (n, T > 0)
    r = eta * inv  # (eta / rho) / D_max
    r2 = r * r
    f_tau = 1.0 / np.sqrt(np.sqrt(1.0 + r2 * r2))
    r = (2.0 / 3.0) * lam * inv  # (lam / (n c_v)) / D_max
    r2 = r * r
    f_q = 1.0 / np.sqrt(np.sqrt(1.0 + r2 * r2))
    return eta * f_tau, kappa * f_tau, lam * f_q, mu * f_q


def capped_transport_set(ts, length: float):
    """The transport set ``ts`` with its coefficients capped at ``length`` (for the linear theory at the mean
    state: the linearised capped fluxes carry the cap's factor at the mean state only, its derivatives
    multiplying a gradient are second order).  ``length = inf``: ``ts`` itself."""
    if not length < math.inf:
        return ts
    import dataclasses

    def arith(n, T, alpha, chi, g, transfer):
        p, zeta, nu, eta, kappa, lam, mu = ts.arith(n, T, alpha, chi, g, transfer)
        return (p, zeta, nu, *knudsen_cap(n, T, eta, kappa, lam, mu, length))
    return dataclasses.replace(ts, arith=arith)


def knudsen_length(cap: float, dx) -> float:
    """``C dx_min`` (sigma), or ``inf`` for ``cap = 0`` (off)."""
    return float(cap) * float(min(dx)) if cap and cap > 0.0 and len(dx) else math.inf


#: The ``numerics.knudsen_cap`` that leaves the linear regime alone: the smallest power of two that moves the heat- and shear-mode
#: rates of the cluster-forming box modes (m = 1..4) by < 1e-4 (relative, or in units of zeta*/2 where a rate
#: crosses 0) at the shipped cluster resolutions: cases/cluster_2d.toml, 128^2 at dx = 1.26 l, needs 16;
#: cases/cluster_3d.toml, 40^3 at dx = 2.5 l, passes at 8 (tests/test_knudsen_cap.py).  At the mean state the
#: thermal diffusivity is ``lam/(n c_v) ~ 2 l v_T``, so a cap ``C dx v_T`` leaves the bulk alone only for
#: ``C dx >> 2 l`` (about ``C dx >= 20 l``): C = 2 moves the 3D heat mode by 0.8 % (2D 128^2: 4 %).
LINEAR_SAFE = 16.0
