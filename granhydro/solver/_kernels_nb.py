"""The numba code of :mod:`granhydro.solver.kernels` (imported only when numba is used).

Module-level jitted functions so that ``cache=True`` holds across processes; the per-cell
coefficient functions are the globals ``arith`` and ``zeta_u`` (:func:`rhs_for` compiles variants
bound to others; they are called in the bound functions themselves, never in an inlined helper,
which would resolve them in this module's globals).  Every expression is written in the order of
the numpy expression of ``Model.rhs`` it replaces (the central kernels: products with 1/dx instead
of divisions; docs in kernels.py).
"""
from __future__ import annotations

import math
import types

import numba
import numpy as np
from numba import njit, prange

from .. import closures as _closures
from ..transport import get_transport
from .knudsen import knudsen_cap as _knudsen_cap

#: The bound per-cell coefficient function: the default transport set's ``arith``, compiled.
arith = njit(cache=True, error_model="numpy", inline="always")(get_transport().arith)


@njit(cache=True)
def no_zeta_u(n, T, alpha, chi, g, transfer):
    """The first-order cooling coefficient of a set without one (never called: ``has_zu`` is False)."""
    return 0.0


#: The Knudsen cap (granhydro.solver.knudsen, the one definition), inlined into the kernels.
knudsen_cap = njit(cache=True, error_model="numpy", inline="always")(_knudsen_cap)


@njit(inline="always")
def no_cap(n, T, co, klen):
    """The coefficients ``co = arith(...)`` as they are (``numerics.knudsen_cap`` off: the cached kernels)."""
    return co


@njit(inline="always")
def capped(n, T, co, klen):
    """The coefficients ``co = arith(...)`` with eta, kappa, lam, mu capped at ``klen`` (:func:`knudsen_cap`)."""
    p, zeta, nu, eta, kappa, lam, mu = co
    eta, kappa, lam, mu = knudsen_cap(n, T, eta, kappa, lam, mu, klen)
    return p, zeta, nu, eta, kappa, lam, mu


#: The bound cap of the coefficients: :func:`no_cap` in the cached kernels, :func:`capped` in the variants
#: :func:`rhs_for` compiles for a run with the cap on (a branch on ``klen`` in the cell loops kept LLVM
#: from vectorising them: the compiled step 1.3-2x slower with the cap off, measured).
cap = no_cap

#: The bound first-order cooling coefficient ``zeta_U`` (the default set has none).
zeta_u = no_zeta_u

# rows of the per-cell work array W (the last four: zeta_U and the per-cell step-limit terms, central kernels)
_P, _ZETA, _NU, _ETA, _KAPPA, _LAM, _MU, _CS, _T, _EN, _ZU, _SCFL, _SD, _NNU = range(14)
NW = 14


@njit(inline="always")
def _grad(b, jj, a, i, P, U, CG, nc, h):
    """d_b U_jj at the +a face of cell i: compact normal derivative or averaged cell gradient."""
    if b == a:
        return (U[jj, P] - U[jj, i]) / h
    return 0.5 * (CG[b * nc + jj, i] + CG[b * nc + jj, P])


@njit(inline="always")
def _diss(v, i, P, M, PP, Q, a_f, conv):
    """-1/2 a_f (Q_R - Q_L) for variable v (convection.face_dissipation)."""
    jump = Q[v, P] - Q[v, i]
    if conv == 2:
        dm = Q[v, i] - Q[v, M]
        prod = dm * jump
        s_i = 2.0 * prod / (dm + jump) if prod > 0.0 else 0.0
        dp = Q[v, PP] - Q[v, P]
        prod = jump * dp
        s_p = 2.0 * prod / (jump + dp) if prod > 0.0 else 0.0
        jump = jump - 0.5 * (s_i + s_p)
    return -0.5 * a_f * jump


def _rhs_py(Q, chi, g, plus, minus, dx, comps, alpha, gamma, beta, transfer, cooling, conv, phi_max, has_zu, W, U, CG, F, dQ, lim, klen):
    """0 and ``dQ`` (lim = [sum n nu, sum n, max nu, max sum_a (c+|U_a|)/dx_a, max D]), or 1: invalid state."""
    nvar, N = Q.shape
    nc = comps.shape[0]
    d = plus.shape[0]
    bad = np.zeros(N, np.uint8)
    s_cfl = np.zeros(N)
    s_D = np.zeros(N)
    # --- pass 1: primitives, validity, coefficients, sound speed, step-limit maxima
    for i in prange(N):
        n = Q[0, i]
        kin = 0.0
        okU = True
        for jj in range(nc):
            u = Q[1 + jj, i] / n
            U[jj, i] = u
            kin += u * u
            if not np.isfinite(u):
                okU = False
        T = (2.0 / 3.0) * (Q[nvar - 1, i] / n - 0.5 * kin)
        if not (np.isfinite(n) and n > 0.0 and np.isfinite(T) and T > 0.0 and okU and (math.pi / 6.0) * n <= phi_max):
            bad[i] = 1
            continue
        p, zeta, nu, eta, kappa, lam, mu = cap(n, T, arith(n, T, alpha, chi[i], g[i], transfer), klen)
        W[_P, i] = p
        W[_ZETA, i] = zeta
        W[_NU, i] = nu
        W[_ETA, i] = eta
        W[_KAPPA, i] = kappa
        W[_LAM, i] = lam
        W[_MU, i] = mu
        W[_T, i] = T
        W[_EN, i] = Q[nvar - 1, i] / n
        z = p / (n * T) - 1.0
        gg = g[i] if transfer > 0.5 else 0.0
        p_n = T * (1.0 + z * (2.0 + gg))
        p_T = n * (1.0 + z)
        c = math.sqrt(p_n + (2.0 * T / (3.0 * n * n)) * p_T * p_T)
        W[_CS, i] = c
        s = 0.0
        for a in range(d):
            ua = 0.0
            for jj in range(nc):
                if comps[jj] == a:
                    ua = abs(U[jj, i])
            s = s + (c + ua) / dx[a]
        s_cfl[i] = s
        s_D[i] = max((4.0 / 3.0 * eta + kappa) / n, 2.0 * lam / (3.0 * n))
    if bad.max() > 0:
        return 1
    sn = 0.0
    snn = 0.0
    for i in range(N):
        sn += Q[0, i] * W[_NU, i]
        snn += Q[0, i]
    lim[0] = sn
    lim[1] = snn
    lim[2] = W[_NU].max()
    lim[3] = s_cfl.max()
    lim[4] = s_D.max()
    # --- pass 2: cell-centred central velocity gradients CG[b * nc + jj] (tangential face derivatives)
    if d > 1:
        for i in prange(N):
            for b in range(d):
                h2 = 2.0 * dx[b]
                for jj in range(nc):
                    CG[b * nc + jj, i] = (U[jj, plus[b, i]] - U[jj, minus[b, i]]) / h2
    # --- passes 3 (face fluxes) and 4 (flux differences), axis by axis
    for a in range(d):
        h = dx[a]
        ia = -1
        for jj in range(nc):
            if comps[jj] == a:
                ia = jj
        use_D = conv > 0 and ia >= 0
        for i in prange(N):
            P = plus[a, i]
            M = minus[a, i]
            PP = plus[a, P]
            eta_f = 0.5 * (W[_ETA, i] + W[_ETA, P])
            div = 0.0
            for jj in range(nc):
                if comps[jj] < d:
                    div = div + _grad(comps[jj], jj, a, i, P, U, CG, nc, h)
            a_f = 0.0
            if use_D:
                a_f = max(W[_CS, i] + abs(U[ia, i]), W[_CS, P] + abs(U[ia, P]))
            Fn = 0.0
            Uf_a = 0.0
            if ia >= 0:
                Uf_a = 0.5 * (U[ia, i] + U[ia, P])
                Fn = 0.5 * (Q[0, i] + Q[0, P]) * Uf_a
                if beta > 0.0:
                    gp_i = (W[_P, P] - W[_P, M]) / (2.0 * h)
                    gp_P = (W[_P, PP] - W[_P, i]) / (2.0 * h)
                    Fn = Fn - beta * h / (0.5 * (W[_CS, i] + W[_CS, P])) * ((W[_P, P] - W[_P, i]) / h - 0.5 * (gp_i + gp_P))
                F[0, i] = (Fn + _diss(0, i, P, M, PP, Q, a_f, conv)) if use_D else Fn
            pf = 0.5 * (W[_P, i] + W[_P, P])
            if transfer > 0.5:
                bulk = 0.5 * (W[_KAPPA, i] + W[_KAPPA, P]) - (2.0 / 3.0) * eta_f
            else:
                bulk = -(2.0 / 3.0) * eta_f
            tau_U = 0.0
            for jj in range(nc):
                j = comps[jj]
                Uf = 0.5 * (U[jj, i] + U[jj, P])
                tau = _grad(a, jj, a, i, P, U, CG, nc, h)
                if j < d and ia >= 0:
                    tau = tau + _grad(j, ia, a, i, P, U, CG, nc, h)
                tau = eta_f * tau
                if j == a:
                    tau = tau + bulk * div
                Fm = -tau
                if ia >= 0:
                    Fm = Fm + Fn * Uf
                if j == a:
                    Fm = Fm + pf
                if use_D:
                    Fm = Fm + _diss(1 + jj, i, P, M, PP, Q, a_f, conv)
                F[1 + jj, i] = Fm
                tau_U = tau_U + tau * Uf
            FE = -(0.5 * (W[_LAM, i] + W[_LAM, P])) * ((W[_T, P] - W[_T, i]) / h) - tau_U
            if cooling:
                FE = FE - (0.5 * (W[_MU, i] + W[_MU, P])) * ((Q[0, P] - Q[0, i]) / h)
            if ia >= 0:
                FE = FE + Fn * (0.5 * (W[_EN, i] + W[_EN, P])) + pf * Uf_a
            if use_D:
                FE = FE + _diss(nvar - 1, i, P, M, PP, Q, a_f, conv)
            F[nvar - 1, i] = FE
        v0 = 0 if ia >= 0 else 1
        for i in prange(N):
            M = minus[a, i]
            for v in range(v0, nvar):
                if a == 0:
                    dQ[v, i] = 0.0 - (F[v, i] - F[v, M]) / h
                else:
                    dQ[v, i] -= (F[v, i] - F[v, M]) / h
            if a == 0 and v0 == 1:
                dQ[0, i] = 0.0
    # --- sources
    for i in prange(N):
        if d == 0:
            for v in range(nvar):
                dQ[v, i] = 0.0
        if cooling:
            dQ[nvar - 1, i] -= 1.5 * Q[0, i] * W[_ZETA, i] * W[_T, i]
            if has_zu and d > 0:  # - 3/2 n T zeta_U div U, div U the cell-centred central divergence
                dv = 0.0
                for jj in range(nc):
                    b = comps[jj]
                    if b < d:
                        dv += (U[jj, plus[b, i]] - U[jj, minus[b, i]]) / (2.0 * dx[b])
                zu = zeta_u(Q[0, i], W[_T, i], alpha, chi[i], g[i], transfer)
                dQ[nvar - 1, i] -= 1.5 * Q[0, i] * W[_T, i] * zu * dv
        if gamma != 0.0:
            for jj in range(nc):
                dQ[1 + jj, i] += gamma * Q[1 + jj, i]
            dQ[nvar - 1, i] += 2.0 * gamma * Q[nvar - 1, i]
    return 0


# ---------------------------------------------------------------------------------------------
# the specialised central kernels: 2D and 3D structured grids, every resolved velocity component
# carried, central convection (the cluster scenes).  One parallel region per evaluation: the grid is
# cut into blocks of planes along its last axis (y in 2D, z in 3D), one per thread; each block
# computes its planes of dQ in its own scratch columns, with HALO planes on each side recomputed (so
# no block waits for another).  Inside a block, the passes run over x-rows (x fastest, FiPy's order):
# (1) chi and g, primitives, validity, coefficients and sound speed; (2) the cell-centred velocity
# gradients; (3) every flux of every axis, once per face; (4) flux differences and sources.  The
# per-cell fields live in x-rows padded with XPAD periodic ghost cells on each side, so that every
# neighbour is an affine offset, and cell indices are unsigned: numba adds a negative-index
# wraparound select to signed indices, which kept LLVM from vectorising these loops (in the assembly:
# AVX2 packed arithmetic with unsigned indices, scalar without).  The face code is one inlined
# function called with its axis as a literal; products with 1/dx and 1/(2 dx) replace divisions.
# Equal to the numpy path to round-off (1e-12 relative after 100 steps: tests/test_solver_kernels.py).
# ---------------------------------------------------------------------------------------------
#: rows of the central kernels' padded per-cell array V
_VN, _VU0, _VU1, _VU2, _VP, _VZETA, _VNU, _VETA, _VKAPPA, _VLAM, _VMU, _VCS, _VT, _VEN, _VZU = range(15)
NV = 15
#: ghost cells on each side of an x-row of V, CG and F
XPAD = 2

#: the Carnahan-Starling chi and d ln chi / d ln phi of granhydro.closures, compiled (the default closure's
#: chi and g are computed in the kernel; other closures pass them in)
_chi_cs = njit(inline="always")(_closures._chi_cs)
_dlnchi_cs = njit(inline="always")(_closures._dlnchi_cs)


@njit(inline="always")
def _u(i):
    return np.uint64(i)


@njit(inline="always")
def _chi_row(qb, rb, nx, Q, chi, g, X, cs_chi):
    """chi and g of the cells qb .. qb + nx - 1 into X[0], X[1] at the padded row rb: the
    Carnahan-Starling ones computed (``cs_chi``), else copied from the closure's arrays chi, g
    (X apart from V: LLVM vectorises the per-cell pass only if it reads no row of V)."""
    for i in range(nx):
        q = qb + _u(i)
        c = rb + _u(i)
        if cs_chi:
            phi = (math.pi / 6.0) * Q[0, q]
            X[0, c] = _chi_cs(phi)
            X[1, c] = _dlnchi_cs(phi)
        else:
            X[0, c] = chi[q]
            X[1, c] = g[q]


@njit(inline="always")
def _prim(q, c, d, Q, V, phi_max):
    """Primitives of cell q (Q's index) into V[:, c] (padded index): ``(n, T, 1 if invalid else 0)``."""
    nvar = d + 2
    n = Q[0, q]
    r = 1.0 / n
    kin = 0.0
    fin = 0.0
    for jj in range(d):
        u = Q[1 + jj, q] * r
        V[_VU0 + jj, c] = u
        kin += u * u
        fin += u - u  # NaN unless finite
    en = Q[nvar - 1, q] * r
    T = (2.0 / 3.0) * (en - 0.5 * kin)
    V[_VN, c] = n
    V[_VT, c] = T
    V[_VEN, c] = en
    ok = (n > 0.0) & (n < np.inf) & (T > 0.0) & (T < np.inf) & (fin == 0.0) & ((math.pi / 6.0) * n <= phi_max)
    return n, T, 0 if ok else 1


@njit(inline="always")
def _store(c, V, n, T, gg, co):
    """The coefficients ``co = cap(arith(...))`` of cell c and its sound speed (``gg = g * transfer``)."""
    p, zeta, nu, eta, kappa, lam, mu = co
    V[_VP, c] = p
    V[_VZETA, c] = zeta
    V[_VNU, c] = nu
    V[_VETA, c] = eta
    V[_VKAPPA, c] = kappa
    V[_VLAM, c] = lam
    V[_VMU, c] = mu
    z = p / (n * T) - 1.0
    p_n = T * (1.0 + z * (2.0 + gg))
    p_T = n * (1.0 + z)
    V[_VCS, c] = math.sqrt(p_n + (2.0 * T / (3.0 * n * n)) * p_T * p_T)


@njit(inline="always")
def _ghosts(rb, nx, A, rows, left, right):
    """Periodic x-ghosts of the padded row starting at rb (its first real cell): ``left`` and ``right`` cells."""
    n = _u(nx)
    for f in range(rows):
        if left > 1:
            A[f, rb - _u(2)] = A[f, rb + n - _u(2)]
        if left > 0:
            A[f, rb - _u(1)] = A[f, rb + n - _u(1)]
        if right > 0:
            A[f, rb + n] = A[f, rb]
        if right > 1:
            A[f, rb + n + _u(1)] = A[f, rb + _u(1)]


@njit(inline="always")
def _face(a, d, c, P, M, PP, V, CG, F, ih, i2h, bh, beta, cooling):
    """Every flux through the +a face of cell c (neighbours P = c + e_a, M = c - e_a, PP = c + 2 e_a) into F[a]."""
    nvar = d + 2
    row = a * nvar
    eta_f = 0.5 * (V[_VETA, c] + V[_VETA, P])
    dv = 0.0
    for j in range(d):
        if j == a:
            dv += (V[_VU0 + a, P] - V[_VU0 + a, c]) * ih
        else:
            dv += 0.5 * (CG[j * d + j, c] + CG[j * d + j, P])
    Ufa = 0.5 * (V[_VU0 + a, c] + V[_VU0 + a, P])
    Fn = 0.5 * (V[_VN, c] + V[_VN, P]) * Ufa
    pc = V[_VP, c]
    pP = V[_VP, P]
    if beta > 0.0:
        Fn = Fn - bh / (0.5 * (V[_VCS, c] + V[_VCS, P])) * ((pP - pc) * ih - 0.5 * ((pP - V[_VP, M]) * i2h + (V[_VP, PP] - pc) * i2h))
    F[row, c] = Fn
    pf = 0.5 * (pc + pP)
    bulk = 0.5 * (V[_VKAPPA, c] + V[_VKAPPA, P]) - (2.0 / 3.0) * eta_f
    tau_U = 0.0
    for jj in range(d):
        gn = (V[_VU0 + jj, P] - V[_VU0 + jj, c]) * ih
        if jj == a:
            tau = eta_f * (gn + gn) + bulk * dv
        else:
            tau = eta_f * (gn + 0.5 * (CG[jj * d + a, c] + CG[jj * d + a, P]))
        Uf = 0.5 * (V[_VU0 + jj, c] + V[_VU0 + jj, P])
        Fm = Fn * Uf - tau
        if jj == a:
            Fm = Fm + pf
        F[row + 1 + jj, c] = Fm
        tau_U = tau_U + tau * Uf
    q = -(0.5 * (V[_VLAM, c] + V[_VLAM, P])) * ((V[_VT, P] - V[_VT, c]) * ih)
    if cooling:
        q = q - (0.5 * (V[_VMU, c] + V[_VMU, P])) * ((V[_VN, P] - V[_VN, c]) * ih)
    F[row + nvar - 1, c] = q - tau_U + Fn * (0.5 * (V[_VEN, c] + V[_VEN, P])) + pf * Ufa


@njit(inline="always")
def _residual(v, d, c, Mx, My, Mz, A, qa, V, CG, F, ih0, ih1, ih2, gamma, cooling, has_zu):
    """dQ_v of the cell at padded index c (-x, -y, -z neighbours Mx, My, Mz; its state A[:, qa]): minus the flux
    differences, then the sources (cooling, the zeta_U term, the frame's gamma)."""
    nvar = d + 2
    r = (0.0 - (F[v, c] - F[v, Mx]) * ih0) - (F[nvar + v, c] - F[nvar + v, My]) * ih1
    if d == 3:
        r = r - (F[2 * nvar + v, c] - F[2 * nvar + v, Mz]) * ih2
    if v == nvar - 1:
        if cooling:
            n = V[_VN, c]
            T = V[_VT, c]
            r = r - 1.5 * n * V[_VZETA, c] * T
            if has_zu:
                dv = 0.0
                for j in range(d):
                    dv += CG[j * d + j, c]
                r = r - 1.5 * n * T * V[_VZU, c] * dv
        r = r + 2.0 * gamma * A[v, qa]
    elif v > 0:
        r = r + gamma * A[v, qa]
    return r


@njit(inline="always")
def _update(q, c, d, My, Mz, Q, V, CG, F, ih0, ih1, ih2, gamma, cooling, has_zu, dQ):
    """dQ of cell q (padded index c, -y and -z neighbours My, Mz): :func:`_residual` of each variable."""
    nvar = d + 2
    Mx = c - _u(1)
    for v in range(nvar):
        dQ[v, q] = _residual(v, d, c, Mx, My, Mz, Q, q, V, CG, F, ih0, ih1, ih2, gamma, cooling, has_zu)


@njit(inline="always")
def _row_cg(d, rb, ryp, rym, rzp, rzm, nx, V, CG, i2h0, i2h1, i2h2):
    """Cell-centred central velocity gradients ``CG[b * d + jj] = d_b U_jj`` of a padded row (rb: its first
    cell; ryp, rym, rzp, rzm: the first cells of its +-y and +-z neighbour rows), and its right x-ghost."""
    for i in range(nx):
        c = rb + _u(i)
        for jj in range(d):
            CG[jj, c] = (V[_VU0 + jj, c + _u(1)] - V[_VU0 + jj, c - _u(1)]) * i2h0
            CG[d + jj, c] = (V[_VU0 + jj, ryp + _u(i)] - V[_VU0 + jj, rym + _u(i)]) * i2h1
            if d == 3:
                CG[6 + jj, c] = (V[_VU0 + jj, rzp + _u(i)] - V[_VU0 + jj, rzm + _u(i)]) * i2h2
    _ghosts(rb, nx, CG, d * d, 0, 1)


@njit(inline="always")
def _row_faces(a, d, rb, rp, rm, rpp, nx, V, CG, F, ih, i2h, bh, beta, cooling):
    """The +a faces of a padded row (a = 0: its x-neighbours; else rp, rm, rpp: the first cells of the
    rows at +1, -1, +2 along a); a = 0 also fills the left x-ghost of F (the update's -x face)."""
    if a == 0:
        for i in range(nx):
            c = rb + _u(i)
            _face(0, d, c, c + _u(1), c - _u(1), c + _u(2), V, CG, F, ih, i2h, bh, beta, cooling)
        _ghosts(rb, nx, F, d + 2, 1, 0)
    else:
        for i in range(nx):
            _face(a, d, rb + _u(i), rp + _u(i), rm + _u(i), rpp + _u(i), V, CG, F, ih, i2h, bh, beta, cooling)


@njit(inline="always")
def _row_update(d, qb, rb, rym, rzm, nx, Q, V, CG, F, ih0, ih1, ih2, gamma, cooling, has_zu, dQ):
    for i in range(nx):
        _update(qb + _u(i), rb + _u(i), d, rym + _u(i), rzm + _u(i), Q, V, CG, F, ih0, ih1, ih2, gamma, cooling, has_zu, dQ)


#: halo planes of a block (the update of a plane needs the faces of the plane below, which need the
#: cells up to two planes away)
HALO = 2


def _central2_py(Q, chi, g, shape, dx, alpha, gamma, beta, transfer, cooling, phi_max, has_zu, cs_chi, V, X, CG, F, dQ, bad, lim, blk, klen):
    """The 2D central right-hand side into dQ and the step-limit maxima into lim; 0, or 1 if a cell is
    invalid (then dQ is not computed).  One parallel region: block b computes the rows blk[b] ..
    blk[b+1] - 1 of dQ, in its own scratch columns b * S .. (b + 1) * S - 1 of V, X, CG, F, holding those
    rows and HALO rows on each side (recomputed by both neighbouring blocks).  ``cs_chi``: compute the Carnahan-Starling chi, g
    in the kernel (else chi, g hold the closure's)."""
    nx, ny = shape[0], shape[1]
    L = nx + 2 * XPAD
    H = HALO
    ih0, ih1 = 1.0 / dx[0], 1.0 / dx[1]
    i2h0, i2h1 = 1.0 / (2.0 * dx[0]), 1.0 / (2.0 * dx[1])
    nb = blk.shape[0] - 1
    S = V.shape[1] // nb
    for b in prange(nb):
        j0 = blk[b]
        m = blk[b + 1] - j0 + 2 * H  # local rows: lr <-> global row (j0 - H + lr) mod ny
        ob = b * S + XPAD  # block b's scratch: columns b * S .. (b + 1) * S - 1 of V, X, CG, F
        flag = 0
        # the passes as a pipeline over the rows (each row's pass 1, then as soon as their inputs exist the
        # gradients one row behind, the faces two behind, the update three behind), so that a row's
        # fields are reused while they are in cache; if a cell is invalid the rest is garbage, and unused
        for t in range(m + 1):
            if t < m:
                lr = t
                qb = _u(((j0 - H + lr) % ny) * nx)
                rb = _u(lr * L + ob)
                _chi_row(qb, rb, nx, Q, chi, g, X, cs_chi)
                for i in range(nx):
                    q = qb + _u(i)
                    c = rb + _u(i)
                    n, T, bad_c = _prim(q, c, 2, Q, V, phi_max)
                    flag |= bad_c
                    _store(c, V, n, T, X[1, c] * transfer, cap(n, T, arith(n, T, alpha, X[0, c], X[1, c], transfer), klen))
                if has_zu:
                    for i in range(nx):
                        q = qb + _u(i)
                        c = rb + _u(i)
                        V[_VZU, c] = zeta_u(Q[0, q], V[_VT, c], alpha, X[0, c], X[1, c], transfer)
                _ghosts(rb, nx, V, NV, 2, 2)
            lr = t - 1
            if lr >= 1 and lr <= m - 2:
                _row_cg(2, _u(lr * L + ob), _u((lr + 1) * L + ob), _u((lr - 1) * L + ob), _u(0), _u(0), nx, V, CG, i2h0, i2h1, 0.0)
            lr = t - 2
            if lr >= H - 1 and lr <= m - H - 1:
                rb = _u(lr * L + ob)
                if lr >= H:
                    _row_faces(0, 2, rb, rb, rb, rb, nx, V, CG, F, ih0, i2h0, beta * dx[0], beta, cooling)
                _row_faces(1, 2, rb, _u((lr + 1) * L + ob), _u((lr - 1) * L + ob), _u((lr + 2) * L + ob), nx, V, CG, F,
                           ih1, i2h1, beta * dx[1], beta, cooling)
            lr = t - 3
            if lr >= H and lr <= m - H - 1:
                _row_update(2, _u((j0 - H + lr) * nx), _u(lr * L + ob), _u((lr - 1) * L + ob), _u(0), nx, Q, V, CG, F,
                            ih0, ih1, 0.0, gamma, cooling, has_zu, dQ)
        bad[b] = flag
    if bad.max() > 0:
        return 1
    limits(V, shape, dx, blk, lim)
    return 0


def _central3_py(Q, chi, g, shape, dx, alpha, gamma, beta, transfer, cooling, phi_max, has_zu, cs_chi, V, X, CG, F, dQ, bad, lim, blk, klen, LR):
    """The 3D central right-hand side (as :func:`_central2_py`; the blocks are ranges of z-planes).  A block's
    scratch holds RING planes, plane lp at slot lp mod RING (the pipeline reads back at most 4 planes; at 64^3
    the block's fields for all its planes were 97 MB); the step-limit sums and maxima of each own row go to
    LR[row] as soon as its fields exist (:func:`_limits_row`), reduced over the rows in order after the region."""
    nx, ny, nz = shape[0], shape[1], shape[2]
    L = nx + 2 * XPAD
    H = HALO
    ih0, ih1, ih2 = 1.0 / dx[0], 1.0 / dx[1], 1.0 / dx[2]
    i2h0, i2h1, i2h2 = 1.0 / (2.0 * dx[0]), 1.0 / (2.0 * dx[1]), 1.0 / (2.0 * dx[2])
    nb = blk.shape[0] - 1
    S = V.shape[1] // nb
    for b in prange(nb):
        k0 = blk[b]
        mp = blk[b + 1] - k0 + 2 * H  # local planes: lp <-> global plane (k0 - H + lp) mod nz; scratch row (lp mod RING) * ny + j
        ob = b * S + XPAD  # block b's scratch: columns b * S .. (b + 1) * S - 1 of V, X, CG, F
        flag = 0
        # the passes as a pipeline over the planes (as in _central2_py)
        for t in range(mp + 1):
            if t < mp:
                lp = t
                for j in range(ny):
                    lr = (lp % RING) * ny + j
                    qb = _u((((k0 - H + lp) % nz) * ny + j) * nx)
                    rb = _u(lr * L + ob)
                    _chi_row(qb, rb, nx, Q, chi, g, X, cs_chi)
                    for i in range(nx):
                        q = qb + _u(i)
                        c = rb + _u(i)
                        n, T, bad_c = _prim(q, c, 3, Q, V, phi_max)
                        flag |= bad_c
                        _store(c, V, n, T, X[1, c] * transfer, cap(n, T, arith(n, T, alpha, X[0, c], X[1, c], transfer), klen))
                    if has_zu:
                        for i in range(nx):
                            q = qb + _u(i)
                            c = rb + _u(i)
                            V[_VZU, c] = zeta_u(Q[0, q], V[_VT, c], alpha, X[0, c], X[1, c], transfer)
                    _ghosts(rb, nx, V, NV, 2, 2)
                    if lp >= H and lp < mp - H:
                        gr = (k0 - H + lp) * ny + j
                        l0, l1, l2, l3, l4 = _limits_row(V, rb, nx, ih0, ih1, ih2, 3)
                        LR[gr, 0] = l0
                        LR[gr, 1] = l1
                        LR[gr, 2] = l2
                        LR[gr, 3] = l3
                        LR[gr, 4] = l4
            lp = t - 1
            if lp >= 1 and lp <= mp - 2:
                for j in range(ny):
                    rb = _u(((lp % RING) * ny + j) * L + ob)
                    _row_cg(3, rb, _u(((lp % RING) * ny + (j + 1) % ny) * L + ob), _u(((lp % RING) * ny + (j + ny - 1) % ny) * L + ob),
                            _u((((lp + 1) % RING) * ny + j) * L + ob), _u((((lp - 1) % RING) * ny + j) * L + ob), nx, V, CG, i2h0, i2h1, i2h2)
            lp = t - 2
            if lp >= H - 1 and lp <= mp - H - 1:
                for j in range(ny):
                    rb = _u(((lp % RING) * ny + j) * L + ob)
                    if lp >= H:
                        _row_faces(0, 3, rb, rb, rb, rb, nx, V, CG, F, ih0, i2h0, beta * dx[0], beta, cooling)
                        _row_faces(1, 3, rb, _u(((lp % RING) * ny + (j + 1) % ny) * L + ob), _u(((lp % RING) * ny + (j + ny - 1) % ny) * L + ob),
                                   _u(((lp % RING) * ny + (j + 2) % ny) * L + ob), nx, V, CG, F, ih1, i2h1, beta * dx[1], beta, cooling)
                    _row_faces(2, 3, rb, _u((((lp + 1) % RING) * ny + j) * L + ob), _u((((lp - 1) % RING) * ny + j) * L + ob),
                               _u((((lp + 2) % RING) * ny + j) * L + ob), nx, V, CG, F, ih2, i2h2, beta * dx[2], beta, cooling)
            lp = t - 3
            if lp >= H and lp <= mp - H - 1:
                for j in range(ny):
                    _row_update(3, _u(((k0 - H + lp) * ny + j) * nx), _u(((lp % RING) * ny + j) * L + ob),
                                _u(((lp % RING) * ny + (j + ny - 1) % ny) * L + ob), _u((((lp - 1) % RING) * ny + j) * L + ob), nx, Q, V, CG, F,
                                ih0, ih1, ih2, gamma, cooling, has_zu, dQ)
        bad[b] = flag
    if bad.max() > 0:
        return 1
    s = 0.0
    sn = 0.0
    mnu = 0.0
    mc = 0.0
    md = 0.0
    for r in range(LR.shape[0]):
        s += LR[r, 0]
        sn += LR[r, 1]
        mnu = max(mnu, LR[r, 2])
        mc = max(mc, LR[r, 3])
        md = max(md, LR[r, 4])
    lim[0] = s
    lim[1] = sn
    lim[2] = mnu
    lim[3] = mc
    lim[4] = md
    return 0


#: scratch planes of a 3D central block (slot lp mod RING: the pipeline reads back at most 4 planes)
RING = 5


@njit(cache=True, fastmath=True, error_model="numpy")
def _limits_row(V, rb, nx, ih0, ih1, ih2, d):
    """``(sum n nu, sum n, max nu, max sum_a (c+|U_a|)/dx_a, max D)`` over the padded row of V at rb of a
    ``d``-dimensional central kernel (2 or 3; the rows :func:`limits` reduces)."""
    s = 0.0
    sn = 0.0
    mnu = 0.0
    mc = 0.0
    md = 0.0
    for i in range(nx):
        c = rb + _u(i)
        n = V[_VN, c]
        nu = V[_VNU, c]
        cs = V[_VCS, c]
        sc = (cs + abs(V[_VU0, c])) * ih0 + (cs + abs(V[_VU1, c])) * ih1
        if d == 3:
            sc = sc + (cs + abs(V[_VU2, c])) * ih2
        sd = max((4.0 / 3.0 * V[_VETA, c] + V[_VKAPPA, c]) / n, 2.0 * V[_VLAM, c] / (3.0 * n))
        s += n * nu
        sn += n
        mnu = max(mnu, nu)
        mc = max(mc, sc)
        md = max(md, sd)
    return s, sn, mnu, mc, md




# ---------------------------------------------------------------------------------------------
# the whole SSP step of the 2D central kernel in one parallel region (_step2_py).  At 128^2 an
# evaluation is ~0.2 ms per thread, and on this kind of machine (OpenMP threads waiting passively) each
# parallel region costs ~0.1-0.2 ms of thread wake-up (an empty region: 75 us), so the stage loop's three
# regions per step made two threads no faster than one.  Here every block computes every stage of the
# step for its own rows and HALO more rows on each side per later stage (from its own copy of the stage
# inputs: no block waits for another); the passes are those of _central2_py (the same inlined helpers,
# the same operation order: bit for bit the stage loop's state).
# The prange body must create no array alias (no ``A = B[i]`` view, no ``A = B if c else C``): numba then
# marks the gufunc's array arguments noalias, without which LLVM does not vectorise these loops (a
# whole-step kernel that selected its stage buffers as views ran 2x slower, measured; so does
# _central2_py's block body compiled as a plain njit function).  The stage buffers are therefore one
# array SB, addressed by cell offset: slot k of block b holds its rows r at (b * nst + k) * W * nx + ((r - base) mod ny) * nx.
# ---------------------------------------------------------------------------------------------
@njit(inline="always")
def _row_stage(d, qin, q0, qo, rb, rym, rzm, nx, SB, V, CG, F, ih0, ih1, ih2, gamma, cooling, has_zu, a, bb, dt, out):
    """The SSP stage ``a Q0 + bb (Q + dt dQ)`` of a padded row (rb; rym, rzm: its -y and -z neighbour rows)
    into out[:, qo ..]: dQ by :func:`_residual` (the stage input Q at SB[:, qin ..], Q0 at SB[:, q0 ..]), the
    stage as :func:`combine` (``a = 0``: ``bb = 1``, the same values)."""
    nvar = d + 2
    for i in range(nx):
        c = rb + _u(i)
        Mx = c - _u(1)
        My = rym + _u(i)
        Mz = rzm + _u(i)
        for v in range(nvar):
            r = _residual(v, d, c, Mx, My, Mz, SB, qin + _u(i), V, CG, F, ih0, ih1, ih2, gamma, cooling, has_zu)
            out[v, qo + _u(i)] = a * SB[v, q0 + _u(i)] + bb * (SB[v, qin + _u(i)] + dt * r)


@njit(cache=True, error_model="numpy", fastmath=True)
def _scan_row2(A, qo, nx):
    """``(sum e, sum n, min n, max n, min e/n)`` of the 2D cells A[:, qo .. qo + nx - 1] (as :func:`_scan`)."""
    se = 0.0
    sn = 0.0
    mn = np.inf
    mx = -np.inf
    me = np.inf
    for i in range(nx):
        q = qo + _u(i)
        n = A[0, q]
        e = A[3, q] - 0.5 * (A[1, q] * A[1, q] + A[2, q] * A[2, q]) / n
        se += e
        sn += n
        mn = min(mn, n)
        mx = max(mx, n)
        me = min(me, e / n)
    return se, sn, mn, mx, me


@njit(cache=True, error_model="numpy", fastmath=True)
def _rate_row(V, rb, nx):
    """``(sum n nu, sum n)`` over the padded row of V at rb (the collision rate's sums, as :func:`limits`)."""
    s = 0.0
    sn = 0.0
    for i in range(nx):
        c = rb + _u(i)
        s += V[_VN, c] * V[_VNU, c]
        sn += V[_VN, c]
    return s, sn


def _step2_py(Q0, dQ0, first, chi, g, shape, dx, alpha, gamma, beta, transfer, cooling, phi_max, has_zu, cs_chi,
              V, X, CG, F, SB, SA, SBB, dt, out, bad, rows, st, blk, klen):
    """One SSP step ``Q_{s+1} = SA[s] Q0 + SBB[s] (Q_s + dt R(Q_s))`` of the 2D central scheme into ``out``, in
    one parallel region (``first``: ``dQ0 = R(Q0)`` given, the first stage without an evaluation).

    Block b (rows blk[b] .. blk[b+1] - 1 of out) computes stage s on its rows and HALO (nst - 1 - s) more
    on each side (all rows if that is as many), its stage inputs in its slots of SB (slot 0: Q0's rows),
    its fields in its scratch columns of V, X, CG, F (as :func:`_central2_py`); a slot holds W rows (SB.shape[1] =
    nb nst W nx: the widest range a block needs, its rows and HALO nst more on each side, at most ny).  Per stage and row r of the
    block's own: ``rows[s, r] = [sum e, sum n, min n, max n, min e/n]`` of the stage output and ``[sum n nu,
    sum n]`` of its input; after the region ``st[s]`` = those over the rows in order (the same for any
    block count).  Returns 0, or 1 if a stage input is invalid (then out is garbage: let the stage loop
    redo the step, which raises the state error)."""
    nx, ny = shape[0], shape[1]
    L = nx + 2 * XPAD
    H = HALO
    ih0, ih1 = 1.0 / dx[0], 1.0 / dx[1]
    i2h0, i2h1 = 1.0 / (2.0 * dx[0]), 1.0 / (2.0 * dx[1])
    nst = SA.shape[0]
    nb = blk.shape[0] - 1
    S = V.shape[1] // nb
    W = SB.shape[1] // (nb * nst * nx)  # rows of a stage slot
    for b in prange(nb):
        j0 = blk[b]
        j1 = blk[b + 1]
        ob = b * S + XPAD
        flag = 0
        # block b's slot k: cells (b * nst + k) * W * nx + ((r - base) mod ny) * nx + x of its rows r (W rows: the
        # widest range, the first stage's input; all ny rows if that is as many)
        base = j0 - H * nst
        bq0 = (b * nst) * W * nx  # slot 0: Q0
        # Q0's rows that the first stage reads
        c0 = j0 - H * nst
        c1 = j1 + H * nst
        if c1 - c0 >= ny:
            c0 = 0
            c1 = ny
        for r in range(c0, c1):
            gq = _u(((r % ny) * nx))
            lq = _u(bq0 + ((r - base) % ny) * nx)
            for v in range(4):
                for i in range(nx):
                    SB[v, lq + _u(i)] = Q0[v, gq + _u(i)]
        for s in range(nst):
            last = s == nst - 1
            o0 = j0 - H * (nst - 1 - s)
            o1 = j1 + H * (nst - 1 - s)
            if o1 - o0 >= ny:
                o0 = 0
                o1 = ny
            a = SA[s]
            bb = SBB[s]
            bin_ = (b * nst + s) * W * nx  # the stage input's slot
            bout = 0 if last else (b * nst + s + 1) * W * nx  # the stage output's (the last: out)
            if s == 0 and first:
                for r in range(o0, o1):
                    gq = _u((r % ny) * nx)
                    lr0 = ((r - base) % ny) * nx
                    for v in range(4):
                        for i in range(nx):
                            q = gq + _u(i)
                            q0 = _u(bq0 + lr0) + _u(i)
                            val = a * SB[v, q0] + bb * (SB[v, q0] + dt * dQ0[v, q])
                            if last:
                                out[v, q] = val
                            else:
                                SB[v, _u(bout + lr0) + _u(i)] = val
                    if r >= j0 and r < j1:
                        if last:
                            e0, e1, e2, e3, e4 = _scan_row2(out, gq, nx)
                        else:
                            e0, e1, e2, e3, e4 = _scan_row2(SB, _u(bout + lr0), nx)
                        rows[s, r, 0] = e0
                        rows[s, r, 1] = e1
                        rows[s, r, 2] = e2
                        rows[s, r, 3] = e3
                        rows[s, r, 4] = e4
                continue
            m = o1 - o0 + 2 * H  # local rows: lr <-> global row (o0 - H + lr) mod ny
            for t in range(m + 1):
                if t < m:
                    lr = t
                    rg = o0 - H + lr
                    qb = _u(bin_ + ((rg - base) % ny) * nx)
                    rb = _u(lr * L + ob)
                    _chi_row(qb, rb, nx, SB, chi, g, X, cs_chi)
                    for i in range(nx):
                        q = qb + _u(i)
                        c = rb + _u(i)
                        n, T, bad_c = _prim(q, c, 2, SB, V, phi_max)
                        flag |= bad_c
                        _store(c, V, n, T, X[1, c] * transfer, cap(n, T, arith(n, T, alpha, X[0, c], X[1, c], transfer), klen))
                    if has_zu:
                        for i in range(nx):
                            q = qb + _u(i)
                            c = rb + _u(i)
                            V[_VZU, c] = zeta_u(SB[0, q], V[_VT, c], alpha, X[0, c], X[1, c], transfer)
                    _ghosts(rb, nx, V, NV, 2, 2)
                    if rg >= j0 and rg < j1:
                        e5, e6 = _rate_row(V, rb, nx)
                        rows[s, rg, 5] = e5
                        rows[s, rg, 6] = e6
                lr = t - 1
                if lr >= 1 and lr <= m - 2:
                    _row_cg(2, _u(lr * L + ob), _u((lr + 1) * L + ob), _u((lr - 1) * L + ob), _u(0), _u(0), nx, V, CG, i2h0, i2h1, 0.0)
                lr = t - 2
                if lr >= H - 1 and lr <= m - H - 1:
                    rb = _u(lr * L + ob)
                    if lr >= H:
                        _row_faces(0, 2, rb, rb, rb, rb, nx, V, CG, F, ih0, i2h0, beta * dx[0], beta, cooling)
                    _row_faces(1, 2, rb, _u((lr + 1) * L + ob), _u((lr - 1) * L + ob), _u((lr + 2) * L + ob), nx, V, CG, F,
                               ih1, i2h1, beta * dx[1], beta, cooling)
                lr = t - 3
                if lr >= H and lr <= m - H - 1:
                    rg = o0 - H + lr
                    gq = (rg % ny) * nx
                    lq = ((rg - base) % ny) * nx
                    rb = _u(lr * L + ob)
                    if last:
                        _row_stage(2, _u(bin_ + lq), _u(bq0 + lq), _u(gq), rb, _u((lr - 1) * L + ob), _u(0), nx, SB, V, CG, F,
                                   ih0, ih1, 0.0, gamma, cooling, has_zu, a, bb, dt, out)
                    else:
                        _row_stage(2, _u(bin_ + lq), _u(bq0 + lq), _u(bout + lq), rb, _u((lr - 1) * L + ob), _u(0), nx, SB, V, CG, F,
                                   ih0, ih1, 0.0, gamma, cooling, has_zu, a, bb, dt, SB)
                    if rg >= j0 and rg < j1:
                        if last:
                            e0, e1, e2, e3, e4 = _scan_row2(out, _u(gq), nx)
                        else:
                            e0, e1, e2, e3, e4 = _scan_row2(SB, _u(bout + lq), nx)
                        rows[s, rg, 0] = e0
                        rows[s, rg, 1] = e1
                        rows[s, rg, 2] = e2
                        rows[s, rg, 3] = e3
                        rows[s, rg, 4] = e4
        bad[b] = flag
    for b in range(nb):
        if bad[b] > 0:
            return 1
    for s in range(nst):
        st[s, 0] = 0.0
        st[s, 1] = 0.0
        st[s, 2] = np.inf
        st[s, 3] = -np.inf
        st[s, 4] = np.inf
        st[s, 5] = 0.0
        st[s, 6] = 0.0
        for r in range(ny):
            st[s, 0] += rows[s, r, 0]
            st[s, 1] += rows[s, r, 1]
            st[s, 2] = min(st[s, 2], rows[s, r, 2])
            st[s, 3] = max(st[s, 3], rows[s, r, 3])
            st[s, 4] = min(st[s, 4], rows[s, r, 4])
            st[s, 5] += rows[s, r, 5]
            st[s, 6] += rows[s, r, 6]
    return 0


@njit(cache=True, fastmath=True, error_model="numpy")
def limits(V, shape, dx, blk, lim):
    """``lim = [sum n nu, sum n, max nu, max sum_a (c+|U_a|)/dx_a, max D]`` over the real cells of the
    central kernels' blocks V[b], row by row (:func:`_limits_row`; reassociated sums: equal to numpy's pairwise
    sums to round-off)."""
    d = shape.shape[0]
    nx = shape[0]
    per = shape[1] if d == 3 else 1  # rows per plane (the blocks are ranges of planes)
    L = nx + 2 * XPAD
    ih0 = 1.0 / dx[0]
    ih1 = 1.0 / dx[1]
    ih2 = 1.0 / dx[2] if d == 3 else 0.0
    s = 0.0
    sn = 0.0
    mnu = 0.0
    mc = 0.0
    md = 0.0
    nb = blk.shape[0] - 1
    S = V.shape[1] // nb
    for b in range(nb):
        for lr in range(HALO * per, (blk[b + 1] - blk[b] + HALO) * per):
            l0, l1, l2, l3, l4 = _limits_row(V, _u(b * S + lr * L + XPAD), nx, ih0, ih1, ih2, d)
            s += l0
            sn += l1
            mnu = max(mnu, l2)
            mc = max(mc, l3)
            md = max(md, l4)
    lim[0] = s
    lim[1] = sn
    lim[2] = mnu
    lim[3] = mc
    lim[4] = md


_OPTS = dict(parallel=True, error_model="numpy")
#: the central kernels also allow reciprocals (``arcp``: ``x / y`` -> ``x * (1 / y)``, a loop-invariant
#: ``1 / y`` hoisted; no flag that assumes finite values): 12 % off an evaluation at 128^2, and equal to
#: the numpy path to 1e-15 after 100 steps as before (tests/test_solver_kernels.py)
_OPTS_CENTRAL = dict(_OPTS, fastmath={"arcp"})
#: The compiled right-hand sides bound to :data:`arith` (cached on disk): generic, central 2D, central 3D.
rhs = njit(cache=True, **_OPTS)(_rhs_py)
central2 = njit(cache=True, **_OPTS_CENTRAL)(_central2_py)
central3 = njit(cache=True, **_OPTS_CENTRAL)(_central3_py)
#: The whole SSP step of the 2D central scheme in one parallel region (cached on disk).
step2 = njit(cache=True, **_OPTS_CENTRAL)(_step2_py)


def _bind(py, arith_jit, zeta_u_jit, name, cap_jit=no_cap):
    glb = dict(py.__globals__)
    glb["arith"] = arith_jit
    glb["zeta_u"] = zeta_u_jit
    glb["cap"] = cap_jit
    return types.FunctionType(py.__code__, glb, name, py.__defaults__, py.__closure__)


def rhs_for(arith_jit, zeta_u_jit=None, knudsen=False):
    """``(generic, central 2D, central 3D, 2D step)``: the right-hand sides bound to other jitted coefficient
    functions, or with the Knudsen cap (``knudsen``: :func:`capped`) (compiled, not cached, each on its first
    call), and ``None`` for the 2D whole-step kernel: compiling a bound copy of it takes ~30 s in every process,
    more than it saves on most runs, so these variants step with the stage loop on ``central2``."""
    zeta_u_jit = zeta_u_jit or no_zeta_u
    if arith_jit is arith and zeta_u_jit is zeta_u and not knudsen:
        return rhs, central2, central3, step2
    cap_jit = capped if knudsen else no_cap
    return (*(njit(**opts)(_bind(py, arith_jit, zeta_u_jit, py.__name__ + "_bound", cap_jit))
              for py, opts in ((_rhs_py, _OPTS), (_central2_py, _OPTS_CENTRAL), (_central3_py, _OPTS_CENTRAL))), None)



@njit(cache=True, error_model="numpy")
def combine(Q0, Q, dQ, a, b, dt, out):
    """``out = a Q0 + b (Q + dt dQ)`` (``a = 0``: ``Q + dt dQ``): one SSP stage, fused.

    Serial, vectorised loops: memory-bound, and a threaded version waited up to 20x longer for a
    descheduled thread on the shared machine (0.6 ms per call at 128^2, load 8) than it computes."""
    nvar, N = Q.shape
    for v in range(nvar):
        q0, q, dq, o = Q0[v], Q[v], dQ[v], out[v]
        if a != 0.0:
            for i in range(N):
                o[i] = a * q0[i] + b * (q[i] + dt * dq[i])
        else:
            for i in range(N):
                o[i] = q[i] + dt * dq[i]
    return out


@njit(inline="always")
def _scan_nc(out, stats, nc):
    N = out.shape[1]
    se = 0.0
    sn = 0.0
    mn = np.inf
    mx = -np.inf
    me = np.inf
    for i in range(N):
        n = out[0, i]
        m2 = 0.0
        for v in range(1, nc + 1):
            m2 += out[v, i] * out[v, i]
        e = out[nc + 1, i] - 0.5 * m2 / n
        se += e
        sn += n
        mn = min(mn, n)
        mx = max(mx, n)
        me = min(me, e / n)
    stats[0] = se
    stats[1] = sn
    stats[2] = mn
    stats[3] = mx
    stats[4] = me


@njit(cache=True, error_model="numpy", fastmath=True)
def _scan(out, stats):
    """``stats = [sum e, sum n, min n, max n, min e/n]`` over the cells of ``out`` (fastmath: reassociated
    sums and extrema, which LLVM vectorises once the component count is a constant; the hardware still
    carries a NaN or inf into the sums, which the caller tests)."""
    nc = out.shape[0] - 2
    if nc == 2:
        _scan_nc(out, stats, 2)
    elif nc == 3:
        _scan_nc(out, stats, 3)
    elif nc == 1:
        _scan_nc(out, stats, 1)
    else:
        _scan_nc(out, stats, nc)


@njit(cache=True, error_model="numpy")
def combine_scan(Q0, Q, dQ, a, b, dt, out, stats):
    """:func:`combine`, then the scan of ``out`` that the positivity check and the state validation
    read (:meth:`granhydro.solver.kernels.CompiledModel.untroubled`): ``stats = [sum e, sum n, min n,
    max n, min e/n]`` over the cells, ``e = E - |m|^2 / (2 n)`` the internal energy density (a
    non-finite value anywhere makes the sums non-finite)."""
    combine(Q0, Q, dQ, a, b, dt, out)
    _scan(out, stats)
    return out


@njit(cache=True, error_model="numpy")
def validate(Q, ncomp, phi_max):
    """1 if any cell is invalid (not finite, n <= 0, T <= 0, phi > phi_max), else 0 (serial, as :func:`combine`)."""
    nvar, N = Q.shape
    bad = np.zeros(N, np.uint8)
    for i in range(N):
        n = Q[0, i]
        kin = 0.0
        ok = True
        for jj in range(ncomp):
            u = Q[1 + jj, i] / n
            kin += u * u
            if not np.isfinite(u):
                ok = False
        T = (2.0 / 3.0) * (Q[nvar - 1, i] / n - 0.5 * kin)
        if not (ok and np.isfinite(n) and n > 0.0 and np.isfinite(T) and T > 0.0 and (math.pi / 6.0) * n <= phi_max):
            bad[i] = 1
    return 1 if bad.max() > 0 else 0


_ = numba
