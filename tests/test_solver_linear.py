"""The solver against linear theory (granhydro.stability) and Haff's law (granhydro.hcs).

Rates: ``d ln|a| / ds`` of the seeded mode's amplitude, fitted over the whole run, against the
eigenvalue at the box wave number; tolerances 1 % (shear) and 2 % (heat mode) as the issue fixes.
"""
import math

import numpy as np
import pytest

from granhydro.hcs import HCS
from granhydro.scene import load_scene
from granhydro.solver import build
from granhydro.solver.initial import longitudinal_mode


def _rate(sim):
    h = sim.history_columns()
    s, a = np.asarray(h["scaled_time"]), np.asarray(h["mode_amplitude"])
    return np.polyfit(s, np.log(a), 1)[0]


def _shear(length, cells=None, alpha=None, extra=()):
    ov = [f"domain.length={length}"] + ([f"domain.cells={cells}"] if cells else []) + list(extra)
    if alpha is not None:
        ov.append(f"material.alpha={alpha}")
    sim = build(load_scene("shear_mode_1d.toml", ov))
    sim.run(progress=False)
    lin = sim.scene.linear()
    k = 2 * math.pi / sim.box.lengths[0] * lin.l
    return _rate(sim), float(lin.shear(k)), sim


@pytest.mark.parametrize("length", [2.0, 0.5])  # k = k_perp/2 (grows), k = 2 k_perp (decays)
def test_shear_mode_rate_matches_eigenvalue(length):
    rate, lam, sim = _shear(length)
    assert (lam > 0) == (length > 1)
    assert rate == pytest.approx(lam, rel=0.01), (rate, lam)
    assert sim.comps == (1,)  # a 1D shear scene carries u_y only


def test_shear_rate_converges_at_second_order_in_dx():
    cells = np.array([8, 16, 32])
    err = []
    for N in cells:
        rate, lam, _ = _shear(2.0, cells=int(N))
        err.append(abs(rate / lam - 1))
    slope = np.polyfit(np.log(1.0 / cells), np.log(err), 1)[0]
    assert 1.8 < slope < 2.3, (slope, err)


def test_heat_mode_rate_matches_eigenvalue():
    sim = build(load_scene("heat_mode_1d.toml"))
    sim.run(progress=False)
    lam, _, _ = longitudinal_mode(sim)
    assert lam.real > 0 and abs(lam.imag) == 0
    assert _rate(sim) == pytest.approx(lam.real, rel=0.02)
    assert sim.comps == (0,)  # no transverse velocity


def _haff_error(collision_dt, scheme="ssprk3"):
    sc = load_scene("hcs.toml", [f"numerics.collision_dt={collision_dt}", f"numerics.time_scheme={scheme}", "stop.scaled_time=50"])
    sim = build(sc)
    sim.run(progress=False)
    h = HCS(sc.material.alpha, sc.material.phi, sc.material.T0)
    T = sim.diagnostics()["mean_T"]
    return abs(T / float(h.temperature(sim.physical_time)) - 1)


@pytest.mark.parametrize("scheme,order", [("ssprk3", 3), ("ssprk2", 2)])
def test_haff_law_error_falls_at_the_scheme_order(scheme, order):
    steps = np.array([1.6, 0.8, 0.4, 0.2])
    err = np.array([_haff_error(c, scheme) for c in steps])
    slope = np.polyfit(np.log(steps), np.log(err), 1)[0]
    assert order - 0.3 < slope < order + 0.3, (slope, err)


def test_haff_law_at_the_default_step_rule():
    sc = load_scene("hcs.toml")
    assert sc.domain.dimension == 0  # a homogeneous scene is an ODE: one cell, no grid
    sim = build(sc)
    assert sim.comps == () and sim.box.mesh is None
    assert _haff_error(sc.numerics.collision_dt) < 1e-3


def test_elastic_gas_no_growth_and_energy_conserved():
    sc = load_scene("cluster_2d.toml", ["material.alpha=1.0", "domain.length_unit=l", "domain.length=60",
                                        "domain.cells=24", "stop.scaled_time=60", "initial.fields=[\"u\", \"rho\", \"theta\"]",
                                        "output.diagnostics_every=1", "initial.cutoff=3"])
    sim = build(sc)
    assert not sim.model.cooling and sim.model.gamma == 0.0
    f0 = sim.fields()
    sim.run(progress=False)
    f1 = sim.fields()
    h = sim.history_columns()
    E = np.asarray(h["energy"])
    assert np.max(np.abs(E / E[0] - 1)) < 1e-12
    for name in ("rho", "theta"):
        assert np.std(f1[name]) < np.std(f0[name])
    assert np.sum(f1["u"] ** 2) < np.sum(f0["u"] ** 2)
    # and a single elastic shear mode decays at -eta* k^2
    rate, lam, _ = _shear(1.0, alpha=1.0, extra=["domain.length_unit=l", "domain.length=40"])
    assert lam < 0 and rate == pytest.approx(lam, rel=0.01)


def _scaled_vs_physical(collision_dt):
    ov = ["domain.cells=32", "stop.scaled_time=30", "initial.kind=noise", "initial.amplitude=0.02",
          "initial.fields=[\"u\", \"rho\", \"theta\"]", "initial.cutoff=3", f"numerics.collision_dt={collision_dt}"]
    out = {}
    for var in ("scaled", "physical"):
        sim = build(load_scene("heat_mode_1d.toml", ov + [f"numerics.variables={var}"]))
        sim.run(progress=False)
        out[var] = (sim.physical_time, sim.fields())
    (t_s, fs), (t_p, fp) = out["scaled"], out["physical"]
    assert t_s == pytest.approx(t_p, rel=1e-12)
    # differences relative to the size of each fluctuation
    dn = np.max(np.abs(fs["n"] - fp["n"])) / np.std(fs["n"])
    dT = np.max(np.abs(fs["T"] - fp["T"])) / np.std(fs["T"])
    dU = np.max(np.abs(fs["U"] - fp["U"])) / np.std(fs["U"][0])
    assert np.std(fs["n"]) > 1e-4 * fs["n"].mean() and fs["T"].mean() < 0.5  # the fields moved
    return max(dn, dT, dU)


def test_scaled_and_physical_variables_give_the_same_physical_fields():
    """Same physical fields at the same time, to the time-discretization error (it falls with dt)."""
    d1, d2 = _scaled_vs_physical(0.5), _scaled_vs_physical(0.25)
    assert d1 < 1e-3 and d2 < d1 / 4, (d1, d2)
