"""The compiled scene engine (dsmc.kernels, per-cell majorants) against the numpy reference path.

The two paths draw different candidates (cell by cell vs i.i.d. over the box), so they are
compared statistically: same pressure p/(nT), collision frequency, temperature and a2 within
4 combined standard errors over fixed seeds; the building blocks (sort, neighbourhood maxima,
auto cell size) exactly.
"""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from dsmc import compiled
from dsmc.scene_run import SceneDSMC
from dsmc.spatial import CellGrid
from dsmc_cases import dsmc_scene, equilibrium_observables, uniform_case

needs_numba = pytest.mark.skipif(not compiled.available(), reason="numba is not importable: the compiled engine is not checked")


def _scene(alpha, phi, L, cells, dim, dsmc, closure="carnahan_starling"):
    return dsmc_scene(uniform_case(alpha, phi, L, cells, closure, dim), dsmc)


@needs_numba
def test_stream_and_sort_is_the_cell_grid_sort():
    from dsmc import kernels as K

    rng = np.random.default_rng(3)
    N, grid = 5000, CellGrid((7, 5), (9.0, 4.0))
    x = rng.random((2, N)) * np.array([[9.0], [4.0]])
    v = rng.normal(size=(3, N))
    dt = 0.37
    xo, vo = np.empty_like(x), np.empty_like(v)
    ct, co = np.empty(N, np.int64), np.empty(N, np.int64)
    count, start = np.empty(grid.ncells, np.int64), np.empty(grid.ncells, np.int64)
    K.stream_and_sort(x, v, dt, np.array(grid.lengths), np.array([7 / 9.0, 5 / 4.0]), np.array(grid.shape), xo, vo,
                      ct, co, count, start)
    xs = np.mod(x + v[:2] * dt, np.array([[9.0], [4.0]]))
    cell = grid.cell_of(xs)
    order = np.argsort(cell, kind="stable")
    np.testing.assert_array_equal(co, cell[order])
    np.testing.assert_allclose(xo, xs[:, order], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(vo, v[:, order])
    np.testing.assert_array_equal(count, np.bincount(cell, minlength=grid.ncells))
    np.testing.assert_array_equal(start, np.cumsum(count) - count)


@needs_numba
def test_neighbourhood_max_is_the_brute_force_max_within_sigma():
    from dsmc import kernels as K

    rng = np.random.default_rng(4)
    out = CellGrid((6, 5), (3.6, 5.0))  # dx = 0.6, 1.0 sigma: reach 2 and 1 cells
    fine = out.refine(2)
    parent = out.parent(fine)
    vals = rng.random(fine.ncells)
    got = K.neighbourhood_max(vals, parent, out.shape, out.dx)
    coarse = np.zeros(out.ncells)
    np.maximum.at(coarse, parent, vals)
    c2 = coarse.reshape(5, 6)
    want = np.empty_like(c2)
    for iy in range(5):
        for ix in range(6):
            want[iy, ix] = max(c2[(iy + dy) % 5, (ix + dx) % 6] for dy in (-1, 0, 1) for dx in (-2, -1, 0, 1, 2))
    np.testing.assert_array_equal(got, want.reshape(-1))


def test_auto_subcells_keep_cells_below_a_quarter_mean_free_path_and_coarse_ones_warn():
    from granhydro.hcs import mean_free_path_l

    from dsmc.cellsize import CellSizeWarning, resolve_subcells, viscosity_bias

    sc = _scene(0.9, 0.1, 20.0, 8, 1, "particles = 20000")
    l = mean_free_path_l(0.1 * 6 / math.pi)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sub = resolve_subcells(sc)  # auto: no warning
    assert 2.5 / sub <= 0.25 * l < 2.5 / (sub - 1)  # the fewest subcells with dx <= l/4
    with pytest.warns(CellSizeWarning, match=r"dsmc.subcells = 1: .* viscosity about \+\d+ % \(\+-\d+ %\) too large"):
        resolve_subcells(_scene(0.9, 0.1, 20.0, 8, 1, "particles = 20000\nsubcells = 1"))
    with pytest.warns(CellSizeWarning, match="capped"):  # the particle floor forces coarse cells
        resolve_subcells(_scene(0.9, 0.1, 20.0, 8, 1, "particles = 100"))
    # the interpolation is monotone, zero at and below l/4 and linear beyond the last measured point
    assert viscosity_bias(0.1) == viscosity_bias(0.25) == 0.0 < viscosity_bias(0.3) < viscosity_bias(0.49)
    assert viscosity_bias(3.0) - viscosity_bias(1.96) == pytest.approx(
        (3.0 - 1.96) * (viscosity_bias(1.96) - viscosity_bias(0.98)) / (1.96 - 0.98))


def _equilibrium(kernel, seed, steps=40):
    """Elastic 2D box at phi = 0.25: pooled p* and collisional p*, collision frequency per particle."""
    sc = _scene(1.0, 0.25, 6.0, 3, 2, f"particles = 6000\nsubcells = 2\nseed = {seed}\nkernel = \"{kernel}\"")
    return equilibrium_observables(SceneDSMC(sc), steps, 4)


def _cooling(kernel, seed, steps=60):
    """Inelastic 1D Enskog box (alpha 0.6, phi 0.2): theta after the run, a2 and collisions per unit s."""
    sc = _scene(0.6, 0.2, 8.0, 4, 1, f"particles = 4000\nsubcells = 3\nseed = {seed}\nkernel = \"{kernel}\"")
    return _cooling_observables(SceneDSMC(sc), steps)


def _dilute_cooling(kernel, seed, steps=60):
    """Inelastic dilute 2D box (boltzmann closure: NTC within cells, the fused compiled step), alpha 0.6:
    theta after the run, a2 over the second half and collisions per unit s."""
    sc = _scene(0.6, 0.01, 40.0, 4, 2, f"particles = 4000\nsubcells = 2\nseed = {seed}\nkernel = \"{kernel}\"",
                closure="boltzmann")
    return _cooling_observables(SceneDSMC(sc), steps)


def _cooling_observables(sim, steps):
    a2 = []
    for k in range(steps):
        sim.step()
        if k >= steps // 2:
            a2.append(sim.diagnostics()["a2"])
    r = sim.diagnostics()
    return r["theta_mean"], float(np.mean(a2)), sim.collisions_per_particle / sim.s


@needs_numba
@pytest.mark.parametrize("observables", [_equilibrium, _cooling, _dilute_cooling],
                         ids=["elastic_2d_pressure", "inelastic_1d_cooling", "inelastic_2d_dilute_ntc"])
def test_compiled_engine_is_statistically_the_numpy_engine(observables):
    seeds = range(4)
    est = {k: np.array([observables(k, s) for s in seeds]) for k in ("numpy", "numba")}
    for q in range(3):
        a, b = est["numpy"][:, q], est["numba"][:, q]
        err = math.sqrt(a.var(ddof=1) / a.size + b.var(ddof=1) / b.size)
        assert err > 0 and abs(a.mean() - b.mean()) < 4 * err, (observables.__name__, q, a.mean(), b.mean(), err)
        assert err < 0.02 * abs(a.mean()) or q == 1  # 2 %: a real kernel bias would show (a2 is small itself)


@pytest.mark.parametrize("direction", ["kernel", "uniform"])
def test_recorded_collisions_are_the_sequential_process(direction):
    """One acceptance rule (dsmc.collisions.accept) for every numpy path: the recorded rounds give the
    sequential reference's velocities, and replaying the recorded pairs in order reproduces them."""
    from dsmc.collisions import draw_candidates, process_candidates, process_sequential

    rng = np.random.default_rng(8)
    N = 300
    v0 = rng.normal(size=(3, N))
    cand = draw_candidates(rng, N, 2000)
    g_max = 2.0 * float(np.sqrt((v0 * v0).sum(axis=0).max()))
    v_seq, v_rec = v0.copy(), v0.copy()
    st_seq = process_sequential(v_seq, cand, g_max, 0.7, direction)
    st_rec, coll = process_candidates(v_rec, cand, g_max, 0.7, np.full(N, np.iinfo(np.int64).max), direction,
                                      record=True)
    np.testing.assert_allclose(v_rec, v_seq, rtol=0, atol=1e-12)
    assert st_rec.accepted == st_seq.accepted == coll.size > 100
    v_rep = v0.copy()
    for k in range(coll.size):  # rounds record in round order: a valid sequential order
        a, b = coll.a[k], coll.b[k]
        G = 0.5 * (v_rep[:, a] + v_rep[:, b])
        v_rep[:, a] -= coll.f[k] * coll.s[:, k]
        v_rep[:, b] += coll.f[k] * coll.s[:, k]
        np.testing.assert_allclose(G, coll.G[:, k], atol=1e-12)
    np.testing.assert_allclose(v_rep, v_seq, rtol=0, atol=1e-10)


def test_restart_summary_counts_only_this_runs_collisions(tmp_path, capsys):
    """A restart's summary line gives the collisions and the rate of the restarted run, not the totals."""
    import re

    from dsmc.cli import main
    from granhydro.output import read_csv

    case = tmp_path / "c.toml"
    case.write_text("""
[material]
alpha = 0.9
phi = 0.1
[domain]
dimension = 1
length = 20.0
length_unit = "sigma"
cells = 4
[initial]
kind = "hcs"
[stop]
scaled_time = 2.0
max_steps = 12
[output]
vtk = false
progress = false
[dsmc]
particles = 400
subcells = 2
""")
    out = tmp_path / "o"
    assert main(["run", str(case), "--out", str(out), "--no-progress"]) == 0
    first = int(re.search(r"(\d+) collisions in", capsys.readouterr().out).group(1))
    assert main(["run", "--restart", str(out), "--no-progress"]) == 0
    line = capsys.readouterr().out
    second = int(re.search(r"(\d+) collisions since the restart in", line).group(1))
    cols, _ = read_csv(out / "diagnostics.csv")
    total = int(cols["collisions"][-1])
    assert first > 100 and second > 100 and first + second == total, (first, second, total, line)
