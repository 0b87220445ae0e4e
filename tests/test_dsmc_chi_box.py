"""The density chi sees at a contact midpoint (``dsmc.chi_width``): the box mean of the smoothed collision-cell
densities (dsmc.spatial.box_mean and its compiled twin), the rule's plumbing in the engine, and what it is for: a
convex chi of a noisy 2.4-particle cell density raises the Enskog collision rate by chi''/2 var(n), the box does not."""
from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pytest

from dsmc_cases import dsmc_scene, uniform_case

CASES = [((640, 64), (2, 2), (True, True)), ((17,), (3,), (False,)), ((9, 7, 5), (1, 2, 3), (True, False, True)),
         ((6, 5), (4, 1), (True, False)), ((3, 4), (5, 5), (True, True)), ((3, 4), (5, 5), (False, False)),
         ((8, 9, 10), (2, 0, 2), (False, True, False))]


def _direct(values, shape, h, periodic):
    """The box mean by explicit loops over each cell's box (the separable passes' product box; on a non-periodic
    axis symmetric, ``min(h, i, n - 1 - i)`` cells a side)."""
    arr = values.reshape(shape, order="F")
    out = np.empty_like(arr)
    for idx in itertools.product(*[range(n) for n in shape]):
        axes = []
        for a, (i, n) in enumerate(zip(idx, shape)):
            r = h[a] if periodic[a] else min(h[a], i, n - 1 - i)
            js = [i + j for j in range(-r, r + 1)]
            axes.append([j % n for j in js] if periodic[a] else js)
        out[idx] = np.mean([arr[c] for c in itertools.product(*axes)])
    return out.reshape(-1, order="F")


@pytest.mark.parametrize("shape,h,periodic", CASES)
def test_box_mean_reference_and_compiled(shape, h, periodic):
    """numpy reference and compiled version bit for bit; both against explicit loops (to 1e-13: another
    summation order); a constant stays constant, and a linear ramp along a wall axis too; the input is not
    changed."""
    from dsmc import kernels as K
    from dsmc.spatial import box_mean

    rng = np.random.default_rng(1)
    v = rng.random(int(np.prod(shape)))
    keep = v.copy()
    ref = box_mean(v, shape, h, periodic)
    import numba

    for threads in (1, 2) if numba.config.NUMBA_NUM_THREADS >= 2 else (1,):
        K.set_threads(threads)
        try:
            got = K.box_mean(v, shape, h, periodic)
        finally:
            K.set_threads(None)
        assert np.array_equal(got, ref)
    assert np.array_equal(v, keep)
    if np.prod(shape) <= 600:
        np.testing.assert_allclose(ref, _direct(v, shape, h, periodic), rtol=1e-13)
    np.testing.assert_allclose(box_mean(np.full_like(v, 0.3), shape, h, periodic), 0.3, rtol=1e-15)
    if not all(periodic):  # a linear profile along a wall axis is kept exactly: symmetric boxes, no first-order bias
        a = periodic.index(False)
        ramp = np.indices(shape)[a].reshape(-1, order="F").astype(float)
        np.testing.assert_allclose(box_mean(ramp, shape, h, periodic), ramp, rtol=1e-13, atol=1e-13)


def test_box_halfwidths():
    from dsmc.spatial import box_halfwidths

    assert box_halfwidths(1.0, (0.256, 0.256)) == (2, 2)  # 5 x 5 cells: 1.28 sigma
    assert box_halfwidths(1.0, (1.28,)) == (0,)  # a cell wider than sigma: the cell alone
    assert box_halfwidths(0.0, (0.1, 0.1, 0.1)) == (0, 0, 0)


def _sim(width, kernel="numba", N=61440, seed=5, step=0.5, alpha=1.0):
    """A uniform 2D box of 40 sigma, 8 x 8 output cells of 20 x 20 collision cells of 0.25 sigma: 2.4 particles per
    collision cell, as in the 1e6-particle cluster_2d scene."""
    from dsmc.engine import SceneDSMC

    body = uniform_case(alpha, 0.1, 40.0, 8, dim=2)
    sc = dsmc_scene(body, f"particles = {N}\nstep = {step}\nchi_width = {width}\nseed = {seed}\nsubcells = 20\n"
                          f"kernel = \"{kernel}\"")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return SceneDSMC(sc, 0)


def test_the_engine_evaluates_chi_at_the_box_mean_and_width_0_is_the_cell():
    """The compiled step's chi (one pass, dsmc.kernels.smoothed_cells) against the closure at the reference's
    densities, for chi_width 1 (box of 5 x 5 cells) and 0 (the cell's own smoothed density, the rule before)."""
    from dsmc.spatial import box_mean
    from granhydro.closures import phi_from_n

    for width in (1.0, 0.0):
        sim = _sim(width, N=61440)
        for _ in range(3):
            sim.step()
        count = sim.index.count
        n_new, phi, chi = sim._smoothed_chi(count, sim.s)
        n_ref = sim.density.relaxed(count * sim.w_coll)
        assert np.array_equal(n_new, n_ref)
        shape, h, per = sim._chi_box()
        if width:
            assert h == (2, 2) and per == (True, True)
            n_chi = box_mean(n_ref, shape, h, per)
        else:
            assert h is None
            n_chi = n_ref
        assert np.array_equal(phi, phi_from_n(n_chi)) and np.array_equal(chi, sim.closure.chi(phi_from_n(n_chi)))
        _, phi_np = sim._smoothed(count * sim.w_coll, sim.s)  # the numpy step's densities
        assert np.array_equal(phi_np, phi)


def test_the_box_removes_the_convexity_bias_of_the_collision_rate():
    """Elastic uniform gas, 2.4 particles per collision cell, step 0.5 (smoothed-density noise 34 %): the Enskog
    collision frequency per particle against 4 sqrt(pi) chi(n) n sqrt(T).  Theory for the noise: a convex chi of a
    noisy density estimate is high on average by chi''/(2 chi) var(n_chi) (second order).  chi of the cell's own
    density (chi_width = 0) against the default box (chi_width = 1 sigma: 25 cells), same seeds: their difference
    agrees with the two rules' predicted terms (from the measured variances; +0.6 %) within 3 standard errors and
    is resolved (above 3); the box's rate agrees with theory within 3 standard errors.  3 seeds x 60 steps."""
    from dsmc.spatial import box_mean
    from granhydro.closures import get_closure

    cs = get_closure("carnahan_starling")

    def chi(n):
        return float(cs.chi(np.array([math.pi * n / 6.0]))[0])

    res = {}
    for width in (0.0, 1.0):
        ex, pred, coll_total = [], [], 0
        for seed in range(3):
            sim = _sim(width, seed=seed)
            for _ in range(3):
                sim.step()
            c0, t0 = sim.collisions, sim.time
            for _ in range(60):
                sim.step()
            coll = sim.collisions - c0
            coll_total += coll
            n = sim.n_mean
            omega = 4.0 * math.sqrt(math.pi) * chi(n) * n * math.sqrt(sim.internal_T())
            ex.append(2.0 * coll / sim.N / (sim.time - t0) / omega - 1.0)
            dn = 1e-3 * n
            c2 = (chi(n + dn) - 2.0 * chi(n) + chi(n - dn)) / dn**2
            shape, h, per = sim._chi_box()
            n_chi = sim.density.n_bar if h is None else box_mean(sim.density.n_bar, shape, h, per)
            pred.append(0.5 * c2 / chi(n) * float(np.var(n_chi)))
        # the collision count is Poisson: relative error 1/sqrt(collisions)
        res[width] = (float(np.mean(ex)), float(np.mean(pred)), 1.0 / math.sqrt(coll_total))
    (ex0, pred0, se0), (ex1, pred1, se1) = res[0.0], res[1.0]
    se = math.hypot(se0, se1)
    assert pred0 > 0.005 and pred1 < 0.1 * pred0, res
    assert ex0 - ex1 > 3.0 * se, res
    assert abs((ex0 - ex1) - (pred0 - pred1)) < 3.0 * se, res
    assert abs(ex1) < 3.0 * se1, res


@pytest.mark.parametrize("kernel", ["numba", "numpy"])
def test_a_cell_beyond_the_closure_range_is_valid_when_its_box_is_not(kernel):
    """chi sees box means, so one collision cell's smoothed density may pass the closure's phi_max (0.49) while
    its box stays in range: the step goes on, and the diagnostics (cell_over_l, step_local) and the automatic
    cells take the range's edge instead of raising.  A box beyond the range is still the step's DSMCError."""
    from dsmc.engine import DSMCError
    from dsmc.observables import diagnostics
    from granhydro.closures import n_from_phi

    sim = _sim(1.0, kernel=kernel, step=0.1)
    sim.step()
    sim.density.n_bar[123] = float(n_from_phi(0.7))  # one cell at phi 0.7: its 5 x 5 box at about 0.125
    sim.step()
    row = diagnostics(sim)
    assert math.isfinite(row["cell_over_l"]) and math.isfinite(row["step_local"])
    from dsmc.cellsize import local_subcells

    assert local_subcells(sim.scene, float(n_from_phi(0.7)), sim.subcells)[1] >= 1  # at the range's edge
    sim.density.n_bar[:] = float(n_from_phi(0.6))
    with pytest.raises(DSMCError, match="exceeds the carnahan_starling closure's range"):
        sim.step()
