"""Inhomogeneous DSMC on granhydro scenes: Enskog equilibrium, conservation, shear rate, homogeneous limit, CLI.

Statistical tests use fixed seeds; tolerances are in units of the measured standard error
(4 sigma) and every test also checks that its error is small enough for the comparison to mean
something.  Larger runs: tests marked ``validate`` and benchmarks/dsmc_scenes_validation.sh.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from granhydro.closures import get_closure, n_from_phi
from granhydro.scene import SceneError, parse_scene

from dsmc.sampling import CellSampler
from dsmc.scene_run import SceneDSMC, run_scene
from dsmc.rates import fit_mode_rate, linear_rate
from dsmc_cases import dsmc_scene, uniform_case


# --- scene section -----------------------------------------------------------------------
def test_dsmc_section_validated():
    base = uniform_case(1.0, 0.1, 8.0, 4)
    sc = parse_scene(base + "[dsmc]\nparticles = 5000\nsubcells = 2\nscheme = \"ntc\"\n")
    assert sc.dsmc.particles == 5000 and sc.dsmc.subcells == 2 and sc.dsmc.scheme.value == "ntc"
    with pytest.raises(SceneError, match="dsmc.particles"):
        parse_scene(base + "[dsmc]\nparticles = 5\n")
    with pytest.raises(SceneError, match="dsmc.bogus is not a known key"):
        parse_scene(base + "[dsmc]\nbogus = 1\n")
    with pytest.raises(SceneError, match="dsmc.step"):
        parse_scene(base + "[dsmc]\nstep = 0\n")
    with pytest.raises(SceneError, match="dsmc.scheme"):
        parse_scene(base + "[dsmc]\nscheme = \"fast\"\n")


# --- elastic equilibrium: Enskog pressure and collision frequency ---------------------------
@pytest.mark.parametrize("phi", [0.1, 0.2, 0.3])
def test_elastic_equilibrium_pressure_and_collision_frequency(phi):
    """p = n T (1 + 4 phi chi) from kinetic + collisional transfer; frequency 24 phi chi sqrt(T) / sqrt(pi)."""
    sc = dsmc_scene(uniform_case(1.0, phi, 6.0, 6), "particles = 10000\nsubcells = 2\nseed = 11\n")
    # errors from R independent replicas (seeds 11 .. 20), not from blocks of one run: the collisional transfer
    # of one box is correlated over a few mean free times (10 steps each; lag correlations ~0.02 out to ~30
    # steps), so 10 blocks of 6 steps of one run had block errors too small.  Elastic phi 0.3, 1e4 particles,
    # rms of z = mean / error of the six odd components (P_xy P_xz P_yz q_y q_z; q_x then had a sweep offset,
    # see below): 1.27 +- 0.02 over 400 windows of 10 x 6 steps for the previous stage, 1.31 +- 0.02 for
    # enskog_stage (1.23-1.44 +- 0.04 per component over 800 windows with the sweep coin), against 1.13 for
    # independent blocks (t with 9 dof); 10 replicas of 6 steps: 1.19 +- 0.06
    # over 40 disjoint groups of seeds (P_xy .. q_z).
    R, steps = 10, 6
    chi = float(get_closure("carnahan_starling").chi(phi))
    per_replica, collisions, per_particle, time = [], 0, 0.0, 0.0
    for r in range(R):
        sim = SceneDSMC(sc, replica=r)
        sim.sampler = CellSampler(sim.out_grid.ncells, 1, sim.n_mean, sim.w_out)
        sim.sampler.reset(steps)
        for _ in range(steps):
            sim.step()
            sim.sample()
        f = CellSampler._fields(sim.sampler.sums[0], int(sim.sampler.steps[0]), sim.n_mean, sim.w_out)
        per_replica.append([f["p_star"].mean(), f["P_collisional_diag"].mean(),
                            *f["P_collisional_off"].mean(axis=1), *f["q_collisional"].mean(axis=1)])
        collisions += sim.collisions
        per_particle += sim.collisions_per_particle
        time += sim.time
        assert sim.counters.violations == 0
    per_replica = np.array(per_replica)
    p_mean, pc_mean = per_replica[:, :2].mean(axis=0)
    p_err, pc_err = per_replica[:, :2].std(axis=0, ddof=1) / math.sqrt(R)
    # equilibrium is isotropic and at rest: off-diagonal collisional stress (xy xz yz) and collisional
    # heat flux (x y z) vanish, box means per component within 4 standard errors over the replicas.  (The
    # collision stage draws its sweep direction per step: with one fixed sweep q_x was +5.8e-3 per collision
    # at this step, about +1.3 errors here on average; tests/test_dsmc_enskog_stage.py.)
    odd = per_replica[:, 2:]
    odd_mean, odd_err = odd.mean(axis=0), odd.std(axis=0, ddof=1) / math.sqrt(R)
    assert np.all(odd_err > 0) and np.all(np.abs(odd_mean) < 4 * odd_err), (odd_mean, odd_err)
    T = 1.0  # elastic: the energy is conserved exactly, T = T0 = 1 (p* is p / (n T))
    assert abs(p_mean - (1 + 4 * phi * chi) * T) < 4 * p_err, (p_mean, p_err, 1 + 4 * phi * chi)
    assert abs(pc_mean - 4 * phi * chi * T) < 4 * pc_err
    assert p_err < 0.01 * p_mean  # the check can fail: errors well below the dense correction
    # collision frequency per particle
    nu = per_particle / time
    nu_th = 24 * phi * chi * math.sqrt(T) / math.sqrt(math.pi)
    nu_err = nu / math.sqrt(collisions)
    assert abs(nu - nu_th) < 4 * nu_err, (nu, nu_th, nu_err)
    assert nu_err < 0.01 * nu_th


# --- exact conservation -----------------------------------------------------------------------
def test_mass_and_momentum_conserved_exactly_2d_inelastic():
    body = """
[material]
alpha = 0.8
phi = 0.15
[domain]
dimension = 2
length = 10.0
length_unit = "sigma"
cells = 6
[initial]
kind = "noise"
amplitude = 0.1
fields = ["u", "rho"]
cutoff = 2
[stop]
scaled_time = 1000.0
"""
    sim = SceneDSMC(dsmc_scene(body, "particles = 6000\nsubcells = 2\n"))
    p0 = sim.v.sum(axis=1).copy()
    scale = float(np.abs(sim.v).sum(axis=0).sum())
    assert np.all(np.abs(p0) < 1e-12 * scale)  # noise initial state: zero total momentum
    e0 = 0.5 * float(np.sum(sim.v ** 2))
    for _ in range(25):
        sim.step()
        assert sim.x.shape == (2, 6000) and sim.index.count.sum() == 6000
        assert np.all((sim.x >= 0) & (sim.x < 10.0))
    assert sim.collisions > 1000
    dp = sim.v.sum(axis=1) - p0
    assert np.all(np.abs(dp) < 1e-12 * scale), dp
    e1 = 0.5 * float(np.sum(sim.v ** 2))
    assert e1 < e0  # inelastic: energy lost
    row = sim.diagnostics()
    assert row["mass"] == pytest.approx(n_from_phi(0.15) * 100.0, rel=1e-14)


def test_elastic_energy_conserved_to_roundoff():
    sim = SceneDSMC(dsmc_scene(uniform_case(1.0, 0.2, 6.0, 4), "particles = 3000\n"))
    e0 = 0.5 * float(np.sum(sim.v ** 2))
    for _ in range(20):
        sim.step()
    assert abs(0.5 * float(np.sum(sim.v ** 2)) - e0) < 1e-11 * e0


# --- shear mode against linear theory ------------------------------------------------------------
SHEAR_DILUTE = """
[material]
alpha = {alpha}
phi = 0.01
closure = "boltzmann"
[domain]
dimension = 1
length = {L}
length_unit = "sigma"
cells = 16
[initial]
kind = "shear"
amplitude = 0.2
[stop]
scaled_time = {S}
"""


def _shear_rate(alpha, kl, S, particles, replicas, seed=0):
    from granhydro.stability import LinearHCS

    lin = LinearHCS(alpha, 0.01, "boltzmann")
    L = 2 * math.pi * lin.l / kl
    sc = parse_scene(SHEAR_DILUTE.format(alpha=alpha, L=L, S=S) +
                     "[output]\nvtk = false\nprogress = false\ndiagnostics_every = 5\n"
                     f"[dsmc]\nparticles = {particles}\nreplicas = {replicas}\nsubcells = 8\nseed = {seed}\n")
    res = run_scene(sc, None)
    rows = res["rows"]
    s = np.array([r["scaled_time"] for r in rows[0]])
    A = np.array([[r["mode_real"] for r in rr] for rr in rows])
    th = np.array([[r["theta_mean"] for r in rr] for rr in rows])
    return fit_mode_rate(s, A, particles, th), linear_rate(sc)


def test_shear_mode_decay_rate_elastic_dilute():
    """k l = 0.2, elastic, chi = 1 (NTC): lambda = -eta* k^2 of granhydro.stability within 5 % or 4 sigma."""
    fit, lam = _shear_rate(1.0, 0.2, 25.0, 20000, 8)
    assert fit.error_kind == "jackknife"
    assert fit.stderr < 0.05 * abs(lam)
    assert abs(fit.rate - lam) <= max(0.05 * abs(lam), 4 * fit.stderr), (fit, lam)


@pytest.mark.validate
def test_shear_mode_rate_inelastic_dilute():
    """alpha = 0.9, k l = 0.1 (unstable: grows) and 0.3 (decays), against the linear theory."""
    for kl, S in ((0.1, 40.0), (0.3, 30.0)):
        fit, lam = _shear_rate(0.9, kl, S, 20000, 8)
        assert abs(fit.rate - lam) <= max(0.05 * abs(lam), 4 * fit.stderr), (kl, fit, lam)


# --- homogeneous limit -----------------------------------------------------------------------------
def test_homogeneous_limit_matches_homogeneous_dsmc():
    """A uniform 1D box (cells, contact-point partners) against dsmc.hcs: T(t) and a2 at alpha = 0.5, 8 seeds a side,
    within 4 standard errors of the difference (nothing added)."""
    from dsmc.hcs import HCSConfig, HCSRun

    alpha, phi, N, C_end = 0.5, 0.1, 5000, 12.0
    lnT_s, a2_s, lnT_h, a2_h = [], [], [], []
    t_end = None
    seeds = 8
    for seed in range(seeds):
        sc = dsmc_scene(uniform_case(alpha, phi, 4.0, 4) .replace("scaled_time = 1000.0", f"collisions = {C_end}"),
                        f"particles = {N}\nseed = {seed}\n")
        res = run_scene(sc, None)
        rows = res["rows"][0]
        C = np.array([r["collisions_per_particle"] for r in rows])
        t = np.array([r["time"] for r in rows])
        T = np.array([r["mean_T"] for r in rows])
        a2 = np.array([r["a2"] for r in rows])
        t_end = t[-1] if t_end is None else min(t_end, t[-1])
        lnT_s.append((t, np.log(T)))
        a2_s.append(a2[C >= 4.0].mean())
        h = HCSRun(HCSConfig(alpha=alpha, phi=phi, particles=N, seed=100 + seed, sample_every=0.25))
        h.run(C_end + 1.0)
        ser = h.series()
        lnT_h.append((ser["time"], ser["log_T"]))
        a2_h.append(ser["a2"][(ser["collisions_per_particle"] >= 4.0) & (ser["collisions_per_particle"] <= C_end)].mean())
    t_cmp = 0.95 * t_end
    ls = np.array([np.interp(t_cmp, t, y) for t, y in lnT_s])
    lh = np.array([np.interp(t_cmp, t, y) for t, y in lnT_h])
    d = ls.mean() - lh.mean()
    err = math.sqrt(ls.var(ddof=1) / seeds + lh.var(ddof=1) / seeds)
    assert abs(d) < 4 * err and err < 0.01 * abs(lh.mean()), (d, err, lh.mean())
    da2 = np.mean(a2_s) - np.mean(a2_h)
    err2 = math.sqrt(np.var(a2_s, ddof=1) / seeds + np.var(a2_h, ddof=1) / seeds)
    assert abs(da2) < 4 * err2 and err2 < 0.005, (np.mean(a2_s), np.mean(a2_h), err2)
    assert np.mean(a2_h) > 0.03  # alpha = 0.5: a2 ~ 0.05 (first Sonine), clearly resolved


# --- CLI -----------------------------------------------------------------------------------------
def test_cli_run_writes_outputs_and_refuses_bad_input(tmp_path, capsys):
    from dsmc.cli import main

    case = tmp_path / "c.toml"
    case.write_text(SHEAR_DILUTE.format(alpha=0.9, L=300.0, S=1.0) + "[output]\nsnapshot_interval = 0.5\n"
                    "[dsmc]\nparticles = 2000\nsubcells = 2\nwindow = 0.4\n")
    out = tmp_path / "o"
    assert main(["run", str(case), "dsmc.particles=5", "--out", str(out)]) == 2
    assert not out.exists()
    assert "dsmc.particles" in capsys.readouterr().err
    assert main(["run", str(case), "--replicas", "2", "--out", str(out), "--no-progress"]) == 0
    msg = capsys.readouterr().out
    assert "2 replica(s) x 2000 particles" in msg
    from granhydro.output import read_csv

    cols, meta = read_csv(out / "diagnostics.csv")
    assert "mode_real_stderr" in cols and meta["alpha"] == "0.9" and meta["closure"] == "boltzmann"
    assert (out / "replica_001" / "diagnostics.csv").exists()
    vtrs = sorted(out.glob("fields_*.vtr"))
    assert len(vtrs) == 3
    import pyvista as pv

    g = pv.read(vtrs[-1])
    for name in ("n", "T", "U", "p", "count", "n_stderr", "T_stderr", "q_kinetic", "P_collisional_diag"):
        assert name in g.cell_data.keys(), name
    assert np.all(np.isfinite(g.cell_data["n_stderr"]))
    # a second run into the same folder is refused without --force
    assert main(["run", str(case), "--out", str(out), "--no-progress"]) == 2


def enskog_shear_viscosity(phi: float) -> float:
    """Elastic Enskog shear viscosity (m = sigma = T = 1), independent of granhydro.closures' kinetic-model form:
    eta = eta0 [1/chi + 0.8 b rho + 0.7614 chi (b rho)^2], b rho = 4 phi, eta0 = 1.016 (5/16) / sqrt(pi)."""
    chi = (1 - phi / 2) / (1 - phi) ** 3
    eta0 = 1.016 * 5.0 / (16.0 * math.sqrt(math.pi))
    return eta0 * (1 / chi + 0.8 * 4 * phi + 0.7614 * chi * (4 * phi) ** 2)


@pytest.mark.validate
def test_shear_mode_rate_dense_enskog():
    """phi = 0.2, elastic: the dense DSMC decays with the full Enskog viscosity (not the paper's kinetic-model
    coefficients, which are 25 % lower here; see docs/verification.md)."""
    from granhydro.closures import collision_frequency
    from granhydro.stability import LinearHCS

    phi, kl = 0.2, 0.2
    lin = LinearHCS(1.0, phi)
    L = 2 * math.pi * lin.l / kl
    sc = parse_scene(f"""
[material]
alpha = 1.0
phi = {phi}
[domain]
dimension = 1
length = {L}
length_unit = "sigma"
cells = 16
[initial]
kind = "shear"
amplitude = 0.2
[stop]
scaled_time = 25.0
[output]
vtk = false
progress = false
diagnostics_every = 5
[dsmc]
particles = 20000
replicas = 8
subcells = 3
""")
    res = run_scene(sc, None)
    rows = res["rows"]
    s = np.array([r["scaled_time"] for r in rows[0]])
    A = np.array([[r["mode_real"] for r in rr] for rr in rows])
    fit = fit_mode_rate(s, A, 20000)
    n = n_from_phi(phi)
    nu = float(collision_frequency(n, 1.0)) / (5 * 1.016 / 4)
    lam_E = -enskog_shear_viscosity(phi) * nu * kl ** 2 / (2 * n)
    assert abs(fit.rate - lam_E) <= max(0.05 * abs(lam_E), 4 * fit.stderr), (fit, lam_E)


def test_a_seeded_dsmc_run_records_the_linear_rate_for_its_plot(tmp_path):
    """The DSMC's diagnostics header carries the seeded mode's linear-theory rate, as the hydro's does, so that
    ``granhydro plot`` draws it beside the measured amplitude (no 'linear theory not drawn' note)."""
    import subprocess
    import sys

    from dsmc.cli import main
    from dsmc.rates import linear_rate
    from granhydro.output.table import read_csv
    from granhydro.scene import load_scene

    out = tmp_path / "d"
    assert main(["run", "shear_mode_1d.toml", "--out", str(out), "--no-progress", "dsmc.particles=2000",
                 "stop.scaled_time=1"]) == 0
    _, meta = read_csv(out / "diagnostics.csv")
    assert float(meta["mode_growth_rate"]) == pytest.approx(linear_rate(load_scene("shear_mode_1d.toml")), rel=1e-12)
    r = subprocess.run([sys.executable, "-m", "granhydro.cli", "plot", str(out)], capture_output=True, text=True,
                       env={**__import__("os").environ, "MPLBACKEND": "Agg"})
    assert r.returncode == 0 and "linear theory not drawn" not in r.stdout + r.stderr, r.stdout + r.stderr
