"""The DSMC engine with walls and gravity (dsmc/walls.py hooked into dsmc/engine.py): checks against theory.

Fixed seeds; statistical tolerances in units of a measured standard error (batch means of
consecutive stretches of the steady run, ``BATCHES`` batches; the batch error is itself uncertain
by ~1/sqrt(2 (BATCHES - 1)), hence the 4-sigma bounds).

* bookkeeping: closed walls keep every particle in the box (mass exactly), and the total energy
  (kinetic + potential) changes by exactly the thermal walls' input minus the collisional loss;
* alpha = 1, dilute, between two thermal walls at T_w (start at T0 != T_w): uniform n and T = T_w;
* alpha = 1, dilute, thermal floor under gravity, specular lid: the isothermal barometric profile
  n(z) ~ exp(-m g z / T_w), cell-averaged;
* alpha = 1, Enskog (phi = 0.1) between thermal walls: the wall's pressure (its momentum flux)
  equals the bulk Enskog pressure n T (1 + 4 phi chi) (the contact theorem; it holds only if no
  collision reaches across a wall: contact points beyond a wall are rejected);
* alpha = 0.9 between heated plates, steady: wall input rate = collisional dissipation rate (validate);
* a replica rebuilt from its checkpoint state continues bit for bit (wall counters included).
"""
import math

import numpy as np
import pytest

from granhydro.closures import get_closure, n_from_phi, phi_from_n
from granhydro.scene import parse_scene

BATCHES = 16

PLATES = """
[material]
alpha = {alpha}
phi = {phi}
closure = "{closure}"
T0 = {T0}

[domain]
dimension = 1
length = {L}
length_unit = "{unit}"
cells = {cells}

[initial]
kind = "hcs"

[numerics]
variables = "physical"
time_scheme = "fipy_euler"

[walls]
x_lo = "thermal"
x_hi = "{hi}"
T_w = {T_w}
gravity = {g}

[dsmc]
particles = {N}
seed = {seed}
"""


def _scene(alpha=1.0, phi=0.02, closure="boltzmann", T0=1.0, L=4.0, unit="l", cells=8, hi="thermal", T_w=1.5, g=0.0,
           N=5000, seed=1):
    return parse_scene(PLATES.format(**locals()))


def _run(scene, steps, sample_from, every=4, rows=False):
    """Run one replica; per-batch cell profiles (n, T) and the cumulative wall columns at each batch edge."""
    from dsmc.engine import SceneDSMC

    sim = SceneDSMC(scene, 0)
    nc = sim.out_grid.ncells
    S, out_rows = [], []
    for k in range(steps):
        sim.step()
        if k >= sample_from and (k - sample_from) % every == 0:
            c, v = sim.out_cells(), sim.v
            cnt = np.bincount(c, minlength=nc)
            m = [np.bincount(c, v[q], minlength=nc) for q in range(3)]
            e = np.bincount(c, np.sum(v * v, axis=0), minlength=nc)
            S.append(np.vstack([cnt] + m + [e]))
            if rows:
                out_rows.append(sim.diagnostics())
    S = np.array(S)
    prof = []
    for b in np.array_split(np.arange(len(S)), BATCHES):
        tot = S[b].sum(axis=0)
        U = tot[1:4] / tot[0]
        prof.append((tot[0] / len(b) * sim.w_out, (tot[4] / tot[0] - np.sum(U * U, axis=0)) / 3.0))
    P = np.array(prof)  # (batches, 2, cells)
    sim.batches = P  # per-batch profiles (a box mean's error: the spread of its batch values)
    return sim, P.mean(axis=0), P.std(axis=0, ddof=1) / math.sqrt(BATCHES), out_rows


def test_closed_walls_keep_mass_and_balance_energy_exactly():
    """Gravity, a thermal floor, a specular lid, the Enskog stage: no particle leaves, and
    E(t) - E(0) = wall input - collisional loss to round-off (the measured wall heat is the true one)."""
    from dsmc.engine import SceneDSMC

    scene = _scene(alpha=0.8, phi=0.04, closure="carnahan_starling", L=20.0, unit="sigma", cells=16, hi="specular",
                   T_w=1.0, g=0.1, N=4000)
    sim = SceneDSMC(scene, 0)
    r0 = sim.diagnostics()
    E0 = r0["energy"] + r0["potential_energy"]
    for _ in range(150):
        sim.step()
    r = sim.diagnostics()
    assert sim.x.shape == (1, 4000) and r["outside"] == 0 and r["mass"] == r0["mass"]
    assert np.all((sim.x >= 0) & (sim.x < 20.0))
    dE = r["energy"] + r["potential_energy"] - E0
    assert r["collisional_loss"] > 0.1 * E0 and r["wall_energy_x_lo"] > 0.1 * E0  # both really happened
    assert abs(dE - (r["wall_energy_in"] - r["collisional_loss"])) < 1e-10 * E0
    assert r["wall_energy_x_hi"] == 0.0  # the specular lid exchanges no energy


def test_elastic_gas_between_thermal_walls_relaxes_to_uniform_n_and_T_w():
    """alpha = 1, dilute (ntc), T0 = 1, walls at T_w = 1.5, L = 4 l: uniform n = <n>, T = T_w in every cell."""
    scene = _scene(T0=1.0, T_w=1.5)
    sim, (n, T), (se_n, se_T), _ = _run(scene, 3600, 1200)
    dn = (n - sim.n_mean) / se_n
    dT = (T - 1.5) / se_T
    assert np.max(np.abs(dn)) < 4.0, dn
    assert np.max(np.abs(dT)) < 4.0, dT
    Tb = sim.batches[:, 1].mean(axis=1)  # the box mean per batch: the cells' fluctuations are correlated
    assert abs(float(Tb.mean()) - 1.5) < 4.0 * float(Tb.std(ddof=1)) / math.sqrt(BATCHES)
    assert np.all(se_T < 0.01)  # the errors are small enough for the check to mean something (< 0.7 % of T_w)


def test_elastic_gas_under_gravity_follows_the_barometric_profile():
    """alpha = 1, dilute, thermal floor at T_w = 1, specular lid at H = 20 sigma, m g = 0.1: n(z) = C exp(-m g z/T_w)
    (cell averages of the normalised exponential), T = T_w."""
    H, g, T_w, cells = 20.0, 0.1, 1.0, 10
    scene = _scene(phi=0.01, L=H, unit="sigma", cells=cells, hi="specular", T_w=T_w, g=g, T0=1.0)
    sim, (n, T), (se_n, se_T), _ = _run(scene, 3000, 1000)
    dz = H / cells
    edges = np.arange(cells + 1) * dz
    lam = g / T_w
    # cell average of n_mean H lam exp(-lam z) / (1 - exp(-lam H))
    exact = sim.n_mean * H * (np.exp(-lam * edges[:-1]) - np.exp(-lam * edges[1:])) / (1 - np.exp(-lam * H)) / dz
    assert exact[0] / exact[-1] > 5.0  # a real stratification
    dev = (n - exact) / se_n
    assert np.max(np.abs(dev)) < 4.0, dev
    assert np.max(np.abs((T - T_w) / se_T)) < 4.0, (T - T_w) / se_T


def _bulk_enskog_pressure(n, T, closure):
    phi = phi_from_n(n)
    chi = float(get_closure(closure).chi(phi))
    return n * T * (1.0 + 4.0 * phi * chi)  # alpha = 1: p = n T (1 + 2 (1 + alpha) phi chi)


def test_enskog_wall_pressure_is_the_bulk_pressure():
    """alpha = 1, Enskog, phi = 0.1, walls at T_w = 1, L = 12 sigma: the momentum the walls give the gas per unit
    time and area equals the Enskog pressure of the bulk (the middle cells' n at T_w) within 4 standard errors,
    and T = T_w.  (With collisions wrapped periodically across the walls, the wall pressure would be the kinetic
    n_w T only, ~35 % low here; the gas then piles up at the walls until n_w T = p.)"""
    scene = _scene(phi=0.1, closure="carnahan_starling", L=12.0, unit="sigma", cells=12, T0=1.0, T_w=1.0, N=6000)
    sim, (n, T), (se_n, se_T), rows = _run(scene, 2400, 800, rows=True)
    assert np.max(np.abs((T - 1.0) / se_T)) < 4.0
    # wall pressure from the cumulative impulses, per batch
    t = np.array([r["time"] for r in rows])
    imp = np.array([0.5 * (r["wall_impulse_x_lo"] - r["wall_impulse_x_hi"]) for r in rows])
    rates = [(imp[b[-1]] - imp[b[0]]) / (t[b[-1]] - t[b[0]]) for b in np.array_split(np.arange(len(t)), BATCHES)]
    p_w, se_pw = float(np.mean(rates)), float(np.std(rates, ddof=1) / math.sqrt(BATCHES))
    mid = slice(4, 8)  # 4 sigma from each wall
    nb = float(np.mean(n[mid]))
    p_b = _bulk_enskog_pressure(nb, 1.0, "carnahan_starling")
    se_pb = p_b / nb * float(np.sqrt(np.mean(se_n[mid] ** 2) / 4))  # dp/dn ~ p/n (upper bound at phi 0.1)
    assert abs(p_w - p_b) < 4.0 * math.hypot(se_pw, se_pb), (p_w, p_b, se_pw, se_pb)
    assert abs(p_w / (nb * 1.0) - 1.0) > 0.3  # the collisional part is really there (kinetic alone is far off)
    assert n[0] > 1.1 * nb and n[-1] > 1.1 * nb  # the gas is denser at the walls


@pytest.mark.validate
def test_heated_plates_steady_energy_balance():
    """alpha = 0.9, Enskog, phi = 0.05, L = 10 l (the heated_plates_1d.toml set-up, 16 cells): in the steady state
    the walls' input rate equals the collisional dissipation rate within 3 standard errors."""
    scene = _scene(alpha=0.9, phi=0.05, closure="carnahan_starling", L=10.0, cells=16, T0=1.0, T_w=1.0, N=10000)
    sim, _, _, rows = _run(scene, 8000, 2000, every=8, rows=True)
    t = np.array([r["time"] for r in rows])
    W = np.array([r["wall_energy_in"] for r in rows])
    D = np.array([r["collisional_loss"] for r in rows])
    b = np.array_split(np.arange(len(t)), BATCHES)
    rW = np.array([(W[i[-1]] - W[i[0]]) / (t[i[-1]] - t[i[0]]) for i in b])
    rD = np.array([(D[i[-1]] - D[i[0]]) / (t[i[-1]] - t[i[0]]) for i in b])
    diff = rW - rD
    se = float(np.std(diff, ddof=1) / math.sqrt(BATCHES))
    assert abs(float(np.mean(diff))) < 3.0 * se, (rW.mean(), rD.mean(), se)
    assert se < 0.05 * rD.mean()


def test_wall_replica_continues_bit_for_bit_from_its_state():
    """A replica rebuilt from its checkpoint state (wall counters included) continues exactly as the uninterrupted one."""
    import json

    from dsmc.engine import SceneDSMC

    scene = _scene(alpha=0.9, phi=0.04, closure="carnahan_starling", L=20.0, unit="sigma", cells=16, hi="specular",
                   T_w=1.0, g=0.1, N=2000)
    a = SceneDSMC(scene, 0)
    for _ in range(40):
        a.step()
    b = SceneDSMC(scene, 0)
    for _ in range(20):
        b.step()
    meta = json.loads(json.dumps(dict(b.state_meta(), scaled_time=b.s, time=b.time)))  # as the checkpoint stores it
    c = SceneDSMC(scene, 0, (b.state_arrays(), meta))
    for _ in range(20):
        c.step()
    assert np.array_equal(a.x, c.x) and np.array_equal(a.v, c.v)
    assert a.walls.energy == c.walls.energy and a.walls.impulse == c.walls.impulse
    assert a.diagnostics()["wall_energy_in"] == c.diagnostics()["wall_energy_in"]


def test_no_slip_wall_is_bounce_back():
    """A no_slip DSMC wall reverses every velocity component at the exact hit (elastic, adiabatic, no mean slip)."""
    from dsmc.walls import free_flight

    x = np.array([[0.5, 9.0]])
    v = np.array([[-1.0, 2.0], [0.3, -0.7], [0.2, 0.1]])
    imp = {}
    heat = free_flight(x, v, 1.0, (10.0,), (("no_slip", "no_slip"),), impulse=imp)
    np.testing.assert_allclose(v, [[1.0, -2.0], [-0.3, 0.7], [-0.2, -0.1]], rtol=1e-15)
    np.testing.assert_allclose(x[0], [0.5, 9.0], atol=1e-15)  # out and back in the same time
    assert heat == {} and imp["x_lo"] == 2.0 and imp["x_hi"] == -4.0


def test_refused_wall_step_leaves_counters_and_generator_as_before(monkeypatch):
    """A step refused by DSMCError (injected at the engine's phi check, after the flight) leaves the wall counters,
    the generator state, the particles and the clocks as they were before it; the error checkpoint (the state then)
    and the replica itself, going on, give the uninterrupted run bit for bit."""
    import json

    from dsmc.engine import DSMCError, SceneDSMC

    scene = _scene(alpha=0.9, phi=0.04, closure="carnahan_starling", L=20.0, unit="sigma", cells=16, hi="specular",
                   T_w=1.0, g=0.1, N=2000)
    a = SceneDSMC(scene, 0)
    for _ in range(20):
        a.step()
    rng20, e20 = a.rng.bit_generator.state, dict(a.walls.energy)
    for _ in range(20):
        a.step()
    b = SceneDSMC(scene, 0)
    for _ in range(20):
        b.step()
    before = (dict(b.walls.energy), dict(b.walls.impulse), b.rng.bit_generator.state, b.x.copy(), b.v.copy(),
              b.step_count, b.collisions)

    def refuse(phi_max, s1):
        raise DSMCError("injected")

    monkeypatch.setattr(b, "_check_phi", refuse)
    with pytest.raises(DSMCError, match="injected"):
        b.step()
    monkeypatch.undo()
    after = (b.walls.energy, b.walls.impulse, b.rng.bit_generator.state, b.x, b.v, b.step_count, b.collisions)
    assert after[:3] == before[:3]
    assert np.array_equal(after[3], before[3]) and np.array_equal(after[4], before[4]) and after[5:] == before[5:]
    # the refused step did re-emit (so the check above could fail): the thermal base draws every step
    b2 = SceneDSMC(scene, 0)
    for _ in range(21):
        b2.step()
    assert b2.rng.bit_generator.state != rng20 and b2.walls.energy != e20
    meta = json.loads(json.dumps(dict(b.state_meta(), scaled_time=b.s, time=b.time)))  # the error checkpoint
    c = SceneDSMC(scene, 0, (b.state_arrays(), meta))
    for sim in (b, c):
        for _ in range(20):
            sim.step()
        assert np.array_equal(a.x, sim.x) and np.array_equal(a.v, sim.v)
        assert a.walls.energy == sim.walls.energy and a.walls.impulse == sim.walls.impulse
        assert a.rng.bit_generator.state == sim.rng.bit_generator.state


def test_wall_hook_flight_and_padding_equal_the_reference_and_reuse_buffers():
    """The hook's flight into reused buffers equals :func:`dsmc.walls.free_flight` on copies bit for bit (positions,
    velocities, wall energy and impulse, generator state), also on a second call with other particles; the padded
    Enskog arguments equal a fresh padding, ghost cells zero, with the same buffers from step to step."""
    from granhydro.scene import load_scene

    from dsmc.engine import SceneDSMC
    from dsmc.walls import free_flight

    scene = load_scene("heated_bed_2d.toml", ["dsmc.particles=4000", "dsmc.subcells=2"])
    sim = SceneDSMC(scene, 0)
    w = sim.walls
    bufs = None
    for k in range(3):
        x = sim.x.copy()
        v = sim.v.copy()
        if k == 1:  # particles exactly on, and far beyond, the walls; a fast one bouncing more than once
            x[0, :3] = (0.0, w.lengths[0], 0.5 * w.lengths[0])
            v[0, :3] = (-3.0, 2.0, 40.0 / sim.last_dt)
        x0, v0 = x.copy(), v.copy()
        rng_a = np.random.default_rng(7 + k)
        rng_b = np.random.default_rng(7 + k)
        xn, vn, step = w.flight(x, v, sim.last_dt if k else 0.3, rng_a)
        xr, vr, imp = x.copy(), v.copy(), {}
        heat = free_flight(xr, vr, sim.last_dt if k else 0.3, w.lengths, w.sides, g=w.g, T_w=w.T_w, rng=rng_b,
                           impulse=imp)
        assert np.array_equal(xn, xr) and np.array_equal(vn, vr)
        assert step.energy == heat and step.impulse == imp and heat and imp
        assert rng_a.bit_generator.state == rng_b.bit_generator.state
        assert np.array_equal(x, x0) and np.array_equal(v, v0)  # the inputs are not changed
        if bufs is not None:
            assert xn is bufs[0] and vn is bufs[1]
        bufs = (xn, vn)
        sim.step()
    # the padded Enskog arguments against a fresh padding
    g = sim.coll_grid
    nc = g.ncells
    rs = np.random.default_rng(3)
    args = [sim.v, sim.x, rs.integers(0, 9, nc), rs.integers(0, 9, nc), sim._inv_dx, sim._shape, rs.random(nc), 0.5,
            rs.random(nc), rs.random(nc), rs.random(nc), 0.1, 0.9, sim.parent, None, True]
    for k in range(2):
        out = w.enskog_args(*args)
        for pos in (2, 3, 6, 8, 9, 10, 13):
            ref = np.zeros(w.pad_ncells, dtype=np.asarray(args[pos]).dtype)
            ref[w.pad_index] = args[pos]
            assert np.array_equal(out[pos], ref) and out[pos].dtype == ref.dtype
        assert np.array_equal(out[1], sim.x + w.shift) and tuple(out[5]) == tuple(w.pad_shape)
        if k == 0:
            first = out
            args[6] = rs.random(nc)  # another step's chi: the same buffers, the new values
        else:
            assert all(out[p] is first[p] for p in (1, 2, 3, 6, 8, 9, 10, 13))
