"""The threaded compiled stages of dsmc.kernels: exactness of the building blocks, independence of the
thread count, and statistical equivalence with the one-cell / serial processes (fixed seeds, errors
from the seed-to-seed spread, 4 combined standard errors).

* the threaded counting sort is bitwise the serial one;
* a run of the scene engine (0D grouped, 2D NTC over cell chunks, 2D Enskog over two-colour strips) is
  bitwise the same with 1 and 2 threads;
* the homogeneous stage with random groups keeps the one-cell process's collision rate, cooling rate
  per collision and a2 (groups of 512 particles, far smaller than the production 32768, so that a
  wrong group rate or a grouping bias would show);
* the strip-threaded Enskog stage keeps the numpy reference path's pressure and collision frequency on
  a box cut into several strips.
"""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from dsmc import compiled
from dsmc.scene_run import SceneDSMC
from dsmc_cases import assert_refused_step_keeps_state, dsmc_scene, equilibrium_observables, uniform_case

needs_numba = pytest.mark.skipif(not compiled.available(), reason="numba is not importable: the compiled stages are not checked")


@pytest.fixture
def K():
    from dsmc import kernels

    yield kernels
    kernels.set_threads(None)


def _two_threads(K) -> bool:
    import numba

    return numba.config.NUMBA_NUM_THREADS >= 2


@needs_numba
def test_threaded_sort_is_the_serial_sort(K, monkeypatch):
    monkeypatch.setattr(K, "THREAD_MIN_PARTICLES", 0)
    rng = np.random.default_rng(3)
    N, shape, lengths = 70000, np.array([37, 23]), np.array([37.0, 11.5])
    x = rng.random((2, N)) * lengths[:, None]
    v = rng.normal(size=(3, N))
    inv_dx = shape / lengths
    out = []
    for threads in (1, 2):
        K.set_threads(threads if _two_threads(K) else 1)
        arrs = (np.empty_like(x), np.empty_like(v), np.empty(N, np.int64), np.empty(N, np.int64),
                np.empty(int(shape.prod()), np.int64), np.empty(int(shape.prod()), np.int64))
        K.stream_and_sort_threaded(x, v, 0.7, lengths, inv_dx, shape, *arrs)
        out.append(arrs)
    ref = (np.empty_like(x), np.empty_like(v), np.empty(N, np.int64), np.empty(N, np.int64),
           np.empty(int(shape.prod()), np.int64), np.empty(int(shape.prod()), np.int64))
    K.stream_and_sort(x, v, 0.7, lengths, inv_dx, shape, *ref)
    for got in out:
        for k in (0, 1, 3, 4, 5):  # cell_tmp (k = 2) is scratch
            assert np.array_equal(got[k], ref[k]), k


def _scenes():
    return {
        "0d_groups": dsmc_scene("[material]\nalpha = 0.7\nphi = 0.1\n[domain]\ndimension = 0\n[initial]\nkind = \"hcs\"\n"
                                "[stop]\nscaled_time = 1000.0\n", "particles = 6000\nseed = 5\nstep = 0.3\n"),
        "2d_ntc": dsmc_scene(uniform_case(0.8, 0.01, 60.0, 6, "boltzmann", 2), "particles = 20000\nseed = 5\nsubcells = 2\n"),
        "2d_enskog_strips": dsmc_scene(uniform_case(0.8, 0.2, 24.0, 12, "carnahan_starling", 2),
                                       "particles = 20000\nseed = 5\nsubcells = 2\n"),
    }


@needs_numba
@pytest.mark.parametrize("name", ["0d_groups", "2d_ntc", "2d_enskog_strips"])
def test_engine_runs_do_not_depend_on_the_thread_count(K, name, monkeypatch):
    if not _two_threads(K):
        pytest.skip("numba has one thread here (NUMBA_NUM_THREADS=1): nothing to compare")
    monkeypatch.setattr(K, "HOMOGENEOUS_GROUP", 256)  # 23 groups of 6000 particles
    monkeypatch.setattr(K, "THREAD_MIN_PARTICLES", 0)  # threads even for these small runs
    runs = []
    for threads in (1, 2):
        K.set_threads(threads)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sim = SceneDSMC(_scenes()[name])
        for _ in range(6):
            sim.step()
        runs.append((sim.v.copy(), None if sim.x is None else sim.x.copy(), sim.collisions, sim.counters.candidates,
                     None if sim.last_coll_rows is None else sim.last_coll_rows.copy()))
    (v1, x1, c1, k1, r1), (v2, x2, c2, k2, r2) = runs
    assert c1 == c2 and k1 == k2 and c1 > 0
    assert np.array_equal(v1, v2)
    assert x1 is None or np.array_equal(x1, x2)
    assert r1 is None or np.array_equal(r1, r2)
    if name == "2d_enskog_strips":  # the box is cut into several strips (the colouring is exercised)
        sim.step()
        g = sim.coll_grid
        R = math.ceil(g.shape[1] / g.lengths[1] - 1e-12)
        assert g.shape[1] // (2 * R + sim.subcells + 1) >= 4


def _hcs(K, grouped: bool, seed: int, alpha=0.5, N=16384, C_end=50.0, transient=15.0, step=0.5):
    """A homogeneous run at kernel level, rescaled to T = 1 every step: (a2, -dlnT/dC, rate ratio)."""
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(3, N))
    v -= v.mean(axis=1, keepdims=True)
    n, chi, w = 0.1, 1.0, 0.1 / N
    rows = np.zeros((9, 1))
    vt, lab = np.empty_like(v), np.empty(N, np.int64)
    zero, cnt = np.zeros(1, np.int64), np.array([N], np.int64)
    coll = 0
    C_reg, lnT, a2s, expected = 0, 0.0, [], 0.0
    while 2.0 * coll / N < C_end:
        T = float((v * v).sum()) / (3 * N)
        dt = step / (4.0 * math.sqrt(math.pi) * chi * n * math.sqrt(T))
        if grouped:
            res = K.homogeneous_stage(K.seed_state(rng), v, vt, lab, 512, True, chi, w, dt, alpha, rows, False)
        else:
            vm = np.array([math.sqrt(float((v * v).sum(axis=0).max()))])
            res = K.ntc_stage(K.seed_state(rng), v, zero, cnt, np.array([chi]), w, vm, dt, alpha, zero, rows, False)
        T1 = float((v * v).sum()) / (3 * N)
        if 2.0 * coll / N >= transient:
            c2 = (v * v).sum(axis=0)
            a2 = 0.6 * float((c2 * c2).mean()) / float(c2.mean()) ** 2 - 1.0
            a2s.append(a2)
            lnT += math.log(T1 / T)
            C_reg += res[1]
            # expected collisions (one-cell rate, partner density (N - 1) w, (1 - a2/16) form) for this step,
            # with the step mean of sqrt(T) of Haff's law through T and T1 (sqrt T = a / (1 + b t))
            r = math.sqrt(T / T1)
            mean_sqrt_T = math.sqrt(T) * math.log(r) / (r - 1.0) if r > 1.0 else math.sqrt(T)
            expected += 0.5 * N * 4.0 * math.sqrt(math.pi) * chi * (N - 1) * w * mean_sqrt_T * (1 - a2 / 16) * dt
        coll += res[1]
        v /= math.sqrt(T1)
    return float(np.mean(a2s)), -lnT / (2.0 * C_reg / N), C_reg / expected


@needs_numba
def test_homogeneous_groups_are_statistically_the_one_cell_process(K):
    alpha = 0.5
    seeds = range(4)
    est = {g: np.array([_hcs(K, g, s) for s in seeds]) for g in (False, True)}
    for q, name in enumerate(("a2", "cooling rate per collision", "collision frequency / theory")):
        a, b = est[False][:, q], est[True][:, q]
        err = math.sqrt(a.var(ddof=1) / a.size + b.var(ddof=1) / b.size)
        assert err > 0 and abs(a.mean() - b.mean()) < 4 * err, (name, a.mean(), b.mean(), err)
    a2 = est[True][:, 0].mean()
    assert 0.035 < a2 < 0.06  # alpha = 0.5: 0.048 (docs/dsmc.md), first Sonine 0.0525
    rate = est[True][:, 1]
    theory = (1 - alpha**2) / 3 * (1 + 3 * a2 / 16) / (1 - a2 / 16)
    assert abs(rate.mean() - theory) < 4 * rate.std(ddof=1) / 2 + 1e-3 * theory, (rate.mean(), theory)
    freq = est[True][:, 2]
    assert abs(freq.mean() - 1.0) < 4 * freq.std(ddof=1) / 2 + 2e-3, freq  # a wrong group rate is off by >= 1/512


def _equilibrium_strips(kernel, seed, steps=25):
    """Elastic 2D Enskog box at phi = 0.25 cut into >= 4 strips: p*, collisional p*, collision frequency."""
    sc = dsmc_scene(uniform_case(1.0, 0.25, 24.0, 12, "carnahan_starling", 2),
                    f"particles = 12000\nsubcells = 2\nseed = {seed}\nkernel = \"{kernel}\"")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = SceneDSMC(sc)
    return equilibrium_observables(sim, steps, 5)


@needs_numba
def test_strip_threaded_enskog_is_statistically_the_numpy_engine():
    seeds = range(4)
    est = {k: np.array([_equilibrium_strips(k, s) for s in seeds]) for k in ("numpy", "numba")}
    for q in range(3):
        a, b = est["numpy"][:, q], est["numba"][:, q]
        err = math.sqrt(a.var(ddof=1) / a.size + b.var(ddof=1) / b.size)
        assert err > 0 and abs(a.mean() - b.mean()) < 4 * err, (q, a.mean(), b.mean(), err)
        assert err < 0.02 * abs(a.mean()) or q == 1


def _two_stage_ntc_step(K, sim, x, v, rng, dt):
    """The dilute step as the engine ran it before the fused path: ``stream_and_sort_threaded``, then
    ``ntc_cells_stage`` (both kept as the references); returns the new (x, v, accepted)."""
    g = sim.coll_grid
    N = sim.N
    xo, vo = np.empty_like(x), np.empty_like(v)
    count, start = np.empty(g.ncells, np.int64), np.empty(g.ncells, np.int64)
    K.stream_and_sort_threaded(x, v, dt, sim._lengths, sim._inv_dx, sim._shape, xo, vo, np.empty(N, np.int64),
                               np.empty(N, np.int64), count, start)
    chi_c = np.ones(g.ncells)  # the boltzmann closure
    res = K.ntc_cells_stage(K.seed_state(rng), vo, start, count, chi_c, sim.w_coll, dt, sim.alpha)
    return xo, vo, res[1]


@needs_numba
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_fused_dilute_step_is_bitwise_the_two_stage_step(K, dim, monkeypatch):
    """The engine's fused dilute step (stream in the sort's scatter, next counts in the collision pass) is
    bitwise the two-stage step (serial-reference sort + NTC over cell chunks), step after step, on 1 and 2
    threads, also when the velocities are changed between two steps (the planned counts are then stale:
    the sort must find out and count again) and across a change of the collision grid."""
    monkeypatch.setattr(K, "THREAD_MIN_PARTICLES", 0)
    counted = []  # the passes that counted the particles (the other steps use the collision pass's counts)
    count_chunks = K._count_chunks
    monkeypatch.setattr(K, "_count_chunks", lambda *a: counted.append(1) or count_chunks(*a))
    L, cells = {1: (60.0, 6), 2: (60.0, 6), 3: (24.0, 3)}[dim]
    sc = dsmc_scene(uniform_case(0.8, 0.01, L, cells, "boltzmann", dim), "particles = 8000\nseed = 9\nsubcells = 2\n")
    for threads in (1, 2) if _two_threads(K) else (1,):
        K.set_threads(threads)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sim = SceneDSMC(sc)
        x, v = sim.x.copy(), sim.v.copy()
        counted.clear()
        rng = np.random.default_rng()
        rng.bit_generator.state = sim.rng.bit_generator.state
        for k in range(7):
            if k == 4:  # an outside change of v between steps: the plan made in step 3 no longer fits
                sim.v[0, ::3] *= -1.0
                v[0, ::3] *= -1.0
            if k == 6:  # finer collision cells (as the automatic cells do): the plan is for the old grid
                sim._regrid(3)
            s1 = (sim.step_count + 1) * sim.ds
            dt = float(sim.hcs.physical_time(s1)) - sim.time
            c0 = sim.collisions
            sim.step()
            x, v, acc = _two_stage_ntc_step(K, sim, x, v, rng, dt)
            assert sim.collisions - c0 == acc > 0
            assert np.array_equal(sim.x, x) and np.array_equal(sim.v, v), (threads, k)
        cell = sim.coll_grid.cell_of(sim.x)  # the lazily made cell ids are those of the stored positions
        assert np.array_equal(sim.index.cell, cell) and np.all(np.diff(cell) >= 0)
        assert sim.counters.violations == 0
        assert len(counted) == 3  # the first step, after the change of v, after the new grid


@needs_numba
def test_fresh_unit_states_give_uniform_first_draws(K):
    """Every unit of work starts a fresh xoshiro256+ state each step, so its first uniform must already be
    uniform: mean 1/2 and variance 1/12 within 5 standard errors (states drawn below 2**63 gave the
    triangular s0 + s3: variance 1/24, about 170 standard errors off)."""
    from numba import njit

    @njit
    def first(states):
        out = np.empty(states.shape[0])
        for k in range(states.shape[0]):
            out[k] = K._uniform(states[k])
        return out

    n = 100_000
    for u in (first(K.unit_states(K.seed_state(np.random.default_rng(0)), n)),
              first(np.array([K.seed_state(np.random.default_rng(s)) for s in range(20_000)]))):
        m = u.size
        assert abs(u.mean() - 0.5) < 5 * math.sqrt(1 / 12 / m)
        assert abs(u.var() - 1 / 12) < 5 * math.sqrt((1 / 80 - 1 / 144) / m)


@needs_numba
def test_cell_stage_collision_count_is_the_exact_pair_rate(K):
    """NTC over cells of one cell per chunk (a fresh random state per cell and step, the case the seeding
    bias hit hardest): the collisions in a step of equilibrium velocities against the exact expectation
    (pi w dt / 2) sum over the cell's ordered pairs of |g|, within 4 standard errors (0.2 % each; the old
    seeding gave +1.1 %)."""
    rng = np.random.default_rng(11)
    Nc, ncell, w, dt = 20, 200, 0.1, 0.05
    count = np.full(ncell, Nc, np.int64)
    start = np.arange(ncell, dtype=np.int64) * Nc
    acc, expected = 0, 0.0
    for _ in range(200):
        v = rng.normal(size=(3, Nc * ncell))
        u = v.reshape(3, ncell, Nc)
        expected += 0.5 * math.pi * w * dt * float(np.sqrt(((u[:, :, :, None] - u[:, :, None, :]) ** 2).sum(0)).sum())
        acc += K.ntc_cells_stage(K.seed_state(rng), v, start, count, np.ones(ncell), w, dt, 1.0)[1]
    assert abs(acc / expected - 1.0) < 4.0 * math.sqrt(acc) / expected, (acc / expected, math.sqrt(acc) / expected)


@needs_numba
def test_fused_dilute_step_error_keeps_the_state_and_the_run(K):
    """A DSMCError in the fused dilute step (phi beyond the closure) leaves positions, velocities, densities,
    the generator and the clock untouched, and the run then continues bitwise as one that never failed."""
    sc = dsmc_scene(uniform_case(0.8, 0.01, 60.0, 6, "boltzmann", 2), "particles = 8000\nseed = 4\nsubcells = 2\n")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim, ref = SceneDSMC(sc), SceneDSMC(sc)
    for _ in range(3):
        sim.step()
        ref.step()
    assert_refused_step_keeps_state(sim, 0.001)
    sim.step()
    ref.step()
    assert np.array_equal(sim.x, ref.x) and np.array_equal(sim.v, ref.v) and sim.collisions == ref.collisions


def test_compile_note_names_a_first_compile_of_the_dsmc_kernels(monkeypatch):
    """`dsmc run` tells the user before a first run compiles the kernels (no note once they are cached)."""
    from granhydro import numba_cache

    from dsmc import compiled
    from dsmc import kernels as K

    assert compiled.compile_note("numpy") is None
    assert numba_cache.in_disk_cache(K._count_chunks) in (True, False)  # the numba internals it reads exist
    monkeypatch.setattr(numba_cache, "in_disk_cache", lambda k: False)  # a fresh install
    note = compiled.compile_note("auto")
    assert note is not None and "compiling the DSMC kernels" in note
    monkeypatch.setattr(numba_cache, "in_disk_cache", lambda k: k is K._count_chunks)  # some kernels compiled
    assert compiled.compile_note("numba") is None


def test_smoothed_cells_gives_the_floats_of_the_numpy_densities_and_chi():
    """The compiled step's one-pass densities (dsmc.kernels.smoothed_cells) against the numpy reference they replace:
    CellDensity.relaxed of count * w_coll, phi_from_n and the Carnahan-Starling chi of granhydro.closures, bit for
    bit, on 1 and 2 threads (above and below the threading threshold), and the largest phi."""
    from dsmc import kernels as K
    from dsmc.spatial import CellDensity
    from granhydro.closures import get_closure, phi_from_n

    cs = get_closure("carnahan_starling")
    rng = np.random.default_rng(3)
    for nc in (1000, 300_000):
        count = rng.poisson(2.4, size=nc).astype(np.int64)
        w = 0.0713
        dens = CellDensity(rng.uniform(0.05, 0.5, size=nc), 0.1, 1.0)
        n_ref = dens.relaxed(count * w)
        phi_ref = phi_from_n(n_ref)
        for threads in (1, 2) if _two_threads(K) else (1,):
            K.set_threads(threads)
            try:
                n, phi, chi, top = K.smoothed_cells(count, w, dens.n_bar, dens.eps, True)
                n2, phi2, chi2, top2 = K.smoothed_cells(count, w, dens.n_bar, dens.eps, False)
            finally:
                K.set_threads(None)
            assert np.array_equal(n, n_ref) and np.array_equal(phi, phi_ref)
            assert np.array_equal(chi, cs.chi(phi_ref))
            assert top == float(phi_ref.max()) and top2 == top and chi2 is None
            assert np.array_equal(n2, n_ref) and np.array_equal(phi2, phi_ref)
