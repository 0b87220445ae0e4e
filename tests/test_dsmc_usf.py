"""DSMC of the uniform shear flow (dsmc/usf.py) against what it must reproduce.

Elastic checks (alpha = 1, Gaussian thermostat at a* = 0.1): the Boltzmann Chapman-Enskog
viscosity of hard spheres and the full Enskog viscosity (an independent formula, not
granhydro.closures), in units of the measured standard error plus the stated O(a*^2)
non-Newtonian correction; the Enskog equilibrium pressure (collisional transfer).  Fixed seeds.
"""
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("numba")

from dsmc.usf import USFConfig, USFRun, summarize  # noqa: E402

CASE = str(Path(__file__).resolve().parents[1] / "cases" / "usf_dilute.toml")
C = 1.016  # the kinetic model's c: nu = (16/(5c)) n chi sqrt(pi T)
#: Chapman-Enskog hard-sphere viscosity factor (converged Sonine series): eta = 1.016034 (5/16) sqrt(m T / pi) / sigma^2
CE_FACTOR = 1.016034


def non_newtonian_factor(a_star):
    """eta(a*)/eta(0) of the thermostatted BGK gas, 1/(1+2 xi)^2 with xi (1+2 xi)^2 = a*^2/3: the size of the
    O(a*^2) shear thinning (taken as a systematic allowance, not as the hard-sphere value)."""
    xi = a_star**2 / 3
    for _ in range(50):
        xi = a_star**2 / (3 * (1 + 2 * xi) ** 2)
    return 1 / (1 + 2 * xi) ** 2


def chi_cs(phi):
    return (1 - phi / 2) / (1 - phi) ** 3


def enskog_eta_star(phi):
    """Full Enskog shear viscosity (first Sonine, kinetic part with the CE factor), in units of n T / nu.

    eta_E = eta_B [1/chi + 0.8 b + 0.7614 chi b^2], b = 4 phi (= 2 pi n sigma^3 / 3); n T / nu = eta_B / (chi CE/c).
    """
    chi = chi_cs(phi)
    b = 4 * phi
    return (1 / chi + 0.8 * b + 0.7614 * chi * b * b) * chi * CE_FACTOR / C


def _elastic_viscosity(phi, closure, seed, particles=5000, s_end=300.0):
    cfg = USFConfig(alpha=1.0, phi=phi, closure=closure, shear_rate=0.1, particles=particles, s_end=s_end,
                    thermostat=True, seed=seed)
    run = USFRun(cfg)
    run.run()
    return summarize(run, 20.0), run


def test_dilute_elastic_viscosity_is_chapman_enskog_within_its_error():
    """The dilute viscosity against Chapman-Enskog times the BGK shear thinning at a* = 0.1 (F = 0.987), within 4
    standard errors and nothing more: about 6 % here (se 1.5 %). That resolves the Lees-Edwards shear and the
    thermostat (an error in either moves eta by O(1)), not the Sonine factor 1.016 nor the model dependence of F
    (a fraction of 1 - F = 1.3 %), which are below it."""
    s, run = _elastic_viscosity(0.01, "boltzmann", seed=11)
    eta = s["eta_star"]
    F = non_newtonian_factor(0.1)
    expect = CE_FACTOR / C * F
    assert eta["stderr"] < 0.02
    assert abs(eta["mean"] - expect) <= 4 * eta["stderr"], (eta, expect)
    assert s["violations"] == 0
    # the shear keeps total momentum at zero (collisions conserve it pair by pair)
    assert np.abs(run.V.sum(axis=1)).max() < 1e-9 * np.abs(run.V).sum()


def test_dense_elastic_viscosity_is_enskog():
    """Enskog USF at phi = 0.1: the Lees-Edwards shift at contact and the collisional transfer give the full
    Enskog viscosity (1.19 x the kinetic model's eq. 40 here: the measured eta* must tell them apart)."""
    from granhydro.closures import eta, nu, n_from_phi

    s, _ = _elastic_viscosity(0.1, "carnahan_starling", seed=12)
    e = s["eta_star"]
    F = non_newtonian_factor(0.1)
    expect = enskog_eta_star(0.1) * F
    assert e["stderr"] < 0.03
    assert abs(e["mean"] - expect) <= 4 * e["stderr"] + abs(1 - F) + 0.02 * expect, (e, expect)
    n = float(n_from_phi(0.1))
    model = float(eta(n, 1.0, 1.0) * nu(n, 1.0) / n)
    assert abs(e["mean"] - model) > 8 * e["stderr"]


def test_enskog_equilibrium_pressure():
    """alpha = 1, no shear: kinetic + collisional pressure is p = n T (1 + 4 phi chi) (Enskog equation of state)."""
    phi = 0.2
    cfg = USFConfig(alpha=1.0, phi=phi, closure="carnahan_starling", shear_rate=0.0, particles=2000, s_end=60.0, seed=5)
    run = USFRun(cfg)
    run.run()
    s = summarize(run, 2.0)
    p = 1 + 4 * phi * chi_cs(phi)
    for k in ("P_xx_star", "P_yy_star", "P_zz_star"):
        assert s[k]["stderr"] < 0.01 * p
        assert abs(s[k]["mean"] - p) <= 4 * s[k]["stderr"], (k, s[k], p)
    assert abs(s["P_xy_star"]["mean"]) <= 4 * s["P_xy_star"]["stderr"]
    assert s["T_over_T0"]["mean"] == pytest.approx(1.0, abs=1e-9)  # elastic, unsheared: energy conserved


@pytest.mark.parametrize("phi,closure", [(0.01, "boltzmann"), (0.1, "carnahan_starling")])
def test_steady_energy_balance(phi, closure):
    """Inelastic steady state: the measured heating -a* P*_xy (kinetic + collisional) balances the measured
    cooling (3/2) zeta*, within their standard errors; the DSMC a* lies above NS (normal stresses beyond NS)."""
    from granhydro.driven.usf_theory import navier_stokes_steady

    cfg = USFConfig(alpha=0.8, phi=phi, closure=closure, shear_rate=0.5, particles=3000, s_end=150.0, seed=21)
    run = USFRun(cfg)
    run.run()
    s = summarize(run, 30.0)
    heat = s["a_star"]["mean"] * -s["P_xy_star"]["mean"]
    heat_se = heat * math.hypot(s["a_star"]["stderr"] / s["a_star"]["mean"], s["P_xy_star"]["stderr"] / s["P_xy_star"]["mean"])
    cool, cool_se = 1.5 * s["zeta_star"]["mean"], 1.5 * s["zeta_star"]["stderr"]
    assert abs(heat - cool) <= 4 * math.hypot(heat_se, cool_se), (heat, heat_se, cool, cool_se)
    assert s["N1"]["mean"] > 10 * s["N1"]["stderr"]  # a normal-stress difference NS does not have
    assert s["a_star"]["mean"] - navier_stokes_steady(0.8, phi, closure).a_star > 4 * s["a_star"]["stderr"]


def test_reproducible_with_seed():
    def series(seed):
        r = USFRun(USFConfig(alpha=0.9, particles=300, s_end=3.0, seed=seed))
        r.run()
        return r.series()["P_xy_star"]

    a, b, c = series(3), series(3), series(4)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_config_errors():
    with pytest.raises(ValueError, match="shear_rate"):
        USFConfig(shear_rate=-0.1)
    with pytest.raises(ValueError, match="phi"):
        USFConfig(phi=0.3, closure="boltzmann")
    with pytest.raises(ValueError, match="particles"):
        USFConfig(particles=10)


def test_cli(tmp_path):
    exe = [sys.executable, "-m", "dsmc.cli"]
    out = tmp_path / "run"
    r = subprocess.run(exe + ["usf", CASE, "--out", str(out), "--no-plots", "dsmc.particles=400", "stop.scaled_time=10"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "a_star" in r.stdout and (out / "usf_summary.json").exists() and (out / "usf_series.csv").exists()
    bad = tmp_path / "bad"
    r = subprocess.run(exe + ["usf", CASE, "--out", str(bad), "drive.shear_rate=20"], capture_output=True, text=True)
    assert r.returncode == 2 and "drive.shear_rate" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not bad.exists()
    # dsmc run refuses a driven scene (it would cool it freely) and points to dsmc usf
    r = subprocess.run(exe + ["run", CASE, "--out", str(bad)], capture_output=True, text=True)
    assert r.returncode == 2 and "dsmc usf" in r.stderr and not bad.exists()


@pytest.mark.validate
def test_dense_elastic_viscosity_is_enskog_phi02():
    s, _ = _elastic_viscosity(0.2, "carnahan_starling", seed=13, particles=8000, s_end=400.0)
    e = s["eta_star"]
    F = non_newtonian_factor(0.1)
    expect = enskog_eta_star(0.2) * F
    assert abs(e["mean"] - expect) <= 4 * e["stderr"] + abs(1 - F) + 0.02 * expect, (e, expect)


def test_the_dsmc_takes_the_scenes_transport_set_for_its_clock():
    """One scene, one shear rate: ``dsmc usf`` reduces with the nu of ``material.transport``, as the hydro run does
    (``USFSimulation.nu0``), so a = a* nu(n, T0) is the same at both levels (Enskog's nu is c = 1.016 times the
    kinetic model's here), and the output records the set."""
    from dsmc.commands.usf import config_from_scene
    from granhydro.driven.usf_hydro import USFSimulation
    from granhydro.scene import load_scene

    dense = str(Path(CASE).with_name("usf_dense.toml"))
    rates = {}
    for ts in ("kinetic_model", "enskog"):
        scene = load_scene(dense, [f'material.transport="{ts}"'])
        cfg = config_from_scene(scene)
        hydro = USFSimulation(scene)
        assert cfg.transport == ts and cfg.as_meta()["transport"] == ts and ts in cfg.as_meta()["units"]
        assert cfg.shear_rate_physical == pytest.approx(hydro.shear_rate, rel=1e-12)  # the hydro's own clock
        rates[ts] = cfg.shear_rate_physical
    assert rates["enskog"] / rates["kinetic_model"] == pytest.approx(C, rel=1e-9)
    with pytest.raises(ValueError, match="transport"):
        USFConfig(transport="bogus")


def test_dsmc_keys_the_usf_engine_does_not_read_are_refused():
    from dsmc.commands.usf import config_from_scene
    from granhydro.scene import SceneError, load_scene

    with pytest.raises(SceneError, match=r"dsmc.kernel is set, .* \(nor dsmc.subcells\); valid \[dsmc\] keys of a "
                                         r"\[drive\] scene: particles, step, seed, replicas"):
        config_from_scene(load_scene(CASE, ['dsmc.kernel="numpy"', "dsmc.subcells=2"]))
    assert config_from_scene(load_scene(CASE, ["dsmc.replicas=3", "dsmc.particles=2000"])).particles == 2000
    r = subprocess.run([sys.executable, "-m", "dsmc.cli", "usf", CASE, "dsmc.window=2", "--out", "/nonexistent/x"],
                       capture_output=True, text=True)
    assert r.returncode != 0 and "dsmc.window is set" in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_the_levels_of_one_case_run_with_their_default_folders_one_after_the_other(tmp_path):
    """README order: the hydro run, the kinetic level, the DSMC, each with its default folder (output.dir, + '-kinetic',
    + '-dsmc'); none claims another's. A second DSMC run into its folder is refused without suggesting a --restart
    that dsmc usf does not have."""
    env_cmd = [sys.executable, "-m"]
    short = ["stop.scaled_time=4"]
    runs = [["granhydro.cli", "run", CASE, "--no-progress"] + short,
            ["granhydro.cli", "run", CASE, "model.level=kinetic", "--no-progress"] + short,
            ["dsmc.cli", "usf", CASE, "--no-plots", "dsmc.particles=400"] + short]
    for args in runs:
        r = subprocess.run(env_cmd + args, capture_output=True, text=True, cwd=tmp_path)
        assert r.returncode == 0, (args, r.stderr[-2000:])
    assert {p.name for p in tmp_path.iterdir()} == {"usf-dilute-run", "usf-dilute-run-kinetic", "usf-dilute-run-dsmc"}
    r = subprocess.run(env_cmd + runs[2], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2 and "use --force to overwrite it, or another --out" in r.stderr and "--restart" not in r.stderr
