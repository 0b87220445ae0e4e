"""The numba code of :class:`granhydro.solver.positivity.CompiledPositivityLimiter` (imported only when numba is used).

The same detection, fallback flux and energy floor as the numpy reference
:class:`granhydro.solver.positivity.PositivityLimiter` (read that one: the algorithm, the formulas and
why), written as loops that visit only the cells the limiter touches:

* :func:`troubled`: the per-cell test (n and T against their floors, finiteness), one pass for the mean
  temperature of the good cells and one for the mask; :func:`retest` the same after a stage was recomputed on
  some cells (only those are tested);
* :func:`widen`: a mask and its face neighbours;
* :func:`correction`: the Rusanov dissipation and the free-streaming limit of the heat flux on the faces
  of the troubled cells only, from the cell fields (n, U, T, sound speed, lam, mu) of the cells those
  faces touch, which the caller gathers and evaluates with the model's own coefficient functions
  (``Model.coefficients``, ``Model.sound_speed``: the physics stays written once);
* :func:`patch`: the stage recomputed on those cells only (``a Q0 + b (Q + dt (dQ + fix))``, the SSP
  stage's formula; every other cell keeps its value of the unlimited stage);
* :func:`energy_floor`: the conservative internal-energy floor.

A face flux is added to one cell and taken from the other, so mass, momentum and energy still
telescope.  The numpy reference sums ``(D - D[minus]) / dx`` per cell, these loops add the two faces
of a cell one after the other: the results agree to round-off (tests/test_positivity_compiled.py holds
them equal to 1e-12 on troubled states).  Serial loops: the work is proportional to the troubled
region, and the full-grid passes (:func:`troubled`) are memory-bound.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(inline="always")
def _good_e(Q, i, nc, n_floor):
    """``(good, e)``: cell i counts in the mean temperature (finite n > n_floor, finite e), and its internal energy density e."""
    nvar = Q.shape[0]
    n = Q[0, i]
    m2 = 0.0
    for v in range(1, nc + 1):
        m2 += Q[v, i] * Q[v, i]
    e = Q[nvar - 1, i] - 0.5 * m2 / n
    return np.isfinite(n) and n > n_floor and np.isfinite(e), e


@njit(inline="always")
def _bad(Q, i, nc, n_floor, eps, T_mean):
    nvar = Q.shape[0]
    n = Q[0, i]
    m2 = 0.0
    ok = True
    for v in range(1, nc + 1):
        m2 += Q[v, i] * Q[v, i]
        if not np.isfinite(Q[v, i]):
            ok = False
    e = Q[nvar - 1, i] - 0.5 * m2 / n
    T = (2.0 / 3.0) * e / n
    ok = ok and np.isfinite(n) and n > n_floor and np.isfinite(T) and T > eps * T_mean
    return 0 if ok else 1


@njit(cache=True, error_model="numpy")
def troubled(Q, nc, n_floor, eps, bad, sums):
    """``bad[i] = 1`` where n <= n_floor, T <= eps T_mean or a value is not finite (T_mean: the good cells'); the
    count.  ``sums = [sum e, sum n]`` over the good cells (for :func:`retest`)."""
    N = Q.shape[1]
    se = 0.0
    sn = 0.0
    for i in range(N):
        good, e = _good_e(Q, i, nc, n_floor)
        if good:
            se += e
            sn += Q[0, i]
    sums[0] = se
    sums[1] = sn
    T_mean = (2.0 / 3.0) * se / max(sn, 1e-300)
    count = 0
    for i in range(N):
        b = _bad(Q, i, nc, n_floor, eps, T_mean)
        bad[i] = b
        count += b
    return count


@njit(cache=True, error_model="numpy")
def retest(out, base, sub, nc, n_floor, eps, sums, bad):
    """:func:`troubled` of ``out``, a copy of ``base`` changed only in the cells ``sub``, which hold every troubled
    cell of ``base``: the good cells' sums updated over ``sub``, and only ``sub`` tested (a cell outside it was good
    in ``base``; it could change only through the ~1e-16 shift of T_mean, against the floor eps T_mean)."""
    se = sums[0]
    sn = sums[1]
    for k in range(sub.shape[0]):
        i = sub[k]
        good, e = _good_e(base, i, nc, n_floor)
        if good:
            se -= e
            sn -= base[0, i]
        good, e = _good_e(out, i, nc, n_floor)
        if good:
            se += e
            sn += out[0, i]
    T_mean = (2.0 / 3.0) * se / max(sn, 1e-300)
    bad[:] = 0
    count = 0
    for k in range(sub.shape[0]):
        i = sub[k]
        b = _bad(out, i, nc, n_floor, eps, T_mean)
        bad[i] = b
        count += b
    return count


@njit(cache=True)
def widen(mask, plus, minus, out):
    """``out = mask | mask[plus[a]] | mask[minus[a]]`` over the axes (the face neighbours of the set cells
    marked from those cells: the work beyond one copy is proportional to the set); the count of ``out``."""
    d, N = plus.shape
    out[:] = mask
    for i in range(N):
        if mask[i]:
            for a in range(d):
                out[plus[a, i]] = 1
                out[minus[a, i]] = 1
    count = 0
    for i in range(N):
        count += out[i]
    return count


@njit(cache=True, error_model="numpy")
def correction(Q, cells, sub, loc, plus, dx, axis_comp, n, T, U, c, lam, mu, cooling, heat, fix):
    """The fallback flux on every face of ``cells`` (uint8 per cell), as ``fix[:, k]``: its ``-div`` in cell ``sub[k]``.

    ``sub``: the cells that touch such a face (the widened mask), ``loc[sub[k]] = k``; ``n, T, U, c, lam, mu``:
    the fields of the stage input ``Q`` at ``sub`` (``U[jj]`` the carried components, ``axis_comp[a]`` the
    index of the component along axis a or -1); ``cooling``: the heat flux has its ``-mu grad n`` term;
    ``heat``: limit the heat flux (False inside the hyperbolic part of a super-time-stepped step)."""
    nvar = Q.shape[0]
    d = plus.shape[0]
    fix[:, :] = 0.0
    for k in range(sub.shape[0]):
        i = sub[k]
        for a in range(d):
            j = plus[a, i]
            if cells[i] == 0 and cells[j] == 0:
                continue
            kj = loc[j]
            h = dx[a]
            ia = axis_comp[a]
            if ia >= 0:  # Rusanov: -1/2 a_f (Q_R - Q_L), a_f = max(c + |U_a|) of the two cells
                af = max(c[k] + abs(U[ia, k]), c[kj] + abs(U[ia, kj]))
                for v in range(nvar):
                    D = -0.5 * af * (Q[v, j] - Q[v, i])
                    fix[v, k] -= D / h
                    fix[v, kj] += D / h
            if heat:  # the Navier-Stokes heat flux of the face, limited to free streaming from the cell it leaves
                q = -(0.5 * (lam[k] + lam[kj])) * ((T[kj] - T[k]) / h)
                if cooling:
                    q = q - (0.5 * (mu[k] + mu[kj])) * ((n[kj] - n[k]) / h)
                if q >= 0.0:
                    q_fs = 1.5 * n[k] * T[k] * c[k] / (2.0 * d)
                else:
                    q_fs = 1.5 * n[kj] * T[kj] * c[kj] / (2.0 * d)
                dF = q / (1.0 + abs(q) / q_fs) - q
                fix[nvar - 1, k] -= dF / h
                fix[nvar - 1, kj] += dF / h


@njit(cache=True, error_model="numpy")
def patch(Qs, Q0, Q, dQ, fix, sub, a, b, dt, out):
    """``out = Qs`` with the cells ``sub`` recomputed as the SSP stage ``a Q0 + b (Q + dt (dQ + fix))`` (``a = 0``:
    ``Q + dt (dQ + fix)``)."""
    nvar = Q.shape[0]
    out[:, :] = Qs
    for k in range(sub.shape[0]):
        i = sub[k]
        for v in range(nvar):
            r = dQ[v, i] + fix[v, k]
            if a != 0.0:
                out[v, i] = a * Q0[v, i] + b * (Q[v, i] + dt * r)
            else:
                out[v, i] = Q[v, i] + dt * r
    return out


@njit(cache=True, error_model="numpy")
def energy_floor(Q, Qs, bad, plus, minus, n_floor, floor_t, out):
    """The conservative internal-energy floor of :meth:`PositivityLimiter.energy_floor` (``bad``: the troubled
    mask of ``Qs``; ``Q`` the stage input); ``out`` the floored state; the number of floored cells."""
    nvar, N = Qs.shape
    nc = nvar - 2
    d = plus.shape[0]
    e = np.empty(N)
    ok_all = np.empty(N, np.uint8)
    se = 0.0
    sn = 0.0
    for i in range(N):
        m2 = 0.0
        fin = np.isfinite(Qs[0, i]) and np.isfinite(Qs[nvar - 1, i])
        for v in range(1, nc + 1):
            m2 += Qs[v, i] ** 2
            fin = fin and np.isfinite(Qs[v, i])
        e[i] = Qs[nvar - 1, i] - 0.5 * m2 / Qs[0, i]
        ok_all[i] = 1 if fin else 0
        if bad[i] == 0 and np.isfinite(e[i]):
            se += e[i]
            sn += Qs[0, i]
    T_mean = (2.0 / 3.0) * se / max(sn, 1e-300)
    avail = np.empty(N)
    for i in range(N):
        avail[i] = 0.0 if bad[i] else max(e[i], 0.0)
    frac = np.zeros(N)
    count = 0
    for i in range(N):
        n = Qs[0, i]
        if not (bad[i] and np.isfinite(e[i]) and n > n_floor and ok_all[i]):
            continue
        m2 = 0.0
        for v in range(1, nc + 1):
            m2 += Q[v, i] ** 2
        e0 = Q[nvar - 1, i] - 0.5 * m2 / Q[0, i]
        target = max(0.5 * e0 * n / Q[0, i], 1.5 * n * floor_t * T_mean)
        need = max(target - e[i], 0.0)
        pool = 0.0
        for a in range(d):
            pool += avail[plus[a, i]]
        for a in range(d):
            pool += avail[minus[a, i]]
        if 0.5 * pool >= need:
            frac[i] = need / (pool if pool > 0.0 else 1.0)
            count += 1
    out[:, :] = Qs
    if count == 0:
        return 0
    E = out[nvar - 1]
    for side in range(2):  # the donors in the reference's order: plus[0..d-1], then minus[0..d-1]
        for a in range(d):
            nb = plus[a] if side == 0 else minus[a]
            for i in range(N):  # from donor nb[i], a neighbour of cell i
                E[nb[i]] -= frac[i] * avail[nb[i]]
            for i in range(N):
                E[i] += frac[i] * avail[nb[i]]
    return count
