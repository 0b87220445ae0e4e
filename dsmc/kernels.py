"""Compiled (numba) collision stage of the DSMC: candidates drawn, accepted and collided in one loop.

Code units ``m = sigma = k_B = 1``; ``v`` has shape ``(3, N)``, ``x`` shape ``(d, N)`` (the
resolved axes), as everywhere in :mod:`dsmc`.  Particles are kept **sorted by collision cell**
(:func:`stream_and_sort`): cell ``c`` holds particles ``start[c] .. start[c] + count[c] - 1``,
so a cell's particles and its neighbours' lie close in memory.

Per-cell majorants.  Candidates are drawn cell by cell, a Poisson number per cell with the
cell's own bound instead of one bound for the box:

* **enskog** (eq. 34, section 4): particle ``i`` uniform in cell ``c``, a direction ``w``
  uniform on the sphere, the partner ``j`` uniform in the collision cell of the contact point
  ``x_i - sigma w``; accepted with probability
  ``chi(n_bar at x_i - sigma w/2) n_cell(j) Theta(-g.w) |g.w| / B_c`` (``j == i`` refused).
  The bound ``B_c = (chi)_nb (n_cell)_nb (vmax_c + (vmax)_nb)`` takes the maxima over the
  neighbourhood within ``sigma`` of cell ``c`` (computed on the coarser output grid,
  :func:`neighbourhood_max`); the candidate rate of a particle of cell ``c`` is ``2 pi B_c``
  (:func:`enskog_stage_threaded`).  What the engine calls, :func:`enskog_stage`, draws ``(i, w)``
  from a velocity-aware bound of the same rate density and sums the partner cell exactly (the
  block comment above it).
* **ntc** (Bird, dilute; also the homogeneous 0D scene, where it is the same law as enskog):
  the partner is uniform among the *other* particles of ``i``'s cell, rate per particle
  ``(pi/2) chi_c (count_c - 1) w g_c`` with ``g_c = 2 vmax_c``, acceptance ``|g| / g_c`` and the
  contact direction from ``p(s) ~ g^.s`` (``s = (g^ + w)/|g^ + w|``).

Within a step the cells are visited in order and each candidate sees the velocities current at
its turn (a particle can collide several times per step).  The candidates' order differs from
the numpy reference (:mod:`dsmc.spatial`, i.i.d. over the box), so the two paths agree
statistically, not bitwise (``tests/test_dsmc_engine.py``).  The random numbers come from a
xoshiro256+ stream whose state the caller draws from its numpy Generator at each call
(:func:`seed_state`): a run is a deterministic function of the scene's seed, and a restart from
a checkpoint (which holds the Generator's state) continues it bit for bit.

Collisional transfer is accumulated in the loop into ``coll_sums`` (9 rows per output cell,
unscaled, :func:`dsmc.sampling.collision_sums` gives the same rows from recorded collisions):
rows 0-5 ``sum -f s_p s_q`` (xx yy zz xy xz yz), rows 6-8 ``sum -f s_q (G.s)``, each shared half
and half between the output cells of the two partners (``f = (1 + alpha)/2 g.s``, ``G`` the
pre-collision centre-of-mass velocity).

Threaded stages (what the scene engine calls; the serial ``ntc_stage`` and ``stream_and_sort`` stay
as the single-stream references of the tests; the numpy path, dsmc.collisions, is the readable one):

* :func:`homogeneous_stage` (0D scene): the particles are split into contiguous groups of
  ``HOMOGENEOUS_GROUP`` (32768: 768 KiB of velocities, in L2), regrouped at random about once per
  collision per particle; NTC within each group with each particle's one-cell collision rate; groups
  on separate threads.  Cache locality is what pays here (the one-cell stage's random pairs over a
  24 MB array left the cache at N = 1e6).
* the dilute step (what ``SceneDSMC._step_ntc`` calls): :func:`stream_counts`, :func:`stream_sort_planned`
  (streaming fused into the counting sort) and :func:`ntc_stage_next` (within-cell NTC threaded over chunks
  of cells, which also counts the next step's cells: :class:`StreamPlan`); bitwise the two-stage step
  ``stream_and_sort_threaded`` + :func:`ntc_cells_stage`, which stays as the reference of the tests;
* :func:`enskog_stage_threaded`: contact-point partners, cells cut into strips along the slowest axis
  at least ``2 ceil(sigma/dx) + subcells + 1`` rows high, two colours run one after the other.
* :func:`enskog_stage` (what the engine calls): the same law with velocity-aware bounds over the output
  cells within sigma and the partner cell summed exactly (~10 candidates per collision instead of ~40 at
  2.4 particles per cell; block comment above it); strips ``(4 ceil(sigma/dx_out) + 2) subcells + 1`` rows;
  its per-step arrays in an :class:`EnskogWork` the caller keeps.  The engine's Enskog step streams and sorts
  with :func:`stream_counts` and :func:`stream_sort_planned` as the dilute step does (its collision pass
  makes no counts for the next step: they are counted at the start of each step).
* :func:`stream_and_sort_threaded`: the counting sort over particle chunks, bitwise the serial one (the
  reference of the tests; the engine's steps use :func:`stream_sort_planned`, bitwise the same sort).

Below ``THREAD_MIN_PARTICLES`` particles they run on one thread.  Results do not depend on the number
of threads (each unit of work has its own random state, :func:`unit_states`); benchmarks in
docs/dsmc.md ("Performance").
"""
from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit, prange

from granhydro import closures as _closures

__all__ = ["stream_and_sort", "cell_vmax", "neighbourhood_max", "ntc_stage", "seed_state", "warm_up",
           "homogeneous_stage", "ntc_cells_stage", "stream_and_sort_threaded", "enskog_stage_threaded",
           "unit_states", "THREAD_MIN_PARTICLES", "set_threads", "HOMOGENEOUS_GROUP", "enskog_stage",
           "StreamPlan", "stream_counts", "stream_sort_planned", "ntc_stage_next", "EnskogWork",
           "smoothed_cells", "box_mean"]

#: particles per group of the homogeneous scene's threaded stage (3 x 8 x 32768 B = 768 KiB: in L2)
HOMOGENEOUS_GROUP = 32768

_PAIRS_P = (0, 1, 2, 0, 0, 1)
_PAIRS_Q = (0, 1, 2, 1, 2, 2)

# --- random numbers: xoshiro256+ (Blackman & Vigna), state = 4 uint64 drawn from the caller's
# numpy Generator at each call (numba's own np.random costs ~18 ns a draw; this ~2 ns) ----------
_U = np.uint64


@njit(inline="always")
def _rotl(x, k):
    return (x << _U(k)) | (x >> _U(64 - k))


@njit(inline="always")
def _uniform(s):
    """A double in [0, 1) from the top 53 bits of xoshiro256+ (state ``s`` advanced in place)."""
    s0, s1, s2, s3 = s[0], s[1], s[2], s[3]
    r = s0 + s3
    t = s1 << _U(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = _rotl(s3, 45)
    s[0], s[1], s[2], s[3] = s0, s1, s2, s3
    return float(r >> _U(11)) * (1.0 / 9007199254740992.0)


@njit(inline="always")
def _pick(s, n):
    """A uniform index in ``[0, n)`` (``u n`` floored, clamped to ``n - 1`` against rounding up)."""
    k = int(_uniform(s) * n)
    if k >= n:
        k = n - 1
    return k


@njit(inline="always")
def _poisson(s, lam):
    """Poisson(lam): multiplication of uniforms for lam < 30, else numba's exact sampler (seeded from ``s``)."""
    if lam < 30.0:
        L = math.exp(-lam)
        k = 0
        p = _uniform(s)
        while p > L:
            k += 1
            p *= _uniform(s)
        return k
    np.random.seed(int(s[0] >> _U(33)))
    _uniform(s)
    return np.random.poisson(lam)


@njit(inline="always")
def _marsaglia(s):
    """``(a, b, q, r)``: a point uniform in the unit disc (``q = a^2 + b^2 < 1``) and ``r = 2 sqrt(1 - q)``; then
    ``(a r, b r, 1 - 2 q)`` is a unit vector uniform on the sphere (Marsaglia 1972: no trigonometry)."""
    while True:
        a = 2.0 * _uniform(s) - 1.0
        b = 2.0 * _uniform(s) - 1.0
        q = a * a + b * b
        if q < 1.0:
            break
    return a, b, q, 2.0 * math.sqrt(1.0 - q)


@njit(inline="always")
def _direction(s, w):
    """A unit vector uniform on the sphere into ``w`` (:func:`_marsaglia`)."""
    a, b, q, r = _marsaglia(s)
    w[0] = a * r
    w[1] = b * r
    w[2] = 1.0 - 2.0 * q


def _full_words(g: np.random.Generator, shape) -> np.ndarray:
    """xoshiro256+ states: uniform 64-bit words (the lowest bit of the first word set: never the all-zero state).

    The words must use all 64 bits.  States drawn below 2**63 (as here before) made the first output of every
    fresh state, ``s0 + s3``, the sum of two uniforms: a triangular first uniform (variance 1/24, not 1/12).
    The first candidate gap of every unit of work (a chunk of cells, every step) was then short, which raised
    the NTC collision rate by 1.2 % with 8 cells per chunk and by 2 % with one (tests/test_dsmc_kernels.py)."""
    st = g.integers(0, 2**64, size=shape, dtype=np.uint64, endpoint=False)
    st[..., 0] |= np.uint64(1)
    return st


def seed_state(rng: np.random.Generator) -> np.ndarray:
    """A fresh xoshiro256+ state (4 uint64, :func:`_full_words`) from ``rng``: one per kernel call."""
    return _full_words(rng, 4)


@njit(inline="always")
def _wrap(xa, L):
    """``xa`` wrapped into [0, L)."""
    if xa >= L or xa < 0.0:
        xa -= L * math.floor(xa / L)
        if xa >= L:  # round-off at the edge
            xa = 0.0
    return xa


@njit(inline="always")
def _cell1(xa, inv, n):
    """Cell index along one periodic axis of a point at most one box length outside [0, L)."""
    i = int(math.floor(xa * inv))
    if i < 0:
        i += n
    elif i >= n:
        i -= n
    return i


@njit(inline="always")
def _cell_at(x, i, f, w0, w1, w2, inv_dx, shape, d):
    """The flat collision cell (x fastest) of the point ``x_i - f w`` in ``d`` periodic dimensions (the first ``d``
    components of ``w`` used; ``f |w|`` less than a box length; ``f = 1``: the contact point, ``0.5``: the midpoint)."""
    c = _cell1(x[0, i] - f * w0, inv_dx[0], shape[0])
    if d > 1:
        c += shape[0] * _cell1(x[1, i] - f * w1, inv_dx[1], shape[1])
        if d > 2:
            c += shape[0] * shape[1] * _cell1(x[2, i] - f * w2, inv_dx[2], shape[2])
    return c


@njit(cache=True, nogil=True)
def stream_and_sort(x, v, dt, lengths, inv_dx, shape, x_out, v_out, cell_tmp, cell_out, count, start):
    """Free streaming ``x += v dt`` (periodic wrap), then a stable counting sort by collision cell.

    ``x``, ``v`` are not changed.  Writes the streamed, sorted positions and velocities to ``x_out``/``v_out``, the sorted cell
    ids to ``cell_out`` and ``count``/``start`` per cell.  ``dt = 0``: sort only.  The cell of a
    point is ``floor(x_a * inv_dx_a) mod shape_a``, x fastest (as :meth:`dsmc.spatial.CellGrid.cell_of`).
    """
    d = x.shape[0]
    N = v.shape[1]
    for c in range(count.shape[0]):
        count[c] = 0
    for p in range(N):
        flat = 0
        stride = 1
        for a in range(d):
            xa = _wrap(x[a, p] + v[a, p] * dt, lengths[a])
            ia = int(xa * inv_dx[a])
            if ia >= shape[a]:
                ia = shape[a] - 1
            flat += stride * ia
            stride *= shape[a]
        cell_tmp[p] = flat
        count[flat] += 1
    s = 0
    for c in range(count.shape[0]):
        start[c] = s
        s += count[c]
    pos = start.copy()
    for p in range(N):
        c = cell_tmp[p]
        q = pos[c]
        pos[c] = q + 1
        cell_out[q] = c
        for a in range(d):
            x_out[a, q] = _wrap(x[a, p] + v[a, p] * dt, lengths[a])
        for k in range(3):
            v_out[k, q] = v[k, p]


@njit(cache=True, nogil=True)
def cell_vmax(v, start, count, out):
    """Largest speed in each cell of sorted particles (0 for an empty cell)."""
    for c in range(count.shape[0]):
        m = 0.0
        for p in range(start[c], start[c] + count[c]):
            s2 = v[0, p] * v[0, p] + v[1, p] * v[1, p] + v[2, p] * v[2, p]
            if s2 > m:
                m = s2
        out[c] = math.sqrt(m)


@njit(cache=True, nogil=True)
def _parent_max(values, parent, out):
    for c in range(out.shape[0]):
        out[c] = 0.0
    for c in range(values.shape[0]):
        p = parent[c]
        if values[c] > out[p]:
            out[p] = values[c]


def neighbourhood_max(values: np.ndarray, parent: np.ndarray, out_shape: tuple, out_dx: tuple) -> np.ndarray:
    """For each cell of the coarse (output) grid: the max of ``values`` (per fine cell) over the fine
    cells within ``sigma = 1`` of it (the coarse cells within ``ceil(1/dx)`` along each axis, periodic).

    ``out_shape == ()`` (homogeneous): the global max.
    """
    if not out_shape:
        return np.array([float(values.max()) if values.size else 0.0])
    coarse = np.empty(int(np.prod(out_shape)))
    _parent_max(values, parent, coarse)
    a = coarse.reshape(tuple(reversed(out_shape)))  # x fastest: numpy axis d-1-a is scene axis a
    d = len(out_shape)
    for ax in range(d):
        n = out_shape[ax]
        R = int(math.ceil(1.0 / out_dx[ax] - 1e-12))
        npax = d - 1 - ax
        if 2 * R + 1 >= n:
            a = np.broadcast_to(a.max(axis=npax, keepdims=True), a.shape).copy()
            continue
        b = a.copy()
        for off in range(1, R + 1):
            np.maximum(b, np.roll(a, off, axis=npax), out=b)
            np.maximum(b, np.roll(a, -off, axis=npax), out=b)
        a = b
    return a.reshape(-1)


@njit(cache=True, nogil=True)
def ntc_stage(rs, v, start, count, chi_cell, w_coll, vmax_cell, dt, alpha, parent, coll_sums, record):
    """Within-cell candidates (NTC, kernel directions) with per-cell bounds ``g_c = 2 vmax_c``
    (raised during the step when a collision makes a faster particle, in cells of < 1e4 candidates).

    Returns ``(candidates, accepted, violations, energy_lost, max_speed2, omega_max)``.
    ``record``: collisional transfer into ``coll_sums`` (the homogeneous Enskog scene; the partners
    share a cell, so both halves go to the same output cell).
    """
    h = 0.5 * (1.0 + alpha)
    e_coef = 0.25 * (1.0 - alpha * alpha)
    cand = 0
    acc = 0
    viol = 0
    energy = 0.0
    vmax2 = 0.0
    omax = 0.0
    maxc = 0
    for c in range(count.shape[0]):
        if count[c] > maxc:
            maxc = count[c]
    w = np.empty(3)
    u = np.empty((maxc, 3))  # the cell's velocities, one row per particle (one cache line a pair side)
    for c in range(count.shape[0]):
        Nc = count[c]
        if Nc < 2:
            continue
        gc = 2.0 * vmax_cell[c]
        if gc <= 0.0:
            continue
        om = 4.0 * math.pi * chi_cell[c] * Nc * w_coll * gc * dt
        if om > omax:
            omax = om
        rate_coef = 0.5 * math.pi * Nc * chi_cell[c] * (Nc - 1) * w_coll  # candidates per unit time per g_c
        # small cells: candidate times drawn one by one (exponential gaps), so the bound g_c can be
        # raised exactly when a collision produces a faster particle (no majorant violation);
        # a huge cell (the homogeneous scene) draws its Poisson count at once (its bound has slack)
        adaptive = rate_coef * gc * dt < 1e4
        m = 0 if adaptive else _poisson(rs, rate_coef * gc * dt)
        vloc2 = vmax_cell[c] * vmax_cell[c]
        tau = 0.0
        n_done = 0
        s0 = start[c]
        for k in range(Nc):
            u[k, 0] = v[0, s0 + k]
            u[k, 1] = v[1, s0 + k]
            u[k, 2] = v[2, s0 + k]
        gc2 = gc * gc
        while True:
            if adaptive:
                tau -= math.log(1.0 - _uniform(rs)) / (rate_coef * gc)
                if tau > dt:
                    break
            else:
                if n_done >= m:
                    break
                n_done += 1
            cand += 1
            k = _pick(rs, Nc)
            kk = _pick(rs, Nc - 1)
            if kk >= k:
                kk += 1
            i = k
            j = kk
            g0 = u[i, 0] - u[j, 0]
            g1 = u[i, 1] - u[j, 1]
            g2 = u[i, 2] - u[j, 2]
            gg = g0 * g0 + g1 * g1 + g2 * g2
            if gg > gc2:
                viol += 1
            t = _uniform(rs) * gc
            if not (t * t < gg):
                continue
            _direction(rs, w)
            gn = math.sqrt(gg)
            inv = 1.0 / (gn if gn > 0.0 else 1.0)
            s0_ = g0 * inv + w[0]
            s1_ = g1 * inv + w[1]
            s2_ = g2 * inv + w[2]
            sn = math.sqrt(s0_ * s0_ + s1_ * s1_ + s2_ * s2_)
            inv = 1.0 / (sn if sn > 0.0 else 1.0)
            s0_ *= inv
            s1_ *= inv
            s2_ *= inv
            gs = g0 * s0_ + g1 * s1_ + g2 * s2_
            f = h * gs
            if record:
                G0 = 0.5 * (u[i, 0] + u[j, 0])
                G1 = 0.5 * (u[i, 1] + u[j, 1])
                G2 = 0.5 * (u[i, 2] + u[j, 2])
            na0 = u[i, 0] - f * s0_
            na1 = u[i, 1] - f * s1_
            na2 = u[i, 2] - f * s2_
            nb0 = u[j, 0] + f * s0_
            nb1 = u[j, 1] + f * s1_
            nb2 = u[j, 2] + f * s2_
            u[i, 0] = na0
            u[i, 1] = na1
            u[i, 2] = na2
            u[j, 0] = nb0
            u[j, 1] = nb1
            u[j, 2] = nb2
            sa = na0 * na0 + na1 * na1 + na2 * na2
            sb = nb0 * nb0 + nb1 * nb1 + nb2 * nb2
            if sa > vmax2:
                vmax2 = sa
            if sb > vmax2:
                vmax2 = sb
            if adaptive and (sa > vloc2 or sb > vloc2):  # a faster particle: raise the cell's bound
                vloc2 = max(sa, sb)
                gc = 2.0 * math.sqrt(vloc2)
                gc2 = gc * gc
            acc += 1
            energy += e_coef * gs * gs
            if record:
                s = (s0_, s1_, s2_)
                Gs = G0 * s0_ + G1 * s1_ + G2 * s2_
                ca = parent[c]
                for r in range(6):
                    coll_sums[r, ca] += -f * s[_PAIRS_P[r]] * s[_PAIRS_Q[r]]
                for q in range(3):
                    coll_sums[6 + q, ca] += -f * s[q] * Gs
        for k in range(Nc):
            v[0, s0 + k] = u[k, 0]
            v[1, s0 + k] = u[k, 1]
            v[2, s0 + k] = u[k, 2]
    return cand, acc, viol, energy, vmax2, omax


# --- threaded stages ------------------------------------------------------------------------------
# Each unit of work (a group of the homogeneous scene, a chunk of collision cells, a strip of one colour,
# a chunk of the regrouping sort) draws from its own xoshiro256+ state: row k of ``unit_states(base, n)``,
# 4 words drawn from a numpy Generator seeded with the step's base state.  The result is a function of
# the base state only, the same for any number of threads (numba's ``prange``; ``set_threads``), and the
# per-unit counters are reduced in unit order.  (States made by hashing (base, k) with SplitMix64 were
# tried first: one fresh hashed state per cell and step biased the dilute shear-mode rate by -10 %,
# tests/test_dsmc_scenes.py; the Generator's states do not.)


def unit_states(base, n: int) -> np.ndarray:
    """``n`` independent xoshiro256+ states (rows of 4 uint64, :func:`_full_words`) from the base state ``base``."""
    g = np.random.default_rng(np.asarray(base, dtype=np.uint64))
    return _full_words(g, (max(int(n), 1), 4))


@njit(inline="always")
def _record_transfer(coll_sums, ca, cb, f, w0, w1, w2, Gs):
    """Add one Enskog collision's collisional transfer (stress rows 0-5: xx yy zz xy xz yz; heat rows 6-8) to the
    output cells ``ca`` and ``cb`` of its two particles, half each (``f``: the impulse factor along ``w``)."""
    fh = -0.5 * f
    p0 = fh * w0 * w0
    p1 = fh * w1 * w1
    p2 = fh * w2 * w2
    p3 = fh * w0 * w1
    p4 = fh * w0 * w2
    p5 = fh * w1 * w2
    q0 = fh * w0 * Gs
    q1 = fh * w1 * Gs
    q2 = fh * w2 * Gs
    for cc in (ca, cb):
        coll_sums[0, cc] += p0
        coll_sums[1, cc] += p1
        coll_sums[2, cc] += p2
        coll_sums[3, cc] += p3
        coll_sums[4, cc] += p4
        coll_sums[5, cc] += p5
        coll_sums[6, cc] += q0
        coll_sums[7, cc] += q1
        coll_sums[8, cc] += q2


@njit(inline="always")
def _collide_pair(v0, v1, v2, i, j, f, s0, s1, s2):
    """Eq. (2) on the pair ``(i, j)`` of the velocity rows ``v0, v1, v2`` (in place): ``v_i -= f s``,
    ``v_j += f s`` with ``f = (1 + alpha)/2 g.s``; returns the new ``(|v_i|^2, |v_j|^2)``."""
    na0 = v0[i] - f * s0
    na1 = v1[i] - f * s1
    na2 = v2[i] - f * s2
    nb0 = v0[j] + f * s0
    nb1 = v1[j] + f * s1
    nb2 = v2[j] + f * s2
    v0[i] = na0
    v1[i] = na1
    v2[i] = na2
    v0[j] = nb0
    v1[j] = nb1
    v2[j] = nb2
    return na0 * na0 + na1 * na1 + na2 * na2, nb0 * nb0 + nb1 * nb1 + nb2 * nb2


@njit(nogil=True, cache=True)
def _ntc_block(rs, v, s0, Nc, gc, rate_coef, dt, h, e_coef, rows, col, record, out):
    """NTC candidates among particles ``s0 .. s0 + Nc - 1`` of ``v`` (in place), candidate times drawn one
    by one at rate ``rate_coef g_c`` with ``g_c = 2 max|v|`` raised exactly whenever a collision makes a
    faster particle (no majorant violation by construction).  Adds (candidates, accepted, violations,
    energy lost) to ``out[0:4]`` and raises ``out[4]`` (max speed^2); transfer into ``rows[:, col]``.
    """
    cand = 0
    acc = 0
    viol = 0
    energy = 0.0
    vmax2 = out[4]
    vloc2 = 0.25 * gc * gc
    gc2 = gc * gc
    tau = 0.0
    v0 = v[0]
    v1 = v[1]
    v2 = v[2]
    while True:
        tau -= math.log(1.0 - _uniform(rs)) / (rate_coef * gc)
        if tau > dt:
            break
        cand += 1
        i = s0 + _pick(rs, Nc)
        kk = _pick(rs, Nc - 1)
        j = s0 + kk
        if j >= i:
            j += 1
        g0 = v0[i] - v0[j]
        g1 = v1[i] - v1[j]
        g2 = v2[i] - v2[j]
        gg = g0 * g0 + g1 * g1 + g2 * g2
        if gg > gc2:
            viol += 1
        t = _uniform(rs) * gc
        if not (t * t < gg):
            continue
        # contact direction from p(s) ~ g^.s: s = (g^ + w)/|g^ + w|, w uniform on the sphere (Marsaglia)
        a, b, q, r2 = _marsaglia(rs)
        gn = math.sqrt(gg)
        inv = 1.0 / (gn if gn > 0.0 else 1.0)
        s0_ = g0 * inv + a * r2
        s1_ = g1 * inv + b * r2
        s2_ = g2 * inv + (1.0 - 2.0 * q)
        sn = math.sqrt(s0_ * s0_ + s1_ * s1_ + s2_ * s2_)
        inv = 1.0 / (sn if sn > 0.0 else 1.0)
        s0_ *= inv
        s1_ *= inv
        s2_ *= inv
        gs = g0 * s0_ + g1 * s1_ + g2 * s2_
        f = h * gs
        if record:
            Gs = 0.5 * ((v0[i] + v0[j]) * s0_ + (v1[i] + v1[j]) * s1_ + (v2[i] + v2[j]) * s2_)
        sa, sb = _collide_pair(v0, v1, v2, i, j, f, s0_, s1_, s2_)
        if sa > vmax2:
            vmax2 = sa
        if sb > vmax2:
            vmax2 = sb
        if sa > vloc2 or sb > vloc2:  # a faster particle: raise the bound (exact: the process is memoryless)
            vloc2 = max(sa, sb)
            gc = 2.0 * math.sqrt(vloc2)
            gc2 = gc * gc
        acc += 1
        energy += e_coef * gs * gs
        if record:
            rows[0, col] -= f * s0_ * s0_
            rows[1, col] -= f * s1_ * s1_
            rows[2, col] -= f * s2_ * s2_
            rows[3, col] -= f * s0_ * s1_
            rows[4, col] -= f * s0_ * s2_
            rows[5, col] -= f * s1_ * s2_
            rows[6, col] -= f * s0_ * Gs
            rows[7, col] -= f * s1_ * Gs
            rows[8, col] -= f * s2_ * Gs
    out[0] += cand
    out[1] += acc
    out[2] += viol
    out[3] += energy
    out[4] = vmax2


@njit(inline="always")
def _block_vmax(v, s0, Nc):
    m = 0.0
    for p in range(s0, s0 + Nc):
        s2 = v[0, p] * v[0, p] + v[1, p] * v[1, p] + v[2, p] * v[2, p]
        if s2 > m:
            m = s2
    return math.sqrt(m)


#: particle chunks of the regrouping sort (fixed, so that the result does not depend on threads)
SORT_CHUNKS = 8
#: below this many particles the threaded stages run on one thread (a parallel launch costs more than it
#: saves there, and far more on an oversubscribed machine); the results are the same either way
THREAD_MIN_PARTICLES = 200_000


class _Threads:
    """Context: one thread for a stage of fewer than ``THREAD_MIN_PARTICLES`` particles, else numba's setting."""

    def __init__(self, n_particles: int):
        self.small = n_particles < THREAD_MIN_PARTICLES

    def __enter__(self):
        self.saved = numba.get_num_threads()
        if self.small and self.saved > 1:
            numba.set_num_threads(1)
        return numba.get_num_threads()

    def __exit__(self, *exc):
        if numba.get_num_threads() != self.saved:
            numba.set_num_threads(self.saved)
        return False



@njit(cache=True, nogil=True, parallel=True)
def _regroup(states, v, v_tmp, label, G):
    """A random regrouping of the particles of the homogeneous scene: each particle gets a uniform label
    in ``[0, G)`` (sub-streams per particle chunk); a stable counting sort by label writes ``v_tmp``
    (``label`` then holds each particle's new position)."""
    N = v.shape[1]
    nch = SORT_CHUNKS
    hist = np.zeros((nch, G), dtype=np.int64)
    for ch in prange(nch):
        rs = states[ch]
        for p in range(ch * N // nch, (ch + 1) * N // nch):
            g = _pick(rs, G)
            label[p] = g
            hist[ch, g] += 1
    pos = np.empty((nch, G), dtype=np.int64)
    s = 0
    for g in range(G):
        for ch in range(nch):
            pos[ch, g] = s
            s += hist[ch, g]
    for ch in prange(nch):
        for p in range(ch * N // nch, (ch + 1) * N // nch):
            g = label[p]
            q = pos[ch, g]
            pos[ch, g] = q + 1
            label[p] = q
    for k in range(3):  # one component at a time: G write streams, not 3 G
        vk = v[k]
        tk = v_tmp[k]
        for ch in prange(nch):
            for p in range(ch * N // nch, (ch + 1) * N // nch):
                tk[label[p]] = vk[p]


@njit(cache=True, nogil=True, parallel=True)
def _groups_ntc(states, v, src, copy, G, chi, dens, dt, alpha, rows, record, stats):
    N = v.shape[1]
    h = 0.5 * (1.0 + alpha)
    e_coef = 0.25 * (1.0 - alpha * alpha)
    for g in prange(G):
        rs = states[g]
        s0 = g * N // G
        Nc = (g + 1) * N // G - s0
        if copy:  # the regrouped block into v (it stays in the cache for the collisions)
            for k in range(3):
                for p in range(s0, s0 + Nc):
                    v[k, p] = src[k, p]
        if Nc < 2:
            continue
        gc = 2.0 * _block_vmax(v, s0, Nc)
        if gc <= 0.0:
            continue
        # each particle keeps the one-cell rate: partner density (N - 1) w_coll, spread over Nc - 1 partners
        rate_coef = 0.5 * math.pi * Nc * chi * dens
        stats[g, 5] = 4.0 * math.pi * chi * dens * gc * dt
        _ntc_block(rs, v, s0, Nc, gc, rate_coef, dt, h, e_coef, rows, g, record, stats[g])


def homogeneous_stage(base, v, v_tmp, label, group_size, regroup, chi, w_coll, dt, alpha, coll_sums, record):
    """The collision step of the homogeneous (0D) scene, threaded over groups of particles.

    The ``N`` particles (``v``, in place) are split into ``G = max(1, N // group_size)`` contiguous
    groups of equal size (+-1); with ``regroup`` they are first shuffled into new random groups
    (:func:`_regroup`, ``v_tmp`` and ``label`` scratch of ``(3, N)`` and ``N``).  Within a group the
    NTC process of :func:`ntc_stage` runs with each particle's one-cell collision rate (partner density
    ``(N - 1) w_coll``, ``w_coll = n / N``), its partner uniform among the other particles of its
    group: every particle's collision rate, the law of its partner's velocity and of the contact
    direction are those of the one-cell process; only pairs in different groups cannot collide before the
    next regrouping (correlations of order 1/group size, tests/test_dsmc_kernels.py).  Groups fit in the
    L2 cache and run on separate threads.  Returns ``(candidates, accepted, violations, energy_lost,
    max_speed2, omega_max)``; collisional transfer (``record``) into ``coll_sums[:, 0]``.
    """
    N = v.shape[1]
    G = max(1, N // max(int(group_size), 2))
    copy = bool(regroup and G > 1)
    rows = np.zeros((9, G))
    stats = np.zeros((G, 6))
    states = unit_states(base, G + SORT_CHUNKS)
    with _Threads(N):
        if copy:
            _regroup(states[G:], v, v_tmp, label, G)
        _groups_ntc(states, v, v_tmp, copy, G, float(chi), float(w_coll) * (N - 1), float(dt), float(alpha), rows,
                    bool(record), stats)
    if record:
        coll_sums[:, 0] += rows.sum(axis=1)
    tot = stats.sum(axis=0)
    return (int(tot[0]), int(tot[1]), int(tot[2]), float(tot[3]), float(stats[:, 4].max()), float(stats[:, 5].max()))


@njit(cache=True, nogil=True, parallel=True)
def _cells_ntc(states, v, start, count, chi_cell, w_coll, dt, alpha, nchunk, stats, vmax_out):
    nc = count.shape[0]
    h = 0.5 * (1.0 + alpha)
    e_coef = 0.25 * (1.0 - alpha * alpha)
    rows = np.zeros((9, 1))
    for k in prange(nchunk):
        rs = states[k]
        st = stats[k]
        for c in range(k * nc // nchunk, (k + 1) * nc // nchunk):
            Nc = count[c]
            if Nc == 0:
                vmax_out[c] = 0.0
                continue
            vm = _block_vmax(v, start[c], Nc)
            vmax_out[c] = vm
            if Nc < 2 or vm <= 0.0:
                continue
            gc = 2.0 * vm
            om = 4.0 * math.pi * chi_cell[c] * Nc * w_coll * gc * dt
            if om > st[5]:
                st[5] = om
            rate_coef = 0.5 * math.pi * Nc * chi_cell[c] * (Nc - 1) * w_coll
            _ntc_block(rs, v, start[c], Nc, gc, rate_coef, dt, h, e_coef, rows, 0, False, st)


def ntc_cells_stage(base, v, start, count, chi_cell, w_coll, dt, alpha, vmax_out=None):
    """Within-cell NTC (the law of :func:`ntc_stage`, no collisional transfer) threaded over chunks of
    cells; the cell maxima of the speed are taken inside (into ``vmax_out`` if given).  Returns
    ``(candidates, accepted, violations, energy_lost, max_speed2, omega_max)``."""
    nc = count.shape[0]
    nchunk = max(1, min(nc, 256))
    stats = np.zeros((nchunk, 6))
    if vmax_out is None:
        vmax_out = np.empty(nc)
    with _Threads(v.shape[1]):
        _cells_ntc(unit_states(base, nchunk), v, start, count, chi_cell, float(w_coll), float(dt), float(alpha), nchunk,
                   stats, vmax_out)
    tot = stats.sum(axis=0)
    return (int(tot[0]), int(tot[1]), int(tot[2]), float(tot[3]), float(stats[:, 4].max()), float(stats[:, 5].max()))


def stream_and_sort_threaded(x, v, dt, lengths, inv_dx, shape, x_out, v_out, cell_tmp, cell_out, count, start):
    """:func:`stream_and_sort` threaded over one particle chunk per thread (same arguments, bitwise the
    same result for any number of threads: within a cell the particles keep their order)."""
    with _Threads(v.shape[1]) as threads:
        _stream_sort_chunks(x, v, float(dt), lengths, inv_dx, shape, x_out, v_out, cell_tmp, cell_out, count, start,
                            threads)


@njit(cache=True, nogil=True, parallel=True)
def _stream_sort_chunks(x, v, dt, lengths, inv_dx, shape, x_out, v_out, cell_tmp, cell_out, count, start, nch):
    d = x.shape[0]
    N = v.shape[1]
    nc = count.shape[0]
    hist = np.zeros((nch, nc), dtype=np.int32)
    for ch in prange(nch):
        hk = hist[ch]
        for p in range(ch * N // nch, (ch + 1) * N // nch):
            flat = 0
            stride = 1
            for a in range(d):
                xa = _wrap(x[a, p] + v[a, p] * dt, lengths[a])
                ia = int(xa * inv_dx[a])
                if ia >= shape[a]:
                    ia = shape[a] - 1
                flat += stride * ia
                stride *= shape[a]
            cell_tmp[p] = flat
            hk[flat] += 1
    nb = 64 if nc >= 4096 else 1  # cell blocks of the parallel prefix sum
    btot = np.zeros(nb, dtype=np.int64)
    for b in prange(nb):
        t = 0
        for c in range(b * nc // nb, (b + 1) * nc // nb):
            k = 0
            for ch in range(nch):
                k += hist[ch, c]
            count[c] = k
            t += k
        btot[b] = t
    boff = np.empty(nb, dtype=np.int64)
    s = 0
    for b in range(nb):
        boff[b] = s
        s += btot[b]
    pos = np.empty((nch, nc), dtype=np.int64)
    for b in prange(nb):
        s = boff[b]
        for c in range(b * nc // nb, (b + 1) * nc // nb):
            start[c] = s
            for ch in range(nch):
                pos[ch, c] = s
                s += hist[ch, c]
    for ch in prange(nch):
        pk = pos[ch]
        for p in range(ch * N // nch, (ch + 1) * N // nch):
            c = cell_tmp[p]
            q = pk[c]
            pk[c] = q + 1
            cell_out[q] = c
            for a in range(d):
                x_out[a, q] = _wrap(x[a, p] + v[a, p] * dt, lengths[a])
            for k in range(3):
                v_out[k, q] = v[k, p]


# --- the dilute step: streaming fused into the sort, the next step's cell counts fused into the collisions --
# The dilute (NTC) step of the scene engine.  Per step: (1) the counts of the streamed particles per cell,
# (2) a stable counting sort that streams while it scatters (x_out = wrap(x + v dt), v_out = v, in cell
# order), (3) NTC cell by cell; while a cell's particles are in the cache after their collisions, the
# collision stage also counts the cells they will stream into at the next step (the next step's (1),
# given its dt).  The counts are kept per particle chunk (one chunk per thread, ``StreamPlan``), and the
# sort checks them: every chunk must fill exactly the slots its counts promised, otherwise (positions or
# velocities changed between the steps, another dt or grid) the counts are recomputed from the particles
# and the sort redone, so the plan is a cache, never a state: the result is the stable counting sort of
# the streamed particles whatever the plan, and bitwise the same for any number of threads.


@njit(inline="always")
def _axis_cell(xa, va, dt, L, inv, n):
    """The streamed coordinate ``wrap(xa + va dt)`` and its cell along one axis (as :func:`stream_and_sort`)."""
    y = _wrap(xa + va * dt, L)
    i = int(y * inv)
    if i >= n:
        i = n - 1
    return y, i


@njit(nogil=True, cache=True)
def _count_chunk(x, v, dt, lengths, inv_dx, shape, p0, p1, hk):
    """Cell counts of the streamed particles ``p0 .. p1 - 1`` added to ``hk``."""
    d = x.shape[0]
    j1 = min(1, d - 1)  # the rows of axes 1 and 2 (axis 0 again where the scene has fewer: never read)
    j2 = min(2, d - 1)
    x0, v0, x1, v1, x2, v2 = x[0], v[0], x[j1], v[j1], x[j2], v[j2]
    L0, L1, L2 = lengths[0], lengths[j1], lengths[j2]
    i0, i1, i2 = inv_dx[0], inv_dx[j1], inv_dx[j2]
    n0, n1, n2 = shape[0], shape[j1], shape[j2]
    for p in range(p0, p1):
        _, c = _axis_cell(x0[p], v0[p], dt, L0, i0, n0)
        if d > 1:
            _, c1 = _axis_cell(x1[p], v1[p], dt, L1, i1, n1)
            c += n0 * c1
            if d > 2:
                _, c2 = _axis_cell(x2[p], v2[p], dt, L2, i2, n2)
                c += n0 * n1 * c2
        hk[c] += 1


@njit(cache=True, nogil=True, parallel=True)
def _count_chunks(x, v, dt, lengths, inv_dx, shape, bounds, hist):
    nch = hist.shape[0]
    for ch in prange(nch):
        hk = hist[ch]
        hk[:] = 0
        _count_chunk(x, v, dt, lengths, inv_dx, shape, bounds[ch], bounds[ch + 1], hk)


@njit(nogil=True, cache=True)
def _scatter_chunk(x, v, dt, lengths, inv_dx, shape, p0, p1, pk, x_out, v_out):
    """The streamed particles ``p0 .. p1 - 1`` into their slots ``pk[cell]`` (advanced); False when a slot
    falls outside the arrays (counts that do not belong to these particles)."""
    d = x.shape[0]
    N = v.shape[1]
    j1 = min(1, d - 1)  # as in _count_chunk
    j2 = min(2, d - 1)
    x0, x1, x2 = x[0], x[j1], x[j2]
    v0, v1, v2 = v[0], v[1], v[2]
    y0, y1, y2 = x_out[0], x_out[j1], x_out[j2]
    u0, u1, u2 = v_out[0], v_out[1], v_out[2]
    L0, L1, L2 = lengths[0], lengths[j1], lengths[j2]
    i0, i1, i2 = inv_dx[0], inv_dx[j1], inv_dx[j2]
    n0, n1, n2 = shape[0], shape[j1], shape[j2]
    ok = True
    for p in range(p0, p1):
        a0, c = _axis_cell(x0[p], v0[p], dt, L0, i0, n0)
        a1 = 0.0
        a2 = 0.0
        if d > 1:
            a1, c1 = _axis_cell(x1[p], v1[p], dt, L1, i1, n1)
            c += n0 * c1
            if d > 2:
                a2, c2 = _axis_cell(x2[p], v2[p], dt, L2, i2, n2)
                c += n0 * n1 * c2
        q = pk[c]
        pk[c] = q + 1
        if q >= N:
            ok = False
            continue
        y0[q] = a0
        if d > 1:
            y1[q] = a1
            if d > 2:
                y2[q] = a2
        u0[q] = v0[p]
        u1[q] = v1[p]
        u2[q] = v2[p]
    return ok


@njit(inline="always")
def _cell_blocks(nc):
    """Blocks of cells the O(cells) passes of a sort are cut into for the threads (one below 65536 cells)."""
    return 64 if nc >= 64 * 1024 else 1


@njit(cache=True, nogil=True, parallel=True)
def _planned_sort(x, v, dt, lengths, inv_dx, shape, bounds, hist, count, start, x_out, v_out):
    """Starts from ``count`` (the column sums of the per-chunk counts ``hist``), then the scatter; True when
    every chunk filled exactly the slots its counts gave it (the result is then the stable counting sort)."""
    nch, nc = hist.shape
    s = 0
    for c in range(nc):
        start[c] = s
        s += count[c]
    if s != v.shape[1]:
        return False
    # the chunk offsets and the final check are O(cells x chunks), over blocks of cells (three parallel regions)
    pos = np.empty((nch, nc), dtype=np.int64)
    nblk = _cell_blocks(nc)
    for b in prange(nblk):
        for c in range(b * nc // nblk, (b + 1) * nc // nblk):
            s = start[c]
            for ch in range(nch):
                pos[ch, c] = s
                s += hist[ch, c]
    fine = np.ones(nch, dtype=np.bool_)
    for ch in prange(nch):
        fine[ch] = _scatter_chunk(x, v, dt, lengths, inv_dx, shape, bounds[ch], bounds[ch + 1], pos[ch], x_out, v_out)
    if not fine.all():
        return False
    # every chunk filled exactly the slots its counts gave it, cell by cell
    good = np.ones(nblk, dtype=np.bool_)
    for b in prange(nblk):
        for c in range(b * nc // nblk, (b + 1) * nc // nblk):
            s = start[c]
            for ch in range(nch):
                s += hist[ch, c]
                if pos[ch, c] != s:
                    good[b] = False
    return bool(good.all())


@njit(nogil=True, cache=True)
def _ntc_chunk_next(rs, v, x, start, count, chi_cell, w_coll, dt, h, e_coef, c0, c1, st, want, dt_next, lengths,
                    inv_dx, shape, hk):
    """NTC in cells ``c0 .. c1 - 1`` (:func:`_ntc_block` with the cell's bound ``2 max|v|``, as
    :func:`ntc_cells_stage`), then (``want``) the cells their particles stream into over ``dt_next``, counted
    into ``hk`` (the chunk's particles are still in the cache)."""
    rows = np.zeros((9, 1))
    v0 = v[0]
    v1 = v[1]
    v2 = v[2]
    for c in range(c0, c1):
        Nc = count[c]
        if Nc < 2:
            continue
        s0 = start[c]
        m = 0.0
        for p in range(s0, s0 + Nc):
            s2 = v0[p] * v0[p] + v1[p] * v1[p] + v2[p] * v2[p]
            if s2 > m:
                m = s2
        if m <= 0.0:
            continue
        gc = 2.0 * math.sqrt(m)
        om = 4.0 * math.pi * chi_cell[c] * Nc * w_coll * gc * dt
        if om > st[5]:
            st[5] = om
        rate_coef = 0.5 * math.pi * Nc * chi_cell[c] * (Nc - 1) * w_coll
        _ntc_block(rs, v, s0, Nc, gc, rate_coef, dt, h, e_coef, rows, 0, False, st)
    if want and c1 > c0:
        p1 = start[c1 - 1] + count[c1 - 1]
        _count_chunk(x, v, dt_next, lengths, inv_dx, shape, start[c0], p1, hk)


@njit(cache=True, nogil=True, parallel=True)
def _cells_ntc_next(states, v, x, start, count, chi_cell, w_coll, dt, alpha, nchunk, stats, want, dt_next, lengths,
                    inv_dx, shape, hist, bounds):
    nc = count.shape[0]
    ng = hist.shape[0]
    h = 0.5 * (1.0 + alpha)
    e_coef = 0.25 * (1.0 - alpha * alpha)
    for t in prange(ng):
        k0 = t * nchunk // ng
        k1 = (t + 1) * nchunk // ng
        hk = hist[t]
        if want:
            hk[:] = 0
        bounds[t] = start[k0 * nc // nchunk]
        for k in range(k0, k1):
            _ntc_chunk_next(states[k], v, x, start, count, chi_cell, w_coll, dt, h, e_coef, k * nc // nchunk,
                            (k + 1) * nc // nchunk, stats[k], want, dt_next, lengths, inv_dx, shape, hk)
    bounds[ng] = v.shape[1]


#: the Carnahan-Starling chi of granhydro.closures, compiled (the same floats: basic operations only)
_chi_cs = njit(inline="always")(_closures._chi_cs)


@njit(cache=True, nogil=True, parallel=True)
def _relaxed_chunks(count, w_coll, n_bar, eps, n_out, nch):
    nc = count.shape[0]
    for ch in prange(nch):
        for c in range(ch * nc // nch, (ch + 1) * nc // nch):
            nb = n_bar[c]
            n_out[c] = nb + eps * (count[c] * w_coll - nb)


def smoothed_cells(count, w_coll: float, n_bar, eps: float, cs: bool, shape=None, h=None, periodic=None, work=None):
    """The step's smoothed cell densities: ``n = n_bar + eps (count w_coll - n_bar)`` (the floats of
    :meth:`dsmc.spatial.CellDensity.relaxed` of ``count * w_coll``); then the density chi sees, ``n_chi`` (with
    ``h``: :func:`box_mean` of ``n`` over the box of ``2 h + 1`` cells per axis of the grid ``shape``, wrapped on
    the ``periodic`` axes; else ``n`` itself), its ``phi = pi n_chi / 6`` and with ``cs`` the Carnahan-Starling
    ``chi(phi)`` (else ``None``: the caller evaluates its closure), in compiled passes.  ``work``: the box's
    buffers (:func:`box_mean`).  Returns ``(n, phi, chi, max phi)``; nothing is changed in place."""
    nc = count.shape[0]
    n_out = np.empty(nc)
    phi_out = np.empty(nc)
    boxed = h is not None and any(int(a) > 0 for a in h)
    chi_out = np.empty(nc if cs else 0)
    with _Threads(nc) as threads:
        part = np.empty(max(1, min(int(threads), nc)))
        _relaxed_chunks(count, float(w_coll), n_bar, float(eps), n_out, part.size)
        n_chi = box_mean(n_out, shape, h, periodic, work) if boxed else n_out
        _phi_chi_chunks(n_chi, bool(cs), phi_out, chi_out, part)
    return n_out, phi_out, (chi_out if cs else None), float(part.max()) if nc else -math.inf


@njit(cache=True, nogil=True, parallel=True)
def _phi_chi_chunks(n, cs, phi_out, chi_out, part):
    nc = n.shape[0]
    nch = part.shape[0]
    c6 = math.pi / 6.0
    for ch in prange(nch):
        m = -np.inf
        for c in range(ch * nc // nch, (ch + 1) * nc // nch):
            ph = c6 * n[c]
            phi_out[c] = ph
            if cs:
                chi_out[c] = _chi_cs(ph)
            if ph > m:
                m = ph
        part[ch] = m


@njit(cache=True, nogil=True, parallel=True)
def _box_x(src, dst, h, per):
    """:func:`_box_yz` along the last (fastest) index."""
    n2, n1, n0 = src.shape
    for r in prange(n2 * n1):
        i2 = r // n1
        i1 = r % n1
        if not per:  # walls: a symmetric box that shrinks near the ends (few cells: scalar)
            for i0 in range(n0):
                hh = min(h, i0, n0 - 1 - i0)
                acc = 0.0
                for j in range(-hh, hh + 1):
                    acc += src[i2, i1, i0 + j]
                dst[i2, i1, i0] = acc / (2 * hh + 1)
            continue
        for i0 in range(n0):
            dst[i2, i1, i0] = 0.0
        for j in range(-h, h + 1):
            lo = min(max(0, -j), n0)
            hi = max(min(n0, n0 - j), lo)
            for t in range(hi - lo):  # unsigned indices: no negative-index wrap test, so the loop vectorises
                dst[i2, i1, np.uint64(lo + t)] += src[i2, i1, np.uint64(lo + j + t)]
            for i0 in range(0, lo):
                dst[i2, i1, i0] += src[i2, i1, (i0 + j) % n0]
            for i0 in range(hi, n0):
                dst[i2, i1, i0] += src[i2, i1, (i0 + j) % n0]
        for i0 in range(n0):
            dst[i2, i1, i0] /= 2 * h + 1


@njit(cache=True, nogil=True, parallel=True)
def _box_yz(src, dst, axis, h, per):
    """``dst`` = the mean of ``src`` over ``2 h + 1`` cells along ``axis`` (1: the middle, 2: the first index of
    these (n2, n1, n0) arrays), wrapped (``per``), else symmetric and shrinking near the ends; the sums in the order
    of :func:`dsmc.spatial.box_mean` (from 0, the offsets ascending), whole rows at a time."""
    n2, n1, n0 = src.shape
    n = n1 if axis == 1 else n2
    for r in prange(n2 * n1):
        i2 = r // n1
        i1 = r % n1
        i = i1 if axis == 1 else i2
        hh = h if per else min(h, i, n - 1 - i)
        for i0 in range(n0):
            dst[i2, i1, i0] = 0.0
        for j in range(-hh, hh + 1):
            q = (i + j) % n
            if axis == 1:
                for i0 in range(n0):
                    dst[i2, i1, i0] += src[i2, q, i0]
            else:
                for i0 in range(n0):
                    dst[i2, i1, i0] += src[q, i1, i0]
        for i0 in range(n0):
            dst[i2, i1, i0] /= 2 * hh + 1


def box_mean(values, shape, h, periodic, work=None) -> np.ndarray:
    """Compiled :func:`dsmc.spatial.box_mean` (the same floats; parallel over rows).  ``work``: a list of two
    arrays of ``values``' size to reuse (filled in when empty; the result is then one of them), e.g. held by the
    engine between steps: fresh buffers cost page faults comparable to the passes themselves."""
    d = len(shape)
    dims = [int(shape[a]) if a < d else 1 for a in range(3)]
    # flat axis 0 fastest = C order (z, y, x); values are only read: the passes go values -> A -> B -> A
    src = np.ascontiguousarray(values, dtype=float).reshape(dims[2], dims[1], dims[0])
    bufs = work if work is not None else [None, None]
    k = 0
    with _Threads(src.size):
        for a in range(d):
            ha = int(h[a])
            if ha <= 0 or dims[a] == 1:
                continue
            if bufs[k] is None or bufs[k].size != src.size:
                bufs[k] = np.empty(src.size)
            dst = bufs[k].reshape(src.shape)
            if a == 0:
                _box_x(src, dst, ha, bool(periodic[a]))
            else:
                _box_yz(src, dst, a, ha, bool(periodic[a]))
            src, k = dst, 1 - k
    if src.base is values or src is values:
        return src.reshape(-1).copy()
    return src.reshape(-1)


class StreamPlan:
    """The cell counts of the next streaming, per particle chunk (``hist``, chunk ``k`` = particles
    ``bounds[k] .. bounds[k + 1] - 1``), for given particle arrays, ``dt`` and grid: a cache that
    :func:`stream_sort_planned` checks, so it can never change a result (see the section text)."""

    def __init__(self):
        self.clear()

    def clear(self) -> None:
        self.hist = self.bounds = self.x = self.v = None
        self.dt = None
        self.shape = None

    def matches(self, x, v, dt, shape) -> bool:
        return (self.hist is not None and self.x is x and self.v is v and self.dt == dt
                and self.shape == tuple(int(s) for s in shape))

    def set(self, x, v, dt, shape, hist, bounds) -> None:
        self.hist, self.bounds, self.x, self.v = hist, bounds, x, v
        self.dt = float(dt)
        self.shape = tuple(int(s) for s in shape)


def stream_counts(plan, x, v, dt, lengths, inv_dx, shape) -> np.ndarray:
    """Particles per collision cell after streaming ``x + v dt`` (periodic wrap; ``x``, ``v`` unchanged),
    from ``plan`` when it was made for these arrays, ``dt`` and grid, else counted now (into ``plan``)."""
    if not plan.matches(x, v, dt, shape):
        N = v.shape[1]
        nc = int(np.prod(shape))
        with _Threads(N) as threads:
            nch = max(1, min(int(threads), N))
            bounds = np.array([k * N // nch for k in range(nch + 1)], dtype=np.int64)
            hist = np.empty((nch, nc), dtype=np.int32)
            _count_chunks(x, v, float(dt), lengths, inv_dx, shape, bounds, hist)
        plan.set(x, v, dt, shape, hist, bounds)
    count = np.empty(plan.hist.shape[1], dtype=np.int64)
    with _Threads(count.size):
        _hist_total(plan.hist, count)
    return count


@njit(cache=True, nogil=True, parallel=True)
def _hist_total(hist, out):
    """``out = hist.sum(axis=0)`` over blocks of cells."""
    nch, nc = hist.shape
    nblk = _cell_blocks(nc)
    for b in prange(nblk):
        for c in range(b * nc // nblk, (b + 1) * nc // nblk):
            s = 0
            for ch in range(nch):
                s += hist[ch, c]
            out[c] = s


def stream_sort_planned(plan, x, v, dt, lengths, inv_dx, shape, x_out, v_out, count, start) -> bool:
    """Streaming ``x + v dt`` (periodic wrap) and the stable counting sort by cell in one pass, into ``x_out``,
    ``v_out`` (``start`` per cell from ``count``, :func:`stream_counts` of the same arguments): bitwise
    :func:`stream_and_sort`.  False (``x_out``/``v_out`` then hold garbage, ``x``, ``v`` unchanged) when the
    plan's counts are not those of these particles: clear the plan and count again."""
    with _Threads(v.shape[1]):
        return bool(_planned_sort(x, v, float(dt), lengths, inv_dx, shape, plan.bounds, plan.hist, count, start,
                                  x_out, v_out))


def ntc_stage_next(base, v, x, start, count, chi_cell, w_coll, dt, alpha, plan=None, dt_next=None, lengths=None,
                   inv_dx=None, shape=None):
    """Within-cell NTC on particles sorted by cell (the law and the random streams of :func:`ntc_cells_stage`,
    no collisional transfer) threaded over chunks of cells, each with its own random state (the result does
    not depend on the number of threads).  With ``plan`` and ``dt_next``: also the cell counts of the next
    streaming over ``dt_next`` into ``plan`` (for these ``x``, ``v``).  Returns ``(candidates, accepted,
    violations, energy_lost, max_speed2, omega_max)``."""
    nc = count.shape[0]
    N = v.shape[1]
    nchunk = max(1, min(nc, 256))
    stats = np.zeros((nchunk, 6))
    want = plan is not None and dt_next is not None
    d = x.shape[0]
    if lengths is None:
        lengths, inv_dx, shape = np.ones(d), np.ones(d), np.ones(d, dtype=np.int64)
    with _Threads(N) as threads:
        ng = max(1, min(int(threads), nchunk))
        hist = np.empty((ng, nc if want else 1), dtype=np.int32)
        bounds = np.empty(ng + 1, dtype=np.int64)
        _cells_ntc_next(unit_states(base, nchunk), v, x, start, count, chi_cell, float(w_coll), float(dt), float(alpha),
                        nchunk, stats, bool(want), float(dt_next) if want else 0.0, lengths, inv_dx, shape, hist, bounds)
    if plan is not None:
        if want:
            plan.set(x, v, dt_next, shape, hist, bounds)
        else:
            plan.clear()
    tot = stats.sum(axis=0)
    return (int(tot[0]), int(tot[1]), int(tot[2]), float(tot[3]), float(stats[:, 4].max()), float(stats[:, 5].max()))


@njit(nogil=True, cache=True)
def _enskog_cells(rs, v, x, start, count, inv_dx, shape, chi_cell, w_coll, bound, chi_nb, vmax_cell, dt, alpha,
                  parent, coll_sums, record, c0, c1, out, reverse=False):
    """The Enskog candidates of cells ``c0 .. c1 - 1`` (contact-point partners, per-cell bounds ``bound`` = ``B_c``, see the module text).  ``vmax_cell`` is
    raised in place when a collision makes a particle faster than its cell's maximum, so that the
    partner-cell test ``chi_nb n_cell (vmax_cp - v_i.w)`` stays an upper bound of the rate.
    Adds (candidates, accepted, violations, energy) to ``out[0:4]``, raises ``out[4]``.  ``reverse``: the cells in
    descending order (see :func:`enskog_stage`)."""
    d = x.shape[0]
    h = 0.5 * (1.0 + alpha)
    e_coef = 0.25 * (1.0 - alpha * alpha)
    two_pi = 2.0 * math.pi
    cand = 0
    acc = 0
    viol = 0
    energy = 0.0
    vmax2 = out[4]
    v0 = v[0]
    v1 = v[1]
    v2 = v[2]
    for ci in range(c0, c1):
        c = c0 + c1 - 1 - ci if reverse else ci
        Nc = count[c]
        if Nc == 0:
            continue
        Bc = bound[c]
        if Bc <= 0.0:
            continue
        m = _poisson(rs, two_pi * Nc * Bc * dt)
        cand += m
        s0 = start[c]
        kn = chi_nb[c]
        for _ in range(m):
            i = s0 + _pick(rs, Nc)
            a, b, q, r2 = _marsaglia(rs)
            w0 = a * r2
            w1 = b * r2
            w2 = 1.0 - 2.0 * q
            ub = _uniform(rs) * Bc
            viw = v0[i] * w0 + v1[i] * w1 + v2[i] * w2
            cp = _cell_at(x, i, 1.0, w0, w1, w2, inv_dx, shape, d)
            ncp = count[cp]
            if ncp == 0:
                continue
            n_cp = ncp * w_coll
            up = vmax_cell[cp] - viw
            if up <= 0.0 or ub >= kn * n_cp * up:
                continue
            j = start[cp] + _pick(rs, ncp)
            if j == i:
                continue
            g0 = v0[i] - v0[j]
            g1 = v1[i] - v1[j]
            g2 = v2[i] - v2[j]
            gw = g0 * w0 + g1 * w1 + g2 * w2
            if gw >= 0.0:
                continue
            cm = _cell_at(x, i, 0.5, w0, w1, w2, inv_dx, shape, d)
            rate = chi_cell[cm] * n_cp * (-gw)
            if rate > Bc:
                viol += 1
            if ub >= rate:
                continue
            f = h * gw
            if record:
                Gs = 0.5 * ((v0[i] + v0[j]) * w0 + (v1[i] + v1[j]) * w1 + (v2[i] + v2[j]) * w2)
            sa, sb = _collide_pair(v0, v1, v2, i, j, f, w0, w1, w2)
            if sa > vmax2:
                vmax2 = sa
            if sb > vmax2:
                vmax2 = sb
            if sa > vmax_cell[c] * vmax_cell[c]:
                vmax_cell[c] = math.sqrt(sa)
            if sb > vmax_cell[cp] * vmax_cell[cp]:
                vmax_cell[cp] = math.sqrt(sb)
            acc += 1
            energy += e_coef * gw * gw
            if record:
                _record_transfer(coll_sums, parent[c], parent[cp], f, w0, w1, w2, Gs)
    out[0] += cand
    out[1] += acc
    out[2] += viol
    out[3] += energy
    out[4] = vmax2


@njit(cache=True, nogil=True, parallel=True)
def _enskog_strips(states, v, x, start, count, inv_dx, shape, chi_cell, w_coll, bound, chi_nb, vmax_cell, dt, alpha,
                   parent, coll_sums, record, nstrips, stats, reverse):
    nc = count.shape[0]
    rows_per = shape[x.shape[0] - 1]
    stride = nc // rows_per  # cells per row of the slowest axis (strips are contiguous cell ranges)
    ncol = 1 if nstrips == 1 else 2
    for cc in range(ncol):
        colour = ncol - 1 - cc if reverse else cc  # reversed: the mirror image (nstrips is even: colours swap)
        for k in prange((nstrips - colour + ncol - 1) // ncol):
            sidx = colour + ncol * k
            rs = states[sidx]
            c0 = (sidx * rows_per // nstrips) * stride
            c1 = ((sidx + 1) * rows_per // nstrips) * stride
            _enskog_cells(rs, v, x, start, count, inv_dx, shape, chi_cell, w_coll, bound, chi_nb, vmax_cell, dt, alpha,
                          parent, coll_sums, record, c0, c1, stats[sidx], reverse)


def _strip_count(rows: int, hmin: int) -> int:
    """Strips of at least ``hmin`` rows for the two-colour sweep of the Enskog stages: an even number, or 1."""
    nstrips = rows // hmin
    if nstrips % 2:
        nstrips -= 1
    return nstrips if nstrips >= 2 else 1


def _sweep_reversed(base) -> bool:
    """The Enskog stages' sweep direction for one call: a fair coin, the top bit of the stage's base state."""
    return bool(np.asarray(base, dtype=np.uint64)[3] >> np.uint64(63))


def enskog_stage_threaded(base, v, x, start, count, inv_dx, shape, chi_cell, w_coll, bound, chi_nb, vmax_cell, dt,
                          alpha, parent, coll_sums, record, subcells=1):
    """:func:`_enskog_cells`' law threaded over strips of cells along the slowest axis, in two colours.

    A strip is at least ``2 R + subcells + 1`` cell rows high (``R = ceil(sigma / dx)``: a partner lies
    at most ``R`` rows from its particle), so two strips of one colour never touch the same particle nor
    the same output cell; the colours run one after the other and the strips of a colour in parallel,
    each on its own random sub-stream: the result does not depend on the number of threads.  The sweep
    direction is a coin per call, as in :func:`enskog_stage` (the same cell sweep).
    ``subcells``: collision cells per output cell along an axis.  ``vmax_cell`` is not changed (a working
    copy is raised when a collision makes a particle faster than its cell's maximum).  Returns
    ``(candidates, accepted, violations, energy_lost, max_speed2, omega_max)``.
    """
    d = x.shape[0]
    rows = int(shape[d - 1])
    R = int(math.ceil(1.0 * inv_dx[d - 1] - 1e-12))
    nstrips = _strip_count(rows, 2 * R + int(subcells) + 1)
    stats = np.zeros((nstrips, 6))
    vwork = np.array(vmax_cell, dtype=float)
    reverse = _sweep_reversed(base)
    with _Threads(v.shape[1]):
        _enskog_strips(unit_states(base, nstrips), v, x, start, count, inv_dx, shape, chi_cell, float(w_coll), bound, chi_nb, vwork,
                       float(dt), float(alpha), parent, coll_sums, bool(record), nstrips, stats, reverse)
    tot = stats.sum(axis=0)
    omax = 4.0 * math.pi * float(np.max(bound)) * dt if bound.size else 0.0
    return (int(tot[0]), int(tot[1]), int(tot[2]), float(tot[3]), float(stats[:, 4].max()), omax)




# --- the Enskog stage with velocity-aware bounds per output-cell neighbourhood (what the engine calls) ---
# enskog_stage_threaded bounds the rate density of a candidate (i, w) by (chi)_nb (n_cell)_nb (vmax_c +
# (vmax)_nb), loose by ~40 candidates per collision at 2.4 particles per cell (the maximum count and the
# maximum speed of the neighbourhood, and Theta(-g.w)|g.w| against its largest value).  enskog_stage
# draws each candidate (i, w) from a density that is itself a true bound of the exact Enskog rate density
# (1/2) chi_m w_coll sum_{j in cp, j != i} ((v_j - v_i).w)_+ at that (i, w):
#
#   sum_{j in cp, j != i} ((v_j - v_i).w)_+ <= sum_k |w_k| M_k + nb (-v_i.w)_+ ,   chi_m <= chib,
#
# with Q_k(c') = max(sum_{j in c'} (v_jk)_+, sum_{j in c'} (-v_jk)_+) per collision cell and M_k, nb, chib
# the maxima of Q_k, of the count and of chi over the collision cells of the output cells within
# ceil(sigma / dx_out) of the particle's output cell (as neighbourhood_max).  Integrated over w the bound
# is 2 pi w_coll chib (sum_k M_k / 2 + nb |v_i| / 4) per particle: the partner term is drawn as i uniform,
# k ~ M_k, w ~ |w_k| (Malley: a point uniform in the unit disc lifted to the hemisphere about +-e_k, no
# normalisation); the particle term as i ~ |v_i|, w ~ (-v_i^.w)_+ (s = (a + w')/|a + w'|, a = -v_i^, w'
# uniform on the sphere; both cosine laws about their axis).  A candidate is accepted with
# chi_m sum_j ((v_j - v_i).w)_+ / (chib bw(i, w)) and its partner j drawn in proportion to its term: the
# partner cell's sum is exact (no count or speed maximum in the acceptance).  During the step the M_k are raised in place (over the neighbourhood of a
# cell's output cell) when a collision raises a cell's Q_k above them, the speed sums P(c) are kept
# current, and candidate times are drawn one by one at the current bound (memoryless): the bound holds at
# every candidate by construction; `violations` counts any candidate above it (round-off only).


@njit(inline="always")
def _q_of(a, s):
    """A cell's ``Q_k = max(sum_j (v_jk)_+, sum_j (-v_jk)_+)`` from ``a = sum_j |v_jk|`` and ``s = sum_j v_jk``: the
    start-of-step pass and the in-step refreshes compute it alike, so an unchanged cell keeps its floats."""
    return 0.5 * (a + abs(s))


@njit(inline="always")
def _flush_run(pm, o, r0, r1, r2, r3, r4, r5):
    """Raise the output cell ``o``'s maxima (rows 0-5 of ``pm``) to a run's register maxima."""
    pm[0, o] = max(pm[0, o], r0)
    pm[1, o] = max(pm[1, o], r1)
    pm[2, o] = max(pm[2, o], r2)
    pm[3, o] = max(pm[3, o], r3)
    pm[4, o] = max(pm[4, o], r4)
    pm[5, o] = max(pm[5, o], r5)


@njit(cache=True, nogil=True, parallel=True)
def _enskog_cell_sums(v, start, count, chi_cell, parent, sp, P, Q, part):
    """Per particle its speed ``sp``; per collision cell the speed sum ``P`` and ``Q[c, k]`` (see the block comment;
    ``Q[c, 3]`` the count, beside them in memory); per output cell, in ``part[ch]`` for the cell chunk ``ch`` (one per
    thread, reduced by :func:`_reduce_max`), the largest ``Q[k]`` (rows 0-2), count (3), chi (4) and speed (5) of its
    collision cells.  One pass over the particles (in cell order); ``Q_k = (sum_j |v_jk| + |sum_j v_jk|) / 2``, which
    is ``max(sum_j (v_jk)_+, sum_j (-v_jk)_+)``; the output-cell maxima are kept in registers over a run of cells
    of one output cell (consecutive along x)."""
    v0 = v[0]
    v1 = v[1]
    v2 = v[2]
    nch = part.shape[0]
    nc = count.shape[0]
    for ch in prange(nch):
        pm = part[ch]
        pm[:, :] = 0.0
        c0 = ch * nc // nch
        c1 = (ch + 1) * nc // nch
        o_run = parent[c0] if c1 > c0 else 0
        r0 = r1 = r2 = r3 = r4 = r5 = 0.0
        for c in range(c0, c1):
            o = parent[c]
            if o != o_run:  # flush the run of the previous output cell
                _flush_run(pm, o_run, r0, r1, r2, r3, r4, r5)
                o_run = o
                r0 = r1 = r2 = r3 = r4 = r5 = 0.0
            s = start[c]
            n = count[c]
            Ps = 0.0
            vm = 0.0
            s0 = 0.0
            a0 = 0.0
            s1 = 0.0
            a1 = 0.0
            s2 = 0.0
            a2 = 0.0
            for p in range(s, s + n):
                x0 = v0[p]
                x1 = v1[p]
                x2 = v2[p]
                e = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
                sp[p] = e
                Ps += e
                vm = max(vm, e)
                s0 += x0
                a0 += abs(x0)
                s1 += x1
                a1 += abs(x1)
                s2 += x2
                a2 += abs(x2)
            P[c] = Ps
            q0 = _q_of(a0, s0)
            q1 = _q_of(a1, s1)
            q2 = _q_of(a2, s2)
            Q[c, 0] = q0
            Q[c, 1] = q1
            Q[c, 2] = q2
            Q[c, 3] = n
            r4 = max(r4, chi_cell[c])  # every cell's chi, empty or not: a midpoint may lie in any
            r0 = max(r0, q0)
            r1 = max(r1, q1)
            r2 = max(r2, q2)
            r3 = max(r3, float(n))
            r5 = max(r5, vm)
        if c1 > c0:
            _flush_run(pm, o_run, r0, r1, r2, r3, r4, r5)


@njit(cache=True, nogil=True)
def _reduce_max(part, out):
    """``out = part.max(axis=0)`` (the per-chunk maxima of :func:`_enskog_cell_sums`)."""
    out[:, :] = part[0]
    for ch in range(1, part.shape[0]):
        pc = part[ch]
        for k in range(out.shape[0]):
            for o in range(out.shape[1]):
                if pc[k, o] > out[k, o]:
                    out[k, o] = pc[k, o]


@njit(inline="always")
def _wrap_index(k, n):
    """``k`` in ``[-n, 2n)`` wrapped into ``[0, n)``."""
    if k < 0:
        return k + n
    if k >= n:
        return k - n
    return k


@njit(inline="always")
def _axis_span(r, n):
    """Offsets ``(lo, hi)`` of a periodic neighbourhood of half-width ``r`` on an axis of ``n`` cells (the whole
    axis once when it is wider)."""
    if 2 * r + 1 >= n:
        return 0, n - 1
    return -r, r


@njit(cache=True, nogil=True, parallel=True)
def _out_neighbourhood(src, dst, oshape, Ro, use_min, tmp):
    """``dst[:, o]`` = max (``use_min``: min) of ``src[:, o']`` over the output cells ``o'`` within ``Ro[a]`` cells
    of ``o`` along each axis (periodic); ``src``/``dst``/``tmp`` (scratch) of shape ``(m, n_out)``, ``m <= tmp``'s.
    Separable: the extreme along x, then along y, then along z (the same values as over the box at once)."""
    d = oshape.shape[0]
    m = src.shape[0]
    cur = src
    for a in range(d):
        na = oshape[a]
        inner = 1  # cells of the faster axes
        for b in range(a):
            inner *= oshape[b]
        outer = src.shape[1] // (inner * na)
        lo, hi = _axis_span(Ro[a], na)
        out = dst if (d - 1 - a) % 2 == 0 else tmp  # the last pass writes dst
        for k in prange(m):  # the rows are independent (a thread each)
            sk = cur[k]
            ok = out[k]
            for u in range(outer):
                for i in range(na):
                    for r in range(inner):
                        o = (u * na + i) * inner + r
                        best = sk[o]
                        for dd in range(lo, hi + 1):
                            j = _wrap_index(i + dd, na) if lo else dd
                            val = sk[(u * na + j) * inner + r]
                            if use_min:
                                if val < best:
                                    best = val
                            elif val > best:
                                best = val
                        ok[o] = best
        cur = out


@njit(inline="always")
def _refresh_cell(v0, v1, v2, sp, start, count, cc, P, Qc, Qe, M, parent, oshape, Ro):
    """After a collision changed a particle of collision cell ``cc``: its speed sum ``P[cc]`` anew; where one
    of its ``Q_k`` rises above ``Qe[k, o]`` (a lower bound of ``M_k`` over the neighbourhood of its output cell
    ``o``), ``M_k`` is raised to it over that neighbourhood."""
    s = start[cc]
    n = count[cc]
    Ps = 0.0
    s0 = 0.0
    a0 = 0.0
    s1 = 0.0
    a1 = 0.0
    s2 = 0.0
    a2 = 0.0
    for p in range(s, s + n):
        Ps += sp[p]
        s0 += v0[p]
        a0 += abs(v0[p])
        s1 += v1[p]
        a1 += abs(v1[p])
        s2 += v2[p]
        a2 += abs(v2[p])
    P[cc] = Ps
    o = parent[cc]
    q0 = _q_of(a0, s0)
    q1 = _q_of(a1, s1)
    q2 = _q_of(a2, s2)
    Qc[cc, 0] = q0
    Qc[cc, 1] = q1
    Qc[cc, 2] = q2
    if q0 <= Qe[0, o] and q1 <= Qe[1, o] and q2 <= Qe[2, o]:
        return
    q0 = max(q0, Qe[0, o])
    q1 = max(q1, Qe[1, o])
    q2 = max(q2, Qe[2, o])
    Qe[0, o] = q0
    Qe[1, o] = q1
    Qe[2, o] = q2
    d = oshape.shape[0]
    nx = oshape[0]
    ny = oshape[1] if d > 1 else 1
    nz = oshape[2] if d > 2 else 1
    lx, hx = _axis_span(Ro[0], nx)
    ly, hy = _axis_span(Ro[1] if d > 1 else 0, ny)
    lz, hz = _axis_span(Ro[2] if d > 2 else 0, nz)
    ix = o % nx
    iy = (o // nx) % ny
    iz = o // (nx * ny)
    for dz in range(lz, hz + 1):
        z = _wrap_index(iz + dz, nz) if lz else dz
        for dy in range(ly, hy + 1):
            y = _wrap_index(iy + dy, ny) if ly else dy
            for dx in range(lx, hx + 1):
                o2 = (z * ny + y) * nx + (_wrap_index(ix + dx, nx) if lx else dx)
                if M[0, o2] < q0:
                    M[0, o2] = q0
                if M[1, o2] < q1:
                    M[1, o2] = q1
                if M[2, o2] < q2:
                    M[2, o2] = q2


@njit(nogil=True, cache=True)
def _enskog_local_cells(rs, v, x, start, count, inv_dx, shape, chi_cell, w_coll, chib, nb, M, Qe, Qc, P, sp, parent,
                        oshape, Ro, dt, alpha, coll_sums, record, c0, c1, out, reverse=False):
    """The Enskog candidates of collision cells ``c0 .. c1 - 1`` with the bounds of the block comment above.
    Adds (candidates, accepted, violations, energy) to ``out[0:4]`` and raises ``out[4]`` (max speed^2).
    ``reverse``: the cells in descending order (see :func:`enskog_stage`).

    The candidate times: one Poisson process per cell over ``[0, dt]`` at the cell's current bound rate
    ``lam``, drawn from one unit exponential ``E`` carried along the sweep (the walk costs a few loads and a
    multiply per cell, not a logarithm): a cell whose remaining integrated rate ``lam (dt - t)`` is below
    ``E`` has no further candidate and passes ``E - lam (dt - t)`` on, which is again a unit exponential,
    independent of what came before (memoryless); otherwise the candidate comes at ``t + E / lam`` and a fresh
    ``E`` is drawn.  The same process as a fresh exponential per cell."""
    d = x.shape[0]
    h = 0.5 * (1.0 + alpha)
    e_coef = 0.25 * (1.0 - alpha * alpha)
    two_pi = 2.0 * math.pi
    cand = 0
    acc = 0
    viol = 0
    energy = 0.0
    vmax2 = out[4]
    v0 = v[0]
    v1 = v[1]
    v2 = v[2]
    E = -math.log(1.0 - _uniform(rs))  # the unit exponential carried along the sweep
    for ci in range(c0, c1):
        c = c0 + c1 - 1 - ci if reverse else ci
        Nc = count[c]
        if Nc == 0:
            continue
        s0 = start[c]
        o = parent[c]
        chb = chib[o]
        nbc = nb[o]
        kw = two_pi * w_coll * chb
        qn = 0.25 * nbc
        t = 0.0
        while True:
            m0 = M[0, o]
            m1 = M[1, o]
            m2 = M[2, o]
            ms = m0 + m1 + m2
            A = 0.5 * Nc * ms
            tot = A + qn * P[c]
            lam = kw * tot
            if not lam > 0.0:
                break
            budget = lam * (dt - t)
            if not E < budget:  # no further candidate in this cell: the rest of E carries on
                E -= budget
                break
            t += E / lam
            E = -math.log(1.0 - _uniform(rs))
            cand += 1
            u = _uniform(rs) * tot
            ra, rb, q, r2 = _marsaglia(rs)
            if u < A:  # partner term: i uniform, then k ~ M_k and a random sign from the same uniform
                r = u / A * Nc
                k = int(r)
                if k >= Nc:
                    k = Nc - 1
                i = s0 + k
                r = (r - k) * 2.0 * ms
                hz = 0.5 * r2  # w ~ |w_k|: (ra, rb) uniform in the disc lifted to the hemisphere about +-e_k (Malley)
                neg = r >= ms
                hz = -hz if neg else hz
                r = r - ms if neg else r
                k = (r >= m0) + (r >= m0 + m1)  # the axis, without branches (selects below)
                w0 = hz if k == 0 else ra
                w1 = hz if k == 1 else (ra if k == 0 else rb)
                w2 = hz if k == 2 else rb
            else:  # particle term: i ~ |v_i|, w ~ (-v_i^.w)_+
                tgt = (u - A) / qn
                kk = 0  # the first particle whose running speed sum passes tgt, counted without a branch
                run = 0.0
                for p in range(s0, s0 + Nc):
                    run += sp[p]
                    kk += tgt >= run
                i = s0 + min(kk, Nc - 1)
                e = sp[i]
                if not e > 0.0:
                    continue
                w0 = ra * r2 - v0[i] / e
                w1 = rb * r2 - v1[i] / e
                w2 = 1.0 - 2.0 * q - v2[i] / e
                wn = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
                if not wn > 0.0:
                    continue
                wn = 1.0 / wn
                w0 *= wn
                w1 *= wn
                w2 *= wn
            viw = v0[i] * w0 + v1[i] * w1 + v2[i] * w2
            bw = chb * (abs(w0) * m0 + abs(w1) * m1 + abs(w2) * m2 + nbc * max(-viw, 0.0))
            ua = _uniform(rs) * bw
            cp = _cell_at(x, i, 1.0, w0, w1, w2, inv_dx, shape, d)
            # the partner cell's own sums (current; one cache line): a tighter bound, tested before its particles
            if not ua < chb * (abs(w0) * Qc[cp, 0] + abs(w1) * Qc[cp, 1] + abs(w2) * Qc[cp, 2]
                               + Qc[cp, 3] * max(-viw, 0.0)):
                continue
            ncp = int(Qc[cp, 3])  # the count, in the line the pretest just read
            sc = start[cp]
            sraw = 0.0
            for p in range(sc, sc + ncp):  # branch-free: half the terms are negative, unpredictably
                e = max(v0[p] * w0 + v1[p] * w1 + v2[p] * w2 - viw, 0.0)
                sraw += e if p != i else 0.0
            if not sraw > 0.0:
                continue
            cm = _cell_at(x, i, 0.5, w0, w1, w2, inv_dx, shape, d)
            chim = chi_cell[cm]
            S = chim * sraw
            if S > bw:
                viol += 1
            if not ua < S:
                continue
            tgt = ua / chim
            j = -1
            run = 0.0
            for p in range(sc, sc + ncp):
                e = v0[p] * w0 + v1[p] * w1 + v2[p] * w2 - viw
                if e > 0.0 and p != i:
                    j = p
                    run += e
                    if tgt < run:
                        break
            gw = viw - (v0[j] * w0 + v1[j] * w1 + v2[j] * w2)
            f = h * gw
            if record:
                Gs = 0.5 * ((v0[i] + v0[j]) * w0 + (v1[i] + v1[j]) * w1 + (v2[i] + v2[j]) * w2)
            sa, sb = _collide_pair(v0, v1, v2, i, j, f, w0, w1, w2)
            sp[i] = math.sqrt(sa)
            sp[j] = math.sqrt(sb)
            if sa > vmax2:
                vmax2 = sa
            if sb > vmax2:
                vmax2 = sb
            _refresh_cell(v0, v1, v2, sp, start, count, c, P, Qc, Qe, M, parent, oshape, Ro)
            if cp != c:
                _refresh_cell(v0, v1, v2, sp, start, count, cp, P, Qc, Qe, M, parent, oshape, Ro)
            acc += 1
            energy += e_coef * gw * gw
            if record:
                _record_transfer(coll_sums, parent[c], parent[cp], f, w0, w1, w2, Gs)
    out[0] += cand
    out[1] += acc
    out[2] += viol
    out[3] += energy
    out[4] = vmax2


@njit(cache=True, nogil=True, parallel=True)
def _enskog_local_strips(states, v, x, start, count, inv_dx, shape, chi_cell, w_coll, chib, nb, M, Qe, Qc, P, sp,
                         parent, oshape, Ro, dt, alpha, coll_sums, record, nstrips, stats, reverse):
    nc = count.shape[0]
    rows_per = shape[x.shape[0] - 1]
    stride = nc // rows_per
    ncol = 1 if nstrips == 1 else 2
    for cc in range(ncol):
        colour = ncol - 1 - cc if reverse else cc  # reversed: the mirror image (nstrips is even: colours swap)
        for k in prange((nstrips - colour + ncol - 1) // ncol):
            sidx = colour + ncol * k
            rs = states[sidx]
            c0 = (sidx * rows_per // nstrips) * stride
            c1 = ((sidx + 1) * rows_per // nstrips) * stride
            _enskog_local_cells(rs, v, x, start, count, inv_dx, shape, chi_cell, w_coll, chib, nb, M, Qe, Qc, P, sp,
                                parent, oshape, Ro, dt, alpha, coll_sums, record, c0, c1, stats[sidx], reverse)


@njit(cache=True, nogil=True)
def _out_omega_max(nbh, own, w_coll, dt):
    """``omega_max`` of :func:`enskog_stage` at the start of the step: twice the largest per-particle candidate rate
    times ``dt`` (the paper's ``omega`` at the bound, as ``4 pi B dt`` of :func:`enskog_stage_threaded``), over the
    output cells that hold particles (``own``: their own maxima, row 3 count, row 5 speed)."""
    two_pi = 2.0 * math.pi
    om = 0.0
    for o in range(nbh.shape[1]):
        if own[3, o] > 0.0:
            r = 2.0 * two_pi * w_coll * nbh[4, o] * (0.5 * (nbh[0, o] + nbh[1, o] + nbh[2, o]) + 0.25 * nbh[3, o] * own[5, o])
            if r * dt > om:
                om = r * dt
    return om


class EnskogWork:
    """The per-step arrays of :func:`enskog_stage` (speeds, cell sums, output-cell bounds), kept between calls by
    the caller (the engine holds one): reallocated only when the particle, cell or thread counts change."""

    def __init__(self):
        self.key = None

    def arrays(self, N: int, nc: int, n_out: int, nch: int):
        key = (int(N), int(nc), int(n_out), int(nch))
        if key != self.key:
            self.key = key
            self.sp = np.empty(N)
            self.P = np.empty(nc)
            self.Q = np.empty((nc, 4))  # per collision cell: Q_0, Q_1, Q_2 and the count (one cache line)
            self.part = np.empty((nch, 6, n_out))
            self.own = np.empty((6, n_out))
            self.nbh = np.empty((6, n_out))
            self.tmp = np.empty((6, n_out))
            self.M = np.empty((3, n_out))
            self.Qe = np.empty((3, n_out))
            self.chib = np.empty(n_out)
            self.nb = np.empty(n_out)
        return self


def enskog_stage(base, v, x, start, count, inv_dx, shape, chi_cell, w_coll, dt, alpha, parent, coll_sums, record,
                 out_shape, out_dx, subcells=1, work=None):
    """The Enskog collision stage with velocity-aware bounds (the block comment above :func:`_enskog_cell_sums`):
    the law of :func:`enskog_stage_threaded` (contact-point partner uniform in its collision cell, ``chi`` at the
    midpoint cell, ``j == i`` refused) with ~4x fewer candidates per collision and the partner cell summed exactly.

    ``parent``: the output cell of each collision cell; ``out_shape``/``out_dx``: the output grid (its cells within
    ``ceil(sigma / dx_out)`` hold every contact point and midpoint of a particle).  Threaded over strips of
    collision rows along the slowest axis in two colours, each at least ``(4 R_o + 2) subcells + 1`` rows high
    (``R_o = ceil(sigma / dx_out)``: a partner's output cell lies within ``R_o`` output rows and a bound is raised
    over ``R_o`` more), so strips of one colour never touch the same particle, bound or output cell; each strip
    on its own random sub-stream (the result does not depend on the number of threads).

    The sweep direction is drawn per call (a bit of ``base``): the cells (and the colours) in ascending or in
    descending order, mirror images of each other.  Cells are collided one after the other within a step, so a
    particle met as a partner may already have collided in this step; with one fixed order that splitting error
    has a direction: an elastic equilibrium box at phi 0.3 carried a collisional heat flux along the sweep of
    5.8e-3 per collision at step 0.1 (2.6e-3 at 0.05, 11.2e-3 at 0.2, +-0.5e-3: first order in the step; Pxx
    is 0.59 per collision), in this stage and in :func:`enskog_stage_threaded` alike.  Drawn per call it averages
    out (tests/test_dsmc_enskog_stage.py).  Returns ``(candidates, accepted, violations, energy_lost, max_speed2,
    omega_max)``."""
    d = x.shape[0]
    nc = count.shape[0]
    N = v.shape[1]
    oshape = np.array(out_shape, dtype=np.int64)
    n_out = int(np.prod(oshape))
    Ro = np.array([int(math.ceil(1.0 / float(h) - 1e-12)) for h in out_dx], dtype=np.int64)
    rows = int(shape[d - 1])
    nstrips = _strip_count(rows, (4 * int(Ro[d - 1]) + 2) * int(subcells) + 1)
    stats = np.zeros((nstrips, 6))
    reverse = _sweep_reversed(base)
    with _Threads(N) as threads:
        w = (EnskogWork() if work is None else work).arrays(N, nc, n_out, max(1, min(int(threads), nc)))
        _enskog_cell_sums(v, start, count, chi_cell, parent, w.sp, w.P, w.Q, w.part)
        _reduce_max(w.part, w.own)
        _out_neighbourhood(w.own, w.nbh, oshape, Ro, False, w.tmp)
        w.M[:] = w.nbh[:3]
        w.chib[:] = w.nbh[4]
        w.nb[:] = w.nbh[3]
        _out_neighbourhood(w.M, w.Qe, oshape, Ro, True, w.tmp)  # raise M only above its smallest value around
        omax = _out_omega_max(w.nbh, w.own, float(w_coll), float(dt))
        _enskog_local_strips(unit_states(base, nstrips), v, x, start, count, inv_dx, shape, chi_cell, float(w_coll),
                             w.chib, w.nb, w.M, w.Qe, w.Q, w.P, w.sp, parent, oshape, Ro, float(dt), float(alpha),
                             coll_sums, bool(record), nstrips, stats, reverse)
    tot = stats.sum(axis=0)
    return (int(tot[0]), int(tot[1]), int(tot[2]), float(tot[3]), float(stats[:, 4].max()), omax)


def set_threads(n: int | None = None) -> int:
    """Threads of the threaded stages (numba's ``set_num_threads``; ``None``: all numba may use).
    The results do not depend on it.  Returns the number now in use."""
    import numba

    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS if n is None else int(n))
    return numba.get_num_threads()


def warm_up(scene_stages: bool = True) -> None:
    """Compile (or load from the cache) the kernels for the types the engines pass.

    ``scene_stages=False``: only the stage of the 0D scene (``dsmc hcs``), :func:`homogeneous_stage`.  The
    references (``ntc_stage``, ``stream_and_sort``, ``stream_and_sort_threaded``, ``ntc_cells_stage``) are not used
    by the engine: the tests compile them.  Both Enskog stages are: ``enskog_stage_threaded`` for crowded collision cells
    (``SceneDSMC.ENSKOG_CELL_BOUND_ABOVE``).
    """
    rng = np.random.default_rng(0)
    N = 16
    v = rng.normal(size=(3, N))
    vt, lab = np.empty_like(v), np.empty(N, np.int64)
    homogeneous_stage(seed_state(rng), v, vt, lab, 4, True, 1.0, 0.1, 0.1, 0.9, np.zeros((9, 1)), True)
    if not scene_stages:
        return
    for d in (1, 2, 3):
        x = rng.random((d, N)) * 4.0
        shape = np.full(d, 2, dtype=np.int64)
        lengths = np.full(d, 4.0)
        inv_dx = shape / lengths
        nc = 2 ** d
        x_out, v_out = np.empty_like(x), np.empty_like(v)
        start = np.empty(nc, np.int64)
        plan = StreamPlan()
        count = stream_counts(plan, x, v, 0.1, lengths, inv_dx, shape)  # the sort of every inhomogeneous step
        stream_sort_planned(plan, x, v, 0.1, lengths, inv_dx, shape, x_out, v_out, count, start)
        vm = np.empty(nc)
        cell_vmax(v_out, start, count, vm)
        parent = np.zeros(nc, np.int64)
        cs = np.zeros((9, 1))
        enskog_stage(seed_state(rng), v_out, x_out, start, count, inv_dx, shape, np.ones(nc), 0.1, 0.1, 0.9, parent, cs,
                     True, tuple(int(n) for n in shape // 2), tuple(float(L) for L in 2.0 / inv_dx), 2)
        enskog_stage_threaded(seed_state(rng), v_out, x_out, start, count, inv_dx, shape, np.ones(nc), 0.1, np.ones(nc),
                              np.ones(nc), vm, 0.1, 0.9, parent, cs, True, 1)  # crowded cells (the engine's choice)
    for d in (1, 2, 3):  # the dilute step (SceneDSMC._step_ntc)
        x = rng.random((d, N)) * 4.0
        shape = np.full(d, 2, dtype=np.int64)
        lengths = np.full(d, 4.0)
        inv_dx = shape / lengths
        nc = 2 ** d
        x_out, v_out = np.empty_like(x), np.empty_like(v)
        start = np.empty(nc, np.int64)
        plan = StreamPlan()
        count = stream_counts(plan, x, v, 0.1, lengths, inv_dx, shape)
        stream_sort_planned(plan, x, v, 0.1, lengths, inv_dx, shape, x_out, v_out, count, start)
        ntc_stage_next(seed_state(rng), v_out, x_out, start, count, np.ones(nc), 0.1, 0.1, 0.9, plan, 0.1, lengths,
                       inv_dx, shape)
