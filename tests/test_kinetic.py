"""The kinetic-model level (granhydro.kinetic): exact results of eq. (35) on discrete velocities.

HCS steady in scaled variables to round-off, Haff's law in physical variables with a2 = 0, discrete
conservation, the asymptotic-preserving relaxation, the Chapman-Enskog limit against
granhydro.stability (dilute and phi = 0.1) with fitted convergence in cell size and velocity nodes,
dense uniform shear flow against an independent integration of the moment equations, and bad input.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from granhydro.cli import main
from granhydro.hcs import HCS, zeta_star
from granhydro.kinetic import build
from granhydro.kinetic.linear import KineticLinear, hcs_state
from granhydro.kinetic.operator import KineticModel
from granhydro.kinetic.space import Homogeneous
from granhydro.kinetic.usf import USFRun, moment_odes
from granhydro.kinetic.velocity import VelocityGrid
from granhydro.scene import load_scene
from granhydro.stability import LinearHCS

K = ["model.level=kinetic"]


def _scene(case, *over):
    return load_scene(case, [*K, *over])


# --- HCS ------------------------------------------------------------------------------------
@pytest.mark.parametrize("closure,phi", [("boltzmann", 0.01), ("carnahan_starling", 0.2)])
def test_hcs_maxwellian_is_steady_to_round_off_in_scaled_variables(closure, phi):
    s = _scene("hcs.toml", "numerics.variables=scaled", "material.alpha=0.5", f"material.closure={closure}",
               f"material.phi={phi}")
    sim = build(s)
    F0 = sim.F.copy()
    assert np.max(np.abs(sim.model.rhs(F0))) < 1e-14 * np.max(F0)
    for _ in range(50):
        sim.advance(min(sim.step_limits().values()))
    assert np.max(np.abs(sim.F - F0)) < 1e-13 * np.max(F0)
    assert abs(sim.diagnostics()["a2"]) < 1e-12


def test_hcs_physical_variables_follow_haffs_law_with_the_models_zeta():
    s = _scene("hcs.toml", "stop.scaled_time=20", "kinetic.nodes=48", "kinetic.cutoff=5.0", "kinetic.collision_dt=0.05")
    sim = build(s)
    sim.run(out=None, progress=False)
    h = HCS(0.9, 0.1, 1.0, "carnahan_starling")
    d = sim.history_columns()
    T_exact = h.temperature(np.array(d["time"]))
    err = np.max(np.abs(np.array(d["mean_T"]) / T_exact - 1.0))
    assert T_exact[-1] < 0.25  # the gas cooled by a factor > 4
    assert err < 2e-5, err  # second-order step; the discrete moments are spectrally exact
    # the model's HCS is Maxwellian (DSMC: a2 != 0); in physical variables the discrete step leaves
    # an O(dt^2) deviation, which the relaxation keeps small (scaled variables: round-off, test above)
    assert max(abs(x) for x in d["a2"]) < 1e-5


# --- conservation and the AP relaxation ------------------------------------------------------
@pytest.mark.parametrize("alpha", [1.0, 0.7])
def test_discrete_conservation_dense_and_large_amplitude(alpha):
    s = _scene("heat_mode_1d.toml", f"material.alpha={alpha}", "domain.length_unit=l", "domain.length=30",
               "domain.cells=16", "initial.amplitude=0.2", "kinetic.nodes=28", "kinetic.cutoff=7", "material.phi=0.2")
    sim = build(s)
    d0 = sim.diagnostics()
    for _ in range(20):
        sim.advance(min(sim.step_limits().values()))
    d1 = sim.diagnostics()
    assert d1["mass"] == pytest.approx(d0["mass"], rel=1e-13, abs=0)
    for c in ("momentum_x", "momentum_y", "momentum_z"):
        assert abs(d1[c] - d0[c]) < 1e-13 * d0["mass"] * math.sqrt(2.0)
    if alpha == 1.0:
        assert d1["energy"] == pytest.approx(d0["energy"], rel=1e-13, abs=0)
    else:
        assert d1["energy"] < d0["energy"] * (1 - 1e-3)


def test_relaxation_is_asymptotic_preserving():
    """nu dt = 1e6 (phi = 0.4, a huge step): no blow-up, f is the local equilibrium, moments kept."""
    G = VelocityGrid("chu", 24, 5.0)
    rng = np.random.default_rng(3)
    F = hcs_state(G) * (1.0 + 0.3 * rng.standard_normal((2, 1, 24)) ** 2)
    m = KineticModel(G, Homogeneous(), 0.9, 0.4, "carnahan_starling", frame=zeta_star(0.9))
    M0 = G.moments(F)
    Fn, (E, M, rho, u, theta, _) = m._solve(F, 1e6)
    assert np.all(np.isfinite(Fn)) and np.allclose(G.moments(Fn), M0, rtol=1e-13, atol=1e-15)
    assert np.max(np.abs(Fn - E)) < 1e-5 * np.max(E)


# --- Chapman-Enskog limit: the linear operator of the stepper against granhydro.stability -------
@pytest.mark.parametrize("closure,phi", [("boltzmann", 0.01), ("carnahan_starling", 0.1)])
def test_small_k_rates_equal_navier_stokes(closure, phi):
    k = 0.03
    lin = LinearHCS(0.9, phi, closure)
    heat = KineticLinear(0.9, phi, closure, "chu", 24, 5.0).longitudinal(k)
    ns = lin.longitudinal(k)
    assert np.allclose(heat, ns, rtol=5e-3, atol=0)
    # the O(k^2) part itself (the transport coefficients), not only zeta*/2: within 3 %
    assert (heat[0].real - lin.zeta_star / 2) / (ns[0].real - lin.zeta_star / 2) == pytest.approx(1.0, rel=0.03)
    P = KineticLinear(0.9, phi, closure, "plane", 12, 4.5)
    shear = P.eigenvalue_near(k, lin.shear(k), P.shear_start())
    assert shear.real == pytest.approx(lin.shear(k), rel=5e-3)
    assert (shear.real - lin.zeta_star / 2) / (lin.shear(k) - lin.zeta_star / 2) == pytest.approx(1.0, rel=1e-2)


def test_cell_size_convergence_order_of_the_finite_volume_operator():
    """Semi-discrete heat-mode rate at k = 0.5 vs the continuous-in-x model: Fromm order 2, upwind 1."""
    k = 0.5
    exact = KineticLinear(0.9, 0.01, "boltzmann", "chu", 16, 4.5).longitudinal(k)[0]
    for flux, order in (("fromm", 2.0), ("upwind", 1.0)):
        cells = np.array([16, 32, 64])
        err = [abs(KineticLinear(0.9, 0.01, "boltzmann", "chu", 16, 4.5, cells=int(N), flux=flux).longitudinal(k)[0] - exact)
               for N in cells]
        slope = -np.polyfit(np.log(cells), np.log(err), 1)[0]
        assert slope == pytest.approx(order, abs=0.25), (flux, err)


def test_velocity_grid_convergence_is_spectral():
    """Error of the three longitudinal rates at k = 0.3 vs nodes (cut-off 5): spectral, log(error) ~ -(pi N / 2 cutoff)^2 / 4.

    The slowest part is the spectral velocity derivative of a Gaussian, whose aliasing error is
    exp(-kappa_max^2 / 4) with kappa_max = pi / dc; the fitted slope of log(error) against
    kappa_max^2 / 4 must be near -1 (a fitted order in the velocity grid spacing).
    """
    k = 0.3
    cut = 5.0
    ref = KineticLinear(0.9, 0.01, "boltzmann", "chu", 48, cut).longitudinal(k)
    nodes = np.array([14, 18, 22, 26])
    err = np.array([np.max(np.abs(KineticLinear(0.9, 0.01, "boltzmann", "chu", int(N), cut).longitudinal(k) - ref))
                    for N in nodes])
    x = (np.pi * nodes / (2 * cut)) ** 2 / 4
    slope = np.polyfit(x, np.log(err), 1)[0]
    assert slope == pytest.approx(-1.0, abs=0.35), err
    assert err[-1] < 1e-6, err


# --- uniform shear flow ----------------------------------------------------------------------
@pytest.mark.parametrize("closure,phi", [("carnahan_starling", 0.2), ("boltzmann", 0.01)])
def test_usf_equals_the_moment_equations(closure, phi):
    """alpha = 0.9, a = 0.2 nu(T0), 4 mean free times: the moments follow the closed moment ODEs (dense: phi = 0.2).

    (Longer or stronger shear needs a wider velocity grid: the model's USF distribution has fat tails
    along c_x, docs/accuracy.md.)
    """
    r = USFRun(0.9, phi, closure, 0.2, nodes=24, cutoff=4.5)
    r.run(4.0, dt=r.dt_stable() / 2)
    p = r.pressure()
    sol = moment_odes(0.9, phi, closure, 0.2, 4.0)
    y = sol.y[:, -1]
    for name, ref in zip(("Pxx", "Pyy", "Pzz", "Pxy"), y):
        assert p[name] == pytest.approx(ref, rel=2e-5), name
    assert p["rho"] == pytest.approx(1.0, rel=1e-13)


# --- runs and bad input ------------------------------------------------------------------------
def test_cli_run_writes_the_same_files_plus_the_distribution(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["run", "shear_mode_1d.toml", *K, "domain.cells=16", "stop.scaled_time=4", "kinetic.nodes=12",
                 "kinetic.cutoff=4.0", "--out", str(out), "--no-progress"]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"case.toml", "diagnostics.csv", "distribution.csv", "distribution.png", "checkpoints"} <= names
    from granhydro.output import read_csv

    cols, meta = read_csv(out / "distribution.csv")
    assert meta["level"] == "kinetic" and len(cols["g_cell0"]) == 144


@pytest.mark.parametrize("over,key", [
    (["kinetic.nodes=8", "kinetic.cutoff=6", "numerics.variables=physical", "stop.scaled_time=60"], "kinetic.nodes"),
    (["kinetic.cutoff=2.0", "initial.amplitude=0.3"], "kinetic.cutoff"),
    (["domain.dimension=2"], "domain.dimension"),
    (["kinetic.nodes=4"], "kinetic.nodes"),
])
def test_bad_kinetic_input_exits_2_with_one_line_and_writes_nothing(over, key, tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["run", "heat_mode_1d.toml", *K, *over, "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and key in err[0], err
    assert not out.exists()


RUN = ["shear_mode_1d.toml", *K, "domain.cells=12", "stop.scaled_time=6", "kinetic.nodes=14", "kinetic.cutoff=4.5",
       "output.diagnostics_every=2", "--no-progress"]


def test_restart_in_chunks_is_bitwise_the_uninterrupted_run(tmp_path, capsys):
    from granhydro.output import load_checkpoint
    from granhydro.output.checkpoint import list_checkpoints

    ref = tmp_path / "ref"
    assert main(["run", *RUN, "--out", str(ref)]) == 0
    out = tmp_path / "o"
    chunk = [*RUN, "stop.max_steps=5", "--out", str(out)]
    assert main(["run", *chunk]) == 0
    chunks = 1
    while "stopped on max_steps" in capsys.readouterr().out:
        assert main(["run", "--restart", *chunk]) == 0
        chunks += 1
    assert chunks >= 3
    a, _ = load_checkpoint(list_checkpoints(ref)[-1][1])
    b, _ = load_checkpoint(list_checkpoints(out)[-1][1])
    assert a["F"].tobytes() == b["F"].tobytes() and a["step"] == b["step"] and a["time"] == b["time"]
    assert (ref / "diagnostics.csv").read_bytes() == (out / "diagnostics.csv").read_bytes()


@pytest.mark.validate
def test_dilute_usf_steady_state_from_the_maxwellian():
    """alpha = 0.9, a = a*_theory nu(T0), from the Maxwellian at T0 to s = 120: the steady state of
    docs/theory.md 9.5 (a*, P_xx, P_yy, P_zz, P_xy) within 1e-4 relative.  The grid is wide (cut-off
    8 v0, 48 nodes) because the model's USF distribution has fat tails along c_x (docs/accuracy.md);
    ~4 min on a loaded 2-core machine."""
    from granhydro.kinetic.usf import dilute_steady

    th = dilute_steady(0.9)
    r = USFRun(0.9, 0.01, "boltzmann", th["a_star"], nodes=48, cutoff=8.0)
    r.run(120.0)
    p = r.pressure()
    nT = p["T"] * p["rho"]
    a_star = th["a_star"] / math.sqrt(p["T"])  # a / nu(T): nu ~ sqrt(T)
    assert a_star == pytest.approx(th["a_star"], rel=1e-4)
    for name in ("Pxx", "Pyy", "Pzz"):
        assert p[name] / nT == pytest.approx(th[name], rel=1e-4), name
    assert p["Pxy"] / nT == pytest.approx(-a_star * (1 - zeta_star(0.9)), rel=1e-4)


def test_dispersion_level_kinetic_writes_both_models(tmp_path):
    from granhydro.output import read_csv

    csv = tmp_path / "d.csv"
    png = tmp_path / "d.png"
    assert main(["dispersion", "--alpha", "0.9", "--phi", "0.01", "--closure", "boltzmann", "--level", "kinetic",
                 "--kmax", "0.05", "--nk", "2", "--nodes", "20", "--csv", str(csv), "--plot", str(png)]) == 0
    cols, meta = read_csv(csv)
    assert meta["level"] == "kinetic" and png.stat().st_size > 0
    assert cols["kinetic_shear"][1] == pytest.approx(cols["shear"][1], rel=5e-3)
    assert cols["kinetic_long1_re"][1] == pytest.approx(cols["long1_re"][1], rel=5e-3)
    assert cols["kinetic_long1_re"][0] == pytest.approx(zeta_star(0.9) / 2, rel=1e-5)  # k -> 0: u grows at zeta*/2
    assert main(["dispersion", "--alpha", "0.9", "--phi", "0.01", "--level", "kinetic", "--nodes", "4"]) == 2


def test_heat_mode_run_grows_at_the_rate_of_its_own_linear_operator():
    """One operator: the time-dependent run (32 cells, Chu 24 x 4.5) grows at the eigenvalue of the
    semi-discrete operator built from the same right-hand side (benchmark: 5 digits)."""
    scene = _scene("heat_mode_1d.toml", "stop.scaled_time=40")
    sim = build(scene)
    sim.run(out=None, progress=False)
    d = sim.history_columns()
    s, a = np.array(d["scaled_time"]), np.array(d["mode_amplitude"])
    keep = s >= 10.0
    rate = np.polyfit(s[keep], np.log(a[keep]), 1)[0]
    ks = sim.settings
    k = 2 * math.pi / (sim.box.lengths[0] / sim.l_ref)
    lin = KineticLinear(0.9, 0.1, "carnahan_starling", "chu", ks.nodes, ks.cutoff, cells=32, flux=ks.flux.value)
    assert rate == pytest.approx(lin.longitudinal(k)[0].real, rel=2e-3)
    assert rate != pytest.approx(scene.linear().longitudinal(k)[0].real, rel=2e-3)  # NS differs (Burnett order)


def test_driven_usf_scene_runs_at_the_kinetic_level(tmp_path):
    """cases/usf_dilute.toml ([drive] uniform_shear) with model.level=kinetic: the diagnostics' P_ij / nT
    follow the exact moment equations (a = 0.2 nu(T0), 4 mean free times)."""
    out = tmp_path / "o"
    assert main(["run", "usf_dilute.toml", *K, "drive.shear_rate=0.2", "stop.scaled_time=4", "kinetic.cutoff=5", "kinetic.nodes=28",
                 "--out", str(out), "--no-progress"]) == 0
    from granhydro.output import read_csv

    cols, meta = read_csv(out / "diagnostics.csv")
    y = moment_odes(0.9, 0.01, "boltzmann", 0.2, 4.0).y[:, -1]
    nT = y[:3].sum() / 3.0
    assert cols["scaled_time"][-1] == pytest.approx(4.0)
    for name, ref in zip(("P_xx_star", "P_yy_star", "P_zz_star", "P_xy_star"), y / nT):
        assert cols[name][-1] == pytest.approx(ref, rel=1e-4), name
    assert main(["run", "usf_dilute.toml", *K, "drive.thermostat=true", "--out", str(tmp_path / "t")]) == 2


@pytest.mark.parametrize("alpha,phi,closure", [(0.7, 0.2, "carnahan_starling"), (0.9, 0.01, "boltzmann")])
def test_usf_moment_odes_reach_the_driven_modules_steady_state(alpha, phi, closure):
    """Two independent derivations: this module's moment ODEs (integrated to steady state) against
    granhydro.driven.usf_theory's algebraic steady state (dense with the local-transfer Pc)."""
    from granhydro.driven.usf_theory import kinetic_model_steady

    st = kinetic_model_steady(alpha, phi, closure)
    y = moment_odes(alpha, phi, closure, st.a_star, 600.0).y[:, -1]  # a = a*_steady nu(T0): steady T = T0
    nT = y[:3].sum() / 3.0
    assert nT == pytest.approx(1.0, rel=1e-6)
    for (i, j), v in zip(((0, 0), (1, 1), (2, 2), (0, 1)), y):
        assert v / nT == pytest.approx(st.Pk_star[i, j], rel=1e-6)


def test_compare_with_the_kinetic_level(tmp_path, capsys):
    """granhydro compare --kinetic: hydro, kinetic model and DSMC on one scene, one CSV (a 'kinetic' column)."""
    from granhydro.output import read_csv

    out = tmp_path / "cmp"
    assert main(["compare", "shear_mode_1d.toml", "--particles", "4000", "--replicas", "2", "--out", str(out),
                 "--no-progress", "initial.amplitude=0.1", "stop.scaled_time=5", "kinetic.nodes=14", "--kinetic"]) == 0
    assert "kinetic model: mode rate" in capsys.readouterr().out
    cols, _ = read_csv(out / "compare.csv")
    assert list(cols)[-1] == "kinetic"
    mode, cool = (float(x) for x in cols["kinetic"])
    assert mode == pytest.approx(float(cols["linear_theory"][0]), rel=0.03)  # k l = 0.12: NS and model agree to ~1e-3
    assert cool == pytest.approx(-zeta_star(0.9), rel=0.01)
    assert (out / "kinetic" / "distribution.csv").exists() and (out / "compare_mode.png").exists()


def test_kinetic_level_refuses_another_transport_set(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["run", "heat_mode_1d.toml", *K, "material.transport=enskog", "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "material.transport" in err[0] and not out.exists()


def test_a_homogeneous_physical_kinetic_scene_needs_a_finite_collision_dt(tmp_path, capsys):
    """No streaming and no velocity-space term: collision_dt is its only step limit, so inf is refused up front,
    naming the key (it failed mid-way with 'min() arg is an empty sequence')."""
    out = tmp_path / "o"
    assert main(["run", "hcs.toml", "model.level=kinetic", "kinetic.collision_dt=inf", "stop.scaled_time=2",
                 "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "kinetic.collision_dt = inf" in err[0] and not out.exists()
