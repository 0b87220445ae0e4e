"""dsmc: collision kernel, homogeneous cooling state statistics, CLI.

Physics tests compare against kinetic theory (docs/theory.md) in units of the
block-averaged standard error of fixed-seed runs (tolerance 4 sigma unless
stated), with statistics large enough that the stated tolerances bite.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from dsmc.analysis import analyse
from dsmc.collisions import (
    Direction,
    collide,
    draw_candidates,
    first_for_both,
    kernel_directions,
    process_candidates,
    process_sequential,
    uniform_directions,
)
from dsmc.hcs import DEFAULT_STEP, HCSConfig, HCSRun, Init
from dsmc.stats import a2_first_sonine, block_average, cooling_rate_per_collision

NSIG = 4.0


def run(alpha, particles=20_000, collisions=60.0, transient=10.0, **kw):
    sim = HCSRun(HCSConfig(alpha=alpha, particles=particles, **kw))
    sim.run(collisions)
    return sim, analyse(sim, transient)


# --------------------------------------------------------------------------- kernel
def test_collision_rule_conserves_momentum_and_loses_eq3_energy():
    rng = np.random.default_rng(3)
    m = 1000
    v = rng.normal(size=(3, 2 * m))
    a, b = np.arange(m), np.arange(m, 2 * m)
    s = uniform_directions(rng, m)
    alpha = 0.6
    p0 = v[:, a] + v[:, b]
    e0 = 0.5 * (np.sum(v[:, a] ** 2, axis=0) + np.sum(v[:, b] ** 2, axis=0))
    g = v[:, a] - v[:, b]
    gs_expected = np.sum(g * s, axis=0)
    gs, _ = collide(v, a, b, s, alpha)
    np.testing.assert_allclose(gs, gs_expected, rtol=1e-13)
    np.testing.assert_allclose(v[:, a] + v[:, b], p0, atol=1e-13)
    e1 = 0.5 * (np.sum(v[:, a] ** 2, axis=0) + np.sum(v[:, b] ** 2, axis=0))
    np.testing.assert_allclose(e0 - e1, 0.25 * (1 - alpha**2) * gs**2, atol=1e-12)
    # normal relative velocity is reversed and multiplied by alpha; tangential kept
    g1 = v[:, a] - v[:, b]
    np.testing.assert_allclose(np.sum(g1 * s, axis=0), -alpha * gs, atol=1e-12)
    np.testing.assert_allclose(g1 - np.sum(g1 * s, 0) * s, g - gs * s, atol=1e-12)


def test_kernel_directions_follow_cosine_law():
    """p(s) ~ g^.s on the hemisphere: mu = g^.s has pdf 2 mu, <mu> = 2/3, <mu^2> = 1/2."""
    rng = np.random.default_rng(5)
    m = 200_000
    g = rng.normal(size=(3, m))
    s = kernel_directions(g, uniform_directions(rng, m))
    np.testing.assert_allclose(np.sum(s * s, axis=0), 1.0, rtol=1e-12)
    mu = np.sum(g * s, axis=0) / np.linalg.norm(g, axis=0)
    assert mu.min() >= -1e-12
    for k, exact in ((1, 2 / 3), (2, 1 / 2)):
        x = mu**k
        assert abs(x.mean() - exact) < NSIG * x.std() / math.sqrt(m)
    # azimuth about g is uniform: the component along a fixed perpendicular averages to 0
    e = np.cross(g.T, np.array([0.0, 0.0, 1.0])).T
    e /= np.linalg.norm(e, axis=0)
    x = np.sum(s * e, axis=0)
    assert abs(x.mean()) < NSIG * x.std() / math.sqrt(m)


def test_first_for_both_is_conflict_free():
    rng = np.random.default_rng(1)
    N = 50
    cand = draw_candidates(rng, N, 400)
    scratch = np.full(N, np.iinfo(np.int64).max)
    order = np.arange(400)
    ready = first_for_both(cand.i, cand.j, order, scratch)
    sel = np.concatenate((cand.i[ready], cand.j[ready]))
    assert np.unique(sel).size == sel.size
    assert (scratch == np.iinfo(np.int64).max).all()
    # and maximal: every candidate not selected has an earlier one sharing a particle
    for k in np.flatnonzero(~ready):
        earlier = set(cand.i[:k]) | set(cand.j[:k])
        assert cand.i[k] in earlier or cand.j[k] in earlier


@pytest.mark.parametrize("direction", list(Direction))
def test_rounds_reproduce_the_sequential_process(direction):
    """Many candidates per particle (several collisions per particle per step): same result as one by one."""
    rng = np.random.default_rng(11)
    N, m = 300, 3000
    v0 = rng.normal(size=(3, N))
    g_max = 2.0 * np.sqrt(np.max(np.sum(v0 * v0, axis=0)))
    cand = draw_candidates(rng, N, m)
    v_round, v_seq = v0.copy(), v0.copy()
    r1 = process_candidates(v_round, cand, g_max, 0.5, np.full(N, np.iinfo(np.int64).max), direction)
    r2 = process_sequential(v_seq, cand, g_max, 0.5, direction)
    assert r1.accepted == r2.accepted > 0.5 * N  # several collisions per particle in this "step"
    assert r1.rounds > 5
    np.testing.assert_allclose(v_round, v_seq, rtol=0, atol=1e-12)
    assert r1.energy_lost == pytest.approx(r2.energy_lost, rel=1e-12)


# --------------------------------------------------------------------------- elastic
def test_elastic_conserves_energy_and_momentum():
    sim = HCSRun(HCSConfig(alpha=1.0, particles=2000, seed=4))
    v = sim.engine.v
    e0 = 0.5 * np.sum(v * v)
    p0 = v.sum(axis=1).copy()
    sim.run(50.0)
    e1 = 0.5 * np.sum(sim.engine.v**2)
    assert sim.collisions > 45_000
    assert sim.engine.log_scale == 0.0  # elastic: never rescaled
    assert abs(e1 - e0) / e0 < 1e-12
    # momentum: conserved pair by pair up to round-off, |P| / (N v_rms) at the 1e-16 level
    dp = np.abs(sim.engine.v.sum(axis=1) - p0).max()
    assert dp / (2000 * math.sqrt(3.0)) < 1e-13


def test_equal_speeds_relax_to_maxwellian():
    sim = HCSRun(HCSConfig(alpha=1.0, particles=20_000, init=Init.EQUAL_SPEEDS, seed=2))
    sim.run(42.0)
    assert sim.samples[0].a2 == pytest.approx(-0.4, abs=1e-3)  # exact up to the removed mean velocity
    st = analyse(sim, transient=8.0)
    assert abs(st.a2.mean) < NSIG * st.a2.stderr
    assert st.a2.stderr < 0.003
    assert abs(st.tail_ratio.mean - 1.0) < NSIG * st.tail_ratio.stderr
    assert st.cooling_rate.mean == pytest.approx(0.0, abs=1e-12)


# --------------------------------------------------------------------------- collision frequency
@pytest.mark.parametrize("alpha,phi", [(1.0, 0.01), (1.0, 0.2), (0.5, 0.2)])
def test_collision_frequency_matches_enskog(alpha, phi):
    sim, st = run(alpha, particles=20_000, collisions=70.0, phi=phi, seed=7)
    theory = st.frequency_ratio_theory  # 1 - a2/16 with the measured a2
    assert st.frequency_ratio.stderr < 0.002
    assert abs(st.frequency_ratio.mean - theory) < NSIG * st.frequency_ratio.stderr
    assert st.violations == 0
    if phi == 0.2:
        assert sim.config.chi == pytest.approx((1 - 0.1) / 0.8**3)


# --------------------------------------------------------------------------- Haff
@pytest.mark.parametrize("alpha", [0.9, 0.7, 0.5])
def test_haff_cooling_rate_per_collision(alpha):
    _, st = run(alpha, particles=20_000, collisions=80.0, seed=21)
    theory = cooling_rate_per_collision(alpha, st.a2.mean)
    assert st.cooling_rate.stderr < 0.003 * theory
    assert abs(st.cooling_rate.mean - theory) < NSIG * st.cooling_rate.stderr
    # the a2 correction is resolved where it matters (alpha = 0.5: 1.3 %)
    if alpha == 0.5:
        assert abs(st.cooling_rate.mean - cooling_rate_per_collision(alpha, 0.0)) > NSIG * st.cooling_rate.stderr


# --------------------------------------------------------------------------- a2(alpha)
A2_ALPHAS = [0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9]


@pytest.fixture(scope="module")
def a2_table():
    return {a: run(a, particles=10_000, collisions=150.0, seed=31)[1] for a in A2_ALPHAS}


@pytest.mark.parametrize("alpha", A2_ALPHAS)
def test_a2_close_to_first_sonine(a2_table, alpha):
    st = a2_table[alpha]
    tol = 0.02 if alpha < 0.5 else 0.01
    assert st.a2.stderr < tol / 4
    assert abs(st.a2.mean - a2_first_sonine(alpha)) < tol


def test_a2_sign_change_near_1_over_sqrt2(a2_table):
    assert a2_table[0.6].a2.mean > NSIG * a2_table[0.6].a2.stderr
    assert a2_table[0.8].a2.mean < -NSIG * a2_table[0.8].a2.stderr


# --------------------------------------------------------------------------- step size
def test_step_size_convergence_alpha_05():
    """a2 and the cooling rate at four step sizes: fit the slope, extrapolate to zero step."""
    steps = np.array([0.05, DEFAULT_STEP, 0.4, 1.0])
    a2, a2e, rate, ratee = [], [], [], []
    for k, s in enumerate(steps):
        _, st = run(0.5, particles=20_000, collisions=70.0, step=float(s), seed=100 + k)
        a2.append(st.a2.mean)
        a2e.append(st.a2.stderr)
        rate.append(st.cooling_rate.mean)
        ratee.append(st.cooling_rate.stderr)
    for y, e, tol in ((np.array(a2), np.array(a2e), 0.002), (np.array(rate), np.array(ratee), 0.002 * np.mean(rate))):
        w = 1.0 / e**2
        A = np.vstack([np.ones_like(steps), steps]).T
        cov = np.linalg.inv(A.T @ (A * w[:, None]))
        c0, c1 = cov @ (A.T @ (w * y))
        dev = c1 * DEFAULT_STEP  # default step minus the zero-step extrapolation
        dev_se = math.sqrt(cov[1, 1]) * DEFAULT_STEP
        assert dev_se < tol / 3  # the test resolves the threshold
        assert abs(dev) < tol
        assert abs(c1) < NSIG * math.sqrt(cov[1, 1])  # no step dependence at all, within statistics


# --------------------------------------------------------------------------- state / restart
def test_state_roundtrip_continues_identically():
    """The checkpoint state (engine + samples) continues the run bit for bit, through a saved file."""
    from granhydro.output import load_checkpoint, save_checkpoint

    cfg = HCSConfig(alpha=0.7, particles=1000, seed=9)
    a = HCSRun(cfg)
    a.run(10.0)
    arrays, meta = a.state()
    meta.update(step=a.steps, time=a.engine.time, scaled_time=a.engine.s)
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        p = save_checkpoint(Path(d) / "c.npz", arrays, meta)
        b = HCSRun(cfg, load_checkpoint(p))
    a.run(20.0)
    b.run(20.0)
    np.testing.assert_array_equal(a.engine.v, b.engine.v)
    assert a.engine.time == b.engine.time and a.engine.log_scale == b.engine.log_scale
    sa, sb = a.series(), b.series()
    for k in sa:
        np.testing.assert_array_equal(sa[k], sb[k])
    np.testing.assert_array_equal(a.histograms(), b.histograms())


def test_checkpoint_of_the_tracked_temperature_old_and_new_format():
    """The 0D checkpoint keeps only the tracked internal temperature (``tracked``: a number); a checkpoint of the
    earlier format (``[T, max |v|^2]``, the speed bound never read) loads and continues bit for bit the same."""
    cfg = HCSConfig(alpha=0.7, particles=1000, seed=9)
    a = HCSRun(cfg)
    a.run(3.25)
    arrays, meta = a.state()
    meta.update(step=a.steps, time=a.engine.time, scaled_time=a.engine.s)
    assert a.steps % a.engine.REFRESH_EVERY and isinstance(meta["tracked"], float)  # between refreshes: it matters
    old = dict(meta, tracked=[meta["tracked"], 123.0])
    b, c = HCSRun(cfg, (arrays, meta)), HCSRun(cfg, (arrays, old))
    for sim in (a, b, c):
        sim.run(8.0)
    for sim in (b, c):
        np.testing.assert_array_equal(a.engine.v, sim.engine.v)
        assert a.engine.time == sim.engine.time and a.engine.log_scale == sim.engine.log_scale


def test_long_run_rescales_without_underflow():
    sim = HCSRun(HCSConfig(alpha=0.3, particles=200, step=1.0, seed=1))
    sim.run(2600.0)  # physical T ~ exp(-0.30 * 2600), far below the smallest double
    log_T = sim.samples[-1].log_T
    assert log_T < -750
    assert math.isfinite(log_T)
    assert 0.5 < sim.engine.internal_T() <= 1.0 + 1e-12


# --------------------------------------------------------------------------- validation of input
@pytest.mark.parametrize(
    "kw,word",
    [({"alpha": 0.0}, "alpha"), ({"alpha": 1.2}, "alpha"), ({"alpha": 0.5, "phi": 0.6}, "phi"),
     ({"alpha": 0.5, "particles": 10}, "particles"), ({"alpha": 0.5, "step": 0.0}, "step"),
     ({"alpha": 0.5, "closure": "nope"}, "closure")],
)
def test_config_rejects_bad_input(kw, word):
    with pytest.raises(ValueError, match=word):
        HCSConfig(**kw)


def test_uniform_directions_give_the_same_gas():
    """The paper's literal selection (uniform contact point, acceptance ~ Theta(g.s) g.s) = kernel form."""
    _, st = run(0.7, particles=10_000, collisions=45.0, scheme="enskog", kernel="numpy", seed=5)
    assert abs(st.frequency_ratio.mean - st.frequency_ratio_theory) < NSIG * st.frequency_ratio.stderr
    th = cooling_rate_per_collision(0.7, st.a2.mean)
    assert abs(st.cooling_rate.mean - th) < NSIG * st.cooling_rate.stderr
    assert abs(st.a2.mean - a2_first_sonine(0.7)) < 0.01


def test_block_average_error_of_correlated_series():
    """AR(1) with known integrated correlation: blocked error within 25 % of the exact one."""
    rng = np.random.default_rng(0)
    rho, n = 0.9, 2**16
    x = np.empty(n)
    x[0] = 0.0
    e = rng.normal(size=n)
    for k in range(1, n):
        x[k] = rho * x[k - 1] + e[k]
    exact = math.sqrt((1 / (1 - rho**2)) * (1 + rho) / (1 - rho) / n)
    est = block_average(x)
    assert 0.75 * exact < est.stderr < 1.35 * exact


def _ar1(rng, rho, n):
    """Unit-variance AR(1) series and the exact standard error of its mean."""
    from scipy.signal import lfilter

    x0 = rng.normal()
    e = rng.normal(size=n - 1) * math.sqrt(1 - rho * rho)
    x = np.concatenate([[x0], lfilter([1.0], [1.0, -rho], e, zi=[rho * x0])[0]])
    var = ((1 + rho) / (1 - rho) - 2 * rho * (1 - rho**n) / (n * (1 - rho) ** 2)) / n
    return x, math.sqrt(var)


def test_block_average_plateau_on_ar1_series():
    """AR(1), rho = 0.9 (integrated correlation time 9.5 samples): long series (2^18) reach the plateau and
    the error is within 15 % of the exact one in each of 10 seeds (the error of the error at the plateau
    level, 256 blocks, is ~4.4 %), 5 % on average; short ones (200 samples, the largest admissible block
    8 samples) are flagged and widened above the largest level's error."""
    rng = np.random.default_rng(12)
    long = []
    for _ in range(10):
        x, exact = _ar1(rng, 0.9, 2**18)
        est = block_average(x)
        assert est.plateau and abs(est.stderr / exact - 1) < 0.15, (est, exact)
        long.append(est.stderr / exact)
    assert abs(np.mean(long) - 1) < 0.05, long
    ratios = []
    for _ in range(50):
        x, exact = _ar1(rng, 0.9, 200)
        est = block_average(x)
        raw = max(np.std(x.reshape(-1, b).mean(axis=1), ddof=1) / math.sqrt(200 // b) for b in (1, 2, 4, 8))
        assert not est.plateau and est.stderr >= raw
        ratios.append(est.stderr / exact)
    # the widening helps but a too-short run stays an underestimate: hence the flag
    assert 0.5 < np.mean(ratios) < 1.0


def test_block_average_refuses_too_few_samples():
    with pytest.raises(ValueError, match=r"samples = 31 .* at least 32"):
        block_average(np.zeros(31))


def test_analyse_refuses_a_run_too_short_for_statistics():
    sim = HCSRun(HCSConfig(alpha=0.5, particles=1000, seed=1))
    sim.run(8.0)
    with pytest.raises(ValueError, match=r"holds \d+ samples; the statistics need at least 32: run to at least 42"):
        analyse(sim)
    with pytest.raises(ValueError, match=r"run to at least 32.5"):
        analyse(sim, transient=0.5)


@pytest.mark.validate
def test_paper_tail_population_alpha_07():
    """Brey, Dufty & Santos (1997), section 4: at alpha = 0.7 the population with v >= 3 v0 is about 16 %
    above the Maxwellian.  N = 1e5, 120 collisions per particle, statistics from 20 on; the error must be
    small enough (< 0.03) for the 4 sigma check to bite."""
    _, st = run(0.7, particles=100_000, collisions=120.0, transient=20.0, seed=1005)
    assert st.tail_ratio.stderr < 0.03
    assert abs(st.tail_ratio.mean - 1.16) < NSIG * st.tail_ratio.stderr, st.tail_ratio
