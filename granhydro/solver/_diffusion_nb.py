"""Compiled (numba) diffusive right-hand side: :func:`granhydro.solver.diffusion.diffusive_rhs` as cell loops.

The same faces, the same formulas in the same order as the numpy reference (which is built from the
face functions of :mod:`granhydro.equations`): face velocity gradients (normal compact, tangential
the average of the cells' central gradients), ``tau``, ``q = -lam_f dT/dx - mu_f dn/dx`` with the
optional free-streaming bound, ``-tau.U``, and the finite-volume differences; equal to the numpy
reference to round-off (``tests/test_solver_sts.py``).  Generic in the dimension and the carried
components (neighbour tables), threaded over cells.  The coefficients are ``numba.njit`` of the
default transport set's ``arith`` (the function ``closures.transport`` calls); another set uses the
numpy reference.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..transport import get_transport

arith = njit(cache=True, error_model="numpy", inline="always")(get_transport().arith)


@njit(cache=True, error_model="numpy", parallel=True)
def diffusive(Q, chi, g, plus, minus, dx, comps, alpha, transfer, cooling, free_streaming, W, U, CG, F, dQ):
    """``dQ`` = D(Q) (in place); returns the largest diffusivity ``max((4/3 eta + kappa)/n, 2 lam/(3 n))``.

    ``W`` (8, N) work rows: n, T, eta, kappa, lam, mu, c e (free streaming), D; ``U`` (nc, N); ``CG``
    (d nc, N); ``F`` (d (nc + 1), N) face fluxes.
    """
    nvar, N = Q.shape
    nc = comps.shape[0]
    d = dx.shape[0]
    for c in prange(N):
        n = Q[0, c]
        kin = 0.0
        for jj in range(nc):
            u = Q[1 + jj, c] / n
            U[jj, c] = u
            kin += u * u
        T = (2.0 / 3.0) * (Q[nvar - 1, c] / n - 0.5 * kin)
        p, zeta, nu, eta, kappa, lam, mu = arith(n, T, alpha, chi[c], g[c], transfer)
        W[0, c] = n
        W[1, c] = T
        W[2, c] = eta
        W[3, c] = kappa
        W[4, c] = lam
        W[5, c] = mu
        W[7, c] = max((4.0 / 3.0 * eta + kappa) / n, 2.0 * lam / (3.0 * n))
        if free_streaming:
            z = p / (n * T) - 1.0
            gg = g[c] * transfer
            p_n = T * (1.0 + z * (2.0 + gg))
            p_T = n * (1.0 + z)
            cs = math.sqrt(p_n + (2.0 * T / (3.0 * n * n)) * p_T * p_T)
            W[6, c] = 1.5 * n * T * cs
    for c in prange(N):
        for b in range(d):
            for jj in range(nc):
                CG[b * nc + jj, c] = (U[jj, plus[b, c]] - U[jj, minus[b, c]]) / (2.0 * dx[b])
    nf = nc + 1
    for c in prange(N):
        for a in range(d):
            P = plus[a, c]
            h = dx[a]
            ia = -1
            for jj in range(nc):
                if comps[jj] == a:
                    ia = jj
            eta_f = 0.5 * (W[2, c] + W[2, P])
            if transfer != 0.0:
                bulk = 0.5 * (W[3, c] + W[3, P]) - (2.0 / 3.0) * eta_f
            else:
                bulk = -(2.0 / 3.0) * eta_f
            div = 0.0
            for jj in range(nc):
                j = comps[jj]
                if j < d:
                    if j == a:
                        div = div + (U[jj, P] - U[jj, c]) / h
                    else:
                        div = div + 0.5 * (CG[j * nc + jj, c] + CG[j * nc + jj, P])
            tau_U = 0.0
            for jj in range(nc):
                j = comps[jj]
                tau = (U[jj, P] - U[jj, c]) / h  # G[a, jj]
                if j < d and ia >= 0:
                    if j == a:
                        tau = tau + (U[ia, P] - U[ia, c]) / h
                    else:
                        tau = tau + 0.5 * (CG[j * nc + ia, c] + CG[j * nc + ia, P])
                tau = eta_f * tau
                if j == a:
                    tau = tau + bulk * div
                F[a * nf + jj, c] = tau
                tau_U = tau_U + tau * (0.5 * (U[jj, c] + U[jj, P]))
            q = -(0.5 * (W[4, c] + W[4, P])) * ((W[1, P] - W[1, c]) / h)
            if cooling:
                q = q - (0.5 * (W[5, c] + W[5, P])) * ((W[0, P] - W[0, c]) / h)
            FE = q - tau_U
            if free_streaming:
                q_fs = min(W[6, c], W[6, P]) / (2.0 * d)
                r = (q / q_fs) ** 4
                FE = FE + (q / math.sqrt(math.sqrt(1.0 + r)) - q)
            F[a * nf + nc, c] = FE
    for c in prange(N):
        dQ[0, c] = 0.0
        for k in range(nvar - 1):
            dQ[1 + k, c] = 0.0
        for a in range(d):
            M = minus[a, c]
            h = dx[a]
            for jj in range(nc):
                dQ[1 + jj, c] += (F[a * nf + jj, c] - F[a * nf + jj, M]) / h
            dQ[nvar - 1, c] -= (F[a * nf + nc, c] - F[a * nf + nc, M]) / h
    Dmax = 0.0
    for c in range(N):
        if W[7, c] > Dmax or W[7, c] != W[7, c]:
            Dmax = W[7, c]
    return Dmax


class CompiledDiffusion:
    """The compiled D of one model (work arrays preallocated): ``(dQ, D_max) = self(Q, free_streaming)``."""

    def __init__(self, model):
        box = model.box
        N, d = box.ncells, box.dimension
        self.model = model
        self.plus = np.ascontiguousarray(np.array(box.plus, dtype=np.int64).reshape(d, N))
        self.minus = np.ascontiguousarray(np.array(box.minus, dtype=np.int64).reshape(d, N))
        self.dx = np.array(box.dx, dtype=float)
        self.comps = np.array(model.comps, dtype=np.int64)
        nc = len(model.comps)
        self.W = np.empty((8, N))
        self.U = np.empty((max(nc, 1), N))
        self.CG = np.empty((max(d * nc, 1), N))
        self.F = np.empty((d * (nc + 1), N))

    def __call__(self, Q, free_streaming: bool):
        from ..closures import phi_from_n

        m = self.model
        Q = np.ascontiguousarray(Q, dtype=float)
        phi = phi_from_n(Q[0])
        with np.errstate(all="ignore"):
            chi = np.ascontiguousarray(m.closure.chi(phi), dtype=float)
            g = np.ascontiguousarray(m.closure.dlnchi_dlnphi(phi), dtype=float)
        dQ = np.empty_like(Q)
        Dmax = diffusive(Q, chi, g, self.plus, self.minus, self.dx, self.comps, float(m.alpha), 1.0 if m.transfer else 0.0,
                         bool(m.cooling), bool(free_streaming), self.W, self.U, self.CG, self.F, dQ)
        return dQ, float(Dmax)
