"""The Enskog collision stage with velocity-aware bounds (``dsmc.kernels.enskog_stage``, what the engine calls)
against the previous stage (``enskog_stage_threaded``: the same law with the neighbourhood-maximum bound) and
against an independent quadrature of the Enskog rate, on one frozen, strongly inhomogeneous 2D configuration
(density gradient, shear flow, a hot spot).  Fixed seeds; errors from the seed-to-seed spread; 4 combined
standard errors.

* one step of either stage is a sample of the same process (the same rate density at every candidate, the same
  cell sweep): the collision count, the energy lost and the collisional transfer sums agree;
* at a short step the mean collision count is the first-order Enskog expectation
  ``sum_i (dt/2) int dw chi_m w_coll sum_{j in cp, j != i} ((v_j - v_i).w)_+`` (quadrature over w, no bound);
* the bound is a true bound: no violation, even at a long step in which most particles collide;
* fewer candidates per collision than the previous stage (the point of it).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from dsmc import compiled

pytestmark = pytest.mark.skipif(not compiled.available(), reason="numba is not importable: the compiled stage is not checked")

L = 24.0
OUT = 16  # output cells per axis (dx_out = 1.5 sigma)
SUB = 4  # collision cells per output cell per axis (dx = 0.375 sigma)
N = 20000


def _config(seed: int = 7):
    """Sorted positions and velocities of the frozen configuration and its cell tables."""
    from dsmc import kernels as K

    rng = np.random.default_rng(seed)
    # density 1 + 0.8 sin(2 pi x / L) by rejection; shear flow u_x = 0.8 sin(2 pi y / L); T = 4 in a hot disc
    x = np.empty((2, 0))
    while x.shape[1] < N:
        p = rng.random((2, 2 * N)) * L
        keep = rng.random(2 * N) * 1.8 < 1 + 0.8 * np.sin(2 * np.pi * p[0] / L)
        x = np.concatenate([x, p[:, keep]], axis=1)
    x = np.ascontiguousarray(x[:, :N])
    v = rng.normal(size=(3, N))
    v[0] += 0.8 * np.sin(2 * np.pi * x[1] / L)
    hot = (x[0] - 6) ** 2 + (x[1] - 18) ** 2 < 9
    v[:, hot] *= 2.0
    nc = (OUT * SUB) ** 2
    shape = np.array([OUT * SUB] * 2, dtype=np.int64)
    lengths = np.array([L, L])
    inv_dx = shape / lengths
    xs, vs = np.empty_like(x), np.empty_like(v)
    cell_tmp, cell = np.empty(N, np.int64), np.empty(N, np.int64)
    count, start = np.empty(nc, np.int64), np.empty(nc, np.int64)
    K.stream_and_sort(x, v, 0.0, lengths, inv_dx, shape, xs, vs, cell_tmp, cell, count, start)
    ids = np.arange(nc)
    parent = (ids % shape[0]) // SUB + OUT * ((ids // shape[0]) // SUB)
    n_mean = 0.15
    w_coll = n_mean * nc / N
    chi = 1.0 + 0.4 * count / count.mean()  # varies from cell to cell, as chi(n_bar) does
    return dict(x=xs, v=vs, start=start, count=count, inv_dx=inv_dx, shape=shape, chi=chi, w_coll=w_coll, parent=parent)


def _old(K, c, v, dt, seed):
    """One step of the previous stage (its bounds as the engine built them)."""
    vmax = np.empty(c["count"].size)
    K.cell_vmax(v, c["start"], c["count"], vmax)
    oshape, odx = (OUT, OUT), (L / OUT, L / OUT)
    nb = lambda a: K.neighbourhood_max(a, c["parent"], oshape, odx)[c["parent"]]  # noqa: E731
    chi_nb, n_nb = nb(c["chi"]), nb(c["count"] * c["w_coll"])
    bound = np.ascontiguousarray(chi_nb * n_nb * (vmax + nb(vmax)))
    cs = np.zeros((9, OUT * OUT))
    r = K.enskog_stage_threaded(K.seed_state(np.random.default_rng(seed)), v, c["x"], c["start"], c["count"], c["inv_dx"],
                                c["shape"], c["chi"], c["w_coll"], bound, np.ascontiguousarray(chi_nb), vmax, dt, 0.9,
                                c["parent"], cs, True, SUB)
    return r, cs


def _new(K, c, v, dt, seed):
    cs = np.zeros((9, OUT * OUT))
    r = K.enskog_stage(K.seed_state(np.random.default_rng(seed)), v, c["x"], c["start"], c["count"], c["inv_dx"],
                       c["shape"], c["chi"], c["w_coll"], dt, 0.9, c["parent"], cs, True, (OUT, OUT), (L / OUT, L / OUT),
                       SUB)
    return r, cs


def _samples(K, c, stage, dt, seeds):
    """Per seed (from the same velocities): accepted, energy lost, sum xx, yy, xy transfer, heat x; and totals of
    candidates and violations."""
    rows, cand, viol = [], 0, 0
    for s in seeds:
        r, cs = stage(K, c, c["v"].copy(), dt, s)
        tot = cs.sum(axis=1)
        rows.append((r[1], r[3], tot[0], tot[1], tot[3], tot[6]))
        cand += r[0]
        viol += r[2]
    return np.array(rows, dtype=float), cand, viol


@pytest.fixture(scope="module")
def K():
    from dsmc import kernels

    kernels.set_threads(1)
    yield kernels
    kernels.set_threads(None)


@pytest.fixture(scope="module")
def conf():
    return _config()


def test_one_step_is_the_same_process_as_the_previous_stage(K, conf):
    dt = 0.5  # about 1.2 collisions per particle: many partners and bounds change during the sweep
    a, cand_a, viol_a = _samples(K, conf, _old, dt, range(100, 140))
    b, cand_b, viol_b = _samples(K, conf, _new, dt, range(200, 240))
    assert viol_b == 0
    names = ("collisions", "energy lost", "P_xx transfer", "P_yy transfer", "P_xy transfer", "q_x transfer")
    for q, name in enumerate(names):
        err = math.sqrt(a[:, q].var(ddof=1) / len(a) + b[:, q].var(ddof=1) / len(b))
        assert abs(a[:, q].mean() - b[:, q].mean()) < 4 * err, (name, a[:, q].mean(), b[:, q].mean(), err)
    assert a[:, 0].mean() > 0.05 * N / 2  # the step does collide
    # the point of it: candidates per collision at least 2.5x fewer than with the neighbourhood maxima
    assert cand_b / b[:, 0].sum() < cand_a / a[:, 0].sum() / 2.5, (cand_a / a[:, 0].sum(), cand_b / b[:, 0].sum())


def test_short_step_collision_count_is_the_first_order_enskog_expectation(K, conf):
    from numba import njit

    @njit(cache=False)
    def expected(rs_seed, v, x, start, count, inv_dx, shape, chi, w_coll, dt, K_dirs):
        np.random.seed(rs_seed)
        tot = 0.0
        for i in range(v.shape[1]):
            s = 0.0
            for _ in range(K_dirs):
                z = 2.0 * np.random.random() - 1.0
                ph = 2.0 * math.pi * np.random.random()
                r = math.sqrt(1.0 - z * z)
                w0, w1, w2 = r * math.cos(ph), r * math.sin(ph), z
                cp = (int(math.floor((x[0, i] - w0) * inv_dx[0])) % shape[0]
                      + shape[0] * (int(math.floor((x[1, i] - w1) * inv_dx[1])) % shape[1]))
                cm = (int(math.floor((x[0, i] - 0.5 * w0) * inv_dx[0])) % shape[0]
                      + shape[0] * (int(math.floor((x[1, i] - 0.5 * w1) * inv_dx[1])) % shape[1]))
                viw = v[0, i] * w0 + v[1, i] * w1 + v[2, i] * w2
                e = 0.0
                for p in range(start[cp], start[cp] + count[cp]):
                    if p != i:
                        g = v[0, p] * w0 + v[1, p] * w1 + v[2, p] * w2 - viw
                        if g > 0.0:
                            e += g
                s += chi[cm] * w_coll * e
            tot += 0.5 * 4.0 * math.pi * s / K_dirs * dt
        return tot

    dt = 0.02  # about 0.05 collisions per particle: second-order terms well below the error (0.4 %)
    c = conf
    exact = expected(3, c["v"], c["x"], c["start"], c["count"], c["inv_dx"], c["shape"], c["chi"], c["w_coll"], dt, 200)
    b, _, viol = _samples(K, c, _new, dt, range(300, 380))
    mean, se = b[:, 0].mean(), b[:, 0].std(ddof=1) / math.sqrt(len(b))
    assert viol == 0
    assert se < 0.008 * exact and abs(mean - exact) < 4 * se, (mean, exact, se)


def test_the_bound_holds_at_a_long_step(K, conf):
    # about 25 collisions per particle within one step: bounds raised many times during the sweep
    _, cand, viol = _samples(K, conf, _new, 10.0, range(3))
    assert cand > 0 and viol == 0


def _equilibrium_1d(K, seed, n_part=10000, length=6.0, out=6, sub=2, phi=0.3):
    """A fresh elastic equilibrium state of a 1D box (uniform positions, unit Maxwellian), sorted, with its tables."""
    rng = np.random.default_rng(seed)
    x = rng.random((1, n_part)) * length
    v = rng.normal(size=(3, n_part))
    nc = out * sub
    shape = np.array([nc], dtype=np.int64)
    lengths = np.array([length])
    inv_dx = shape / lengths
    xs, vs = np.empty_like(x), np.empty_like(v)
    cell_tmp, cell = np.empty(n_part, np.int64), np.empty(n_part, np.int64)
    count, start = np.empty(nc, np.int64), np.empty(nc, np.int64)
    K.stream_and_sort(x, v, 0.0, lengths, inv_dx, shape, xs, vs, cell_tmp, cell, count, start)
    n = 6.0 * phi / math.pi
    chi = np.full(nc, (1.0 - 0.5 * phi) / (1.0 - phi) ** 3)  # Carnahan-Starling
    return dict(x=xs, v=vs, start=start, count=count, inv_dx=inv_dx, shape=shape, chi=chi, w_coll=n * nc / n_part,
                parent=np.arange(nc) // sub, oshape=(out,), odx=(length / out,), sub=sub)


def test_the_sweep_has_no_direction(K):
    """In an elastic equilibrium box the collisional heat flux vanishes: the stage may not carry one along its sweep.

    Cells collide one after the other, so a partner may already have collided in the step; with one order the
    stage carries a heat flux along it (before the sweep direction was drawn per call: q_x = +5.8e-3 per collision
    at 0.1 collisions per particle and step, first order in the step, in the engine).  The direction is the top
    bit of the base state's last word (uniform: :func:`dsmc.kernels.seed_state`).  Here about 0.55 collisions per
    particle in one step from fresh states, each stepped once in either direction: the two offsets are mirror
    images (their sum within 4 standard errors of 0); before the coin both were the ascending sweep and the sum was
    +0.065 +- 0.004 per collision (15 standard errors; now -0.008 +- 0.004).  Errors from the spread over 30 seeds."""
    top = np.uint64(1) << np.uint64(63)
    rows = []
    for s in range(30):
        c = _equilibrium_1d(K, 500 + s)
        base = K.seed_state(np.random.default_rng(900 + s))
        q = []
        for bit in (np.uint64(0), top):
            b = base.copy()
            b[3] = (b[3] & ~top) | bit
            cs = np.zeros((9, 6))
            r = K.enskog_stage(b, c["v"].copy(), c["x"], c["start"], c["count"], c["inv_dx"], c["shape"], c["chi"],
                               c["w_coll"], 0.055, 1.0, c["parent"], cs, True, c["oshape"], c["odx"], c["sub"])
            assert r[2] == 0 and r[1] > 0.25 * 10000 / 2
            q.append(cs.sum(axis=1)[6:9] / r[1])
        rows.append([*q[0], *q[1]])
    a = np.array(rows)
    up, down = a[:, :3], a[:, 3:]
    se = lambda z: z.std(axis=0, ddof=1) / math.sqrt(len(z))  # noqa: E731
    both = up + down
    # each direction alone carries q along its sweep (the check has the power to see it) ...
    assert up[:, 0].mean() > 4 * se(up)[0] and down[:, 0].mean() < -4 * se(down)[0], (up.mean(axis=0), down.mean(axis=0))
    # ... and the two are mirror images: no direction left, nor a transverse flux
    assert np.all(np.abs(both.mean(axis=0)) < 4 * se(both)), (both.mean(axis=0), se(both))
    assert se(both)[0] < 0.25 * up[:, 0].mean()


@pytest.mark.parametrize("cells,subcells,stage", [(16, 1, "enskog_stage_threaded"), (64, 8, "enskog_stage")])
def test_engine_takes_the_cell_maximum_bound_for_crowded_cells(monkeypatch, cells, subcells, stage):
    """Above ``SceneDSMC.ENSKOG_CELL_BOUND_ABOVE`` mean particles per collision cell the engine steps with the
    cell-maximum bound (the exact partner sums of ``enskog_stage`` cost a partner-cell pass per candidate: 7.8x
    slower at 1250 per cell, measured); below it with ``enskog_stage``.  Same process either way (above)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from dsmc_cases import dsmc_scene, uniform_case

    from dsmc import kernels as K
    from dsmc.engine import SceneDSMC

    sim = SceneDSMC(dsmc_scene(uniform_case(1.0, 0.2, 16.0, cells), f"particles = 20000\nsubcells = {subcells}\nseed = 3\n"
                                                                  "scheme = \"enskog\"\n"))
    called = []
    for name in ("enskog_stage_threaded", "enskog_stage"):
        fn = getattr(K, name)
        monkeypatch.setattr(K, name, lambda *a, _fn=fn, _n=name: called.append(_n) or _fn(*a))
    sim._K = K
    sim.step()
    assert called == [stage], (called, sim.N / sim.coll_grid.ncells)


def test_output_neighbourhood_extremes_are_those_of_the_box(K):
    """The separable neighbourhood max/min of the stage's bounds (x, then y, then z) equals the extreme over the
    periodic box of output cells within ``Ro`` at once (a reference from shifted copies), in 1D-3D, for
    neighbourhoods narrower and wider than the grid."""
    rng = np.random.default_rng(4)
    for oshape, Ro in [((16,), (1,)), ((16,), (9,)), ((8, 5), (1, 2)), ((4, 3, 6), (1, 3, 2)), ((2, 2), (1, 1))]:
        n = int(np.prod(oshape))
        src = rng.random((6, n))
        box = src.reshape((6,) + oshape[::-1])  # flat ids x fastest: the last numpy axis is x
        for use_min in (False, True):
            dst, tmp = np.empty_like(src), np.empty_like(src)
            K._out_neighbourhood(src, dst, np.array(oshape, dtype=np.int64), np.array(Ro, dtype=np.int64), use_min, tmp)
            ref = box
            for a, (na, r) in enumerate(zip(oshape, Ro)):
                offs = range(na) if 2 * r + 1 >= na else range(-r, r + 1)
                shifted = np.stack([np.roll(ref, -k, axis=box.ndim - 1 - a) for k in offs])
                ref = shifted.min(axis=0) if use_min else shifted.max(axis=0)
            assert np.array_equal(dst, ref.reshape(6, n)), (oshape, Ro, use_min)


def test_reused_work_arrays_carry_nothing_between_calls(K, conf):
    """The engine keeps one ``EnskogWork`` for the stage's per-step arrays: a step with reused arrays (after a call on
    other particles and another grid) is bit for bit the step with fresh ones; ``omega_max`` is the paper's omega at
    the bound at the start of the step, computed here from the cell sums in numpy.  Here the empty cells have the
    largest chi (chi is taken at the contact midpoint's cell, which may hold no particle: the bound's chi is the
    largest of every cell around, empty or not)."""
    c = dict(conf, chi=conf["chi"] + 2.0 * (conf["count"] == 0))
    work = K.EnskogWork()
    other = _equilibrium_1d(K, 11)
    K.enskog_stage(K.seed_state(np.random.default_rng(1)), other["v"].copy(), other["x"], other["start"], other["count"],
                   other["inv_dx"], other["shape"], other["chi"], other["w_coll"], 0.1, 0.9, other["parent"],
                   np.zeros((9, 6)), True, other["oshape"], other["odx"], other["sub"], work)
    out = []
    for w in (work, None, work):  # the last call leaves its bounds in work
        v = c["v"].copy()
        cs = np.zeros((9, OUT * OUT))
        r = K.enskog_stage(K.seed_state(np.random.default_rng(5)), v, c["x"], c["start"], c["count"], c["inv_dx"],
                           c["shape"], c["chi"], c["w_coll"], 0.3, 0.9, c["parent"], cs, True, (OUT, OUT),
                           (L / OUT, L / OUT), SUB, w)
        out.append((r, v, cs))
    for r, v, cs in out[1:]:
        assert r == out[0][0] and np.array_equal(v, out[0][1]) and np.array_equal(cs, out[0][2])
    # omega_max = max over output cells holding particles of 2 * 2 pi w_coll chib (sum_k M_k / 2 + nb vmax_o / 4) dt
    vv, start, count, parent = c["v"], c["start"], c["count"], c["parent"]
    cell = np.repeat(np.arange(count.size), count)
    Q = [np.maximum(*(np.bincount(cell, np.maximum(s * vv[k], 0.0), minlength=count.size) for s in (1, -1)))
         for k in range(3)]
    sp = np.sqrt((vv * vv).sum(axis=0))
    own = lambda a: np.maximum.reduceat(a[np.argsort(parent, kind="stable")], np.arange(0, count.size, SUB * SUB))  # noqa: E731
    oshape, odx = (OUT, OUT), (L / OUT, L / OUT)
    ids = np.arange(OUT * OUT)
    nbh = lambda a: K.neighbourhood_max(a, ids, oshape, odx)  # noqa: E731
    # the bounds at the start of the step (the work arrays keep them: only their copy M is raised during the step);
    # the stage sums Q_k as (sum |v_k| + |sum v_k|) / 2: the same value to round-off
    for k in range(3):
        np.testing.assert_allclose(work.nbh[k], nbh(own(Q[k])), rtol=1e-13)
    assert np.array_equal(work.nbh[3], nbh(own(count.astype(float))))
    assert np.array_equal(work.nbh[4], nbh(own(c["chi"])))  # over every cell, the empty ones too
    M = sum(nbh(own(Q[k])) for k in range(3))
    vmax_o = np.zeros(OUT * OUT)
    np.maximum.at(vmax_o, parent[cell], sp)
    om = 2 * 2 * math.pi * c["w_coll"] * nbh(own(c["chi"])) * (0.5 * M + 0.25 * nbh(own(count.astype(float))) * vmax_o) * 0.3
    held = np.bincount(parent, count, minlength=OUT * OUT) > 0
    np.testing.assert_allclose(out[0][0][5], om[held].max(), rtol=1e-12)


def test_engine_step_sorts_the_streamed_particles_by_cell(monkeypatch):
    """The engine's Enskog step streams inside the counting sort (``stream_counts`` + ``stream_sort_planned``):
    the stage gets exactly the streamed particles in the stable counting-sort order of the reference
    ``stream_and_sort`` (positions, velocities, starts and counts, bit for bit)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from dsmc_cases import dsmc_scene, uniform_case

    from dsmc import kernels as K
    from dsmc.engine import SceneDSMC

    sim = SceneDSMC(dsmc_scene(uniform_case(0.9, 0.1, 16.0, 8, dim=2), "particles = 8000\nsubcells = 3\nseed = 3\n"
                                                                           "scheme = \"enskog\"\n"))
    seen = []
    stage = K.enskog_stage
    monkeypatch.setattr(K, "enskog_stage", lambda *a: seen.append((a[1].copy(), a[2].copy(), a[3].copy(),
                                                                   a[4].copy())) or stage(*a))
    sim._K = K
    for _ in range(12):
        x0, v0 = sim.x.copy(), sim.v.copy()
        sim.step()
        g = sim.coll_grid
        xs, vs = np.empty_like(x0), np.empty_like(v0)
        cell = np.empty(sim.N, np.int64)
        count, start = np.empty(g.ncells, np.int64), np.empty(g.ncells, np.int64)
        K.stream_and_sort(x0, v0, sim.last_dt, sim._lengths, sim._inv_dx, sim._shape, xs, vs, np.empty(sim.N, np.int64),
                          cell, count, start)
        v_in, x_in, start_in, count_in = seen[-1]
        assert np.array_equal(x_in, xs) and np.array_equal(v_in, vs) and np.array_equal(sim.x, xs)
        assert np.array_equal(start_in, start) and np.array_equal(count_in, count)
        assert np.array_equal(sim.index.cell, cell)
    assert len(seen) == 12
