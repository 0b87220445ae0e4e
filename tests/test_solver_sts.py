"""numerics.diffusion = "sts": RKL2 super-time-stepped diffusion around the hyperbolic step (granhydro/solver/sts.py).

* the split is exact: the full right-hand side minus the diffusive one equals the full right-hand side
  with eta = kappa = lam = mu = 0 (numpy and compiled, 2D and 3D, to round-off);
* RKL2's stability interval is (s^2 + s - 2)/2 in dt lambda and its order 2 (the published
  polynomial), and the Strang split step converges at second order in dt (fitted slope) on a smooth,
  diffusion-stiff nonlinear heat mode against an explicit reference at a small step;
* the shear and heat mode rates equal the explicit scheme's within 1e-4 relative (also where the
  explicit step is diffusion-limited and RKL2 takes several stages per half step);
* bad keys are refused, and an unphysical state still stops the run cleanly (error checkpoint).
"""
import dataclasses

import numpy as np
import pytest

import granhydro.solver.model as model_module
from granhydro.scene import SceneError, load_scene
from granhydro.solver import SimulationError, build
from granhydro.solver.diffusion import diffusive_rhs
from granhydro.solver.sts import rkl2_coefficients, rkl2_ratio, rkl2_stages_for


def _perturbed(sim, seed=0):
    rng = np.random.default_rng(seed)
    Q = sim.Q.copy()
    Q[0] *= 1.0 + 0.2 * rng.standard_normal(Q[0].shape)
    Q[1:-1] += 0.1 * rng.standard_normal(Q[1:-1].shape) * Q[0]  # (a 1D scene carries one component)
    Q[-1] *= 1.0 + 0.2 * rng.standard_normal(Q[0].shape)
    Q[-1] += 0.5 * np.sum(Q[1:-1] ** 2, axis=0) / Q[0] - 0.5 * np.sum(sim.Q[1:-1] ** 2, axis=0) / sim.Q[0]
    return Q


def _no_diffusion(monkeypatch):
    orig = model_module.transport

    def zero(*a, **k):
        tr = orig(*a, **k)
        z = 0.0 * tr.eta
        return dataclasses.replace(tr, eta=z, kappa=z, lam=z, mu=z)

    monkeypatch.setattr(model_module, "transport", zero)


@pytest.mark.parametrize("case,cells,transport", [("cluster_2d.toml", 16, "kinetic_model"), ("cluster_3d.toml", 8, "kinetic_model"),
                                                  ("cluster_2d.toml", 16, "enskog")])
def test_full_rhs_is_hyperbolic_plus_diffusive(case, cells, transport, monkeypatch):
    ov = [f"domain.cells={cells}", f"material.transport={transport}", "numerics.knudsen_cap=0"]  # (sts has no Knudsen cap)
    num = build(load_scene(case, ov + ["numerics.kernel=numpy"]))
    Q = _perturbed(num)
    full_np, _ = num.model.rhs(Q)
    # the compiled kernels (the Enskog set's are compiled per process, ~15 s: numpy only for it)
    full_nb = build(load_scene(case, ov)).model.rhs(Q)[0] if transport == "kinetic_model" else full_np
    D, Dmax = diffusive_rhs(num.model, Q)
    assert Dmax > 0 and np.max(np.abs(D)) > 0.1 * np.max(np.abs(full_np))  # not vacuous
    assert np.all(D[0] == 0.0)
    _no_diffusion(monkeypatch)
    hyp, _ = num.model.rhs(Q)  # the same right-hand side without any diffusive flux
    scale = np.max(np.abs(full_np), axis=1, keepdims=True)
    assert np.max(np.abs(full_np - D - hyp) / scale) < 1e-13
    assert np.max(np.abs(full_nb - D - hyp) / scale) < 1e-12


def _rkl2_polynomial(s, z):
    c = rkl2_coefficients(s)
    Y0 = np.ones_like(z)
    Ym2, Ym1 = Y0, Y0 + c[0][2] * z
    for j in range(2, s + 1):
        mu, nu, mt, gt = c[j - 1]
        Ym2, Ym1 = Ym1, mu * Ym1 + nu * Ym2 + (1 - mu - nu) * Y0 + mt * z * Ym1 + gt * z
    return Ym1


@pytest.mark.parametrize("s", [2, 3, 7, 20, 40])
def test_rkl2_stability_interval_and_order(s):
    beta = 2.0 * rkl2_ratio(s)  # (s^2 + s - 2)/2: the published interval, in dt * lambda
    z = -np.linspace(0.0, beta, 20001)
    assert np.max(np.abs(_rkl2_polynomial(s, z))) <= 1.0 + 1e-12
    zz = np.array([1e-2, 5e-3])
    err = np.abs(_rkl2_polynomial(s, zz) - np.exp(zz))
    assert abs(np.log(err[0] / err[1]) / np.log(2.0) - 3.0) < 0.05  # local error z^3: second order
    assert rkl2_stages_for(rkl2_ratio(s)) == s and rkl2_stages_for(rkl2_ratio(s) * 1.001) == s + 1


def test_split_step_converges_at_second_order():
    """Nonlinear heat mode (amplitude 0.05) on 256 cells (dx 0.35 l): the explicit step is diffusion-limited
    4x below the CFL one; the split step at dt = 0.1, 0.05, 0.025 (below the CFL step; 2-4 RKL2 stages per half step) against
    ssprk3 at fourier 0.2 (third order, error < 1e-9): fitted slope 2."""
    base = ["domain.cells=256", "initial.amplitude=0.05", "stop.scaled_time=4", "output.progress=false"]
    ref = build(load_scene("heat_mode_1d.toml", base + ["numerics.fourier=0.2"]))
    ref.run(progress=False)
    scale = np.std(ref.Q, axis=1)
    dts, errs, stages = [0.1, 0.05, 0.025], [], []
    for dt in dts:
        sim = build(load_scene("heat_mode_1d.toml", base + ["numerics.diffusion=sts", f"numerics.dt_max={dt}"]))
        sim.run(progress=False)
        stages.append(sim.sts.last_stages)
        errs.append(float(np.max(np.sqrt(np.mean((sim.Q - ref.Q) ** 2, axis=1)) / scale)))
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert abs(slope - 2.0) < 0.15, (errs, slope)
    assert errs[-1] < 1e-6 and stages[0] >= 3, (errs, stages)


def _rate(case, ov):
    sim = build(load_scene(case, ov + ["output.progress=false"]))
    sim.run(progress=False)
    h = sim.history_columns()
    return np.polyfit(h["scaled_time"], np.log(h["mode_amplitude"]), 1)[0], sim


@pytest.mark.parametrize("case,cells,kernel", [("shear_mode_1d.toml", 32, "auto"), ("heat_mode_1d.toml", 32, "auto"),
                                               ("shear_mode_1d.toml", 128, "auto"), ("heat_mode_1d.toml", 128, "auto"),
                                               ("heat_mode_1d.toml", 32, "numpy")])
def test_mode_rates_match_the_explicit_scheme(case, cells, kernel):
    ex, _ = _rate(case, [f"domain.cells={cells}", f"numerics.kernel={kernel}"])
    st, sim = _rate(case, [f"domain.cells={cells}", "numerics.diffusion=sts", f"numerics.kernel={kernel}"])
    assert (sim.sts._compiled is None) == (kernel == "numpy")
    assert abs(st / ex - 1.0) < 1e-4
    assert sim.sts.stages > 0 and sim.sts.splits == 0 and sim.sts.step_splits == 0


@pytest.mark.parametrize("ov,match", [
    (["numerics.diffusion=implicit"], "numerics.diffusion"),
    (["numerics.diffusion=sts", "numerics.time_scheme=fipy_imex"], "numerics.diffusion = 'sts' needs an explicit"),
    (["numerics.diffusion=sts", "numerics.sts_max_stages=1"], "numerics.sts_max_stages"),
])
def test_bad_sts_keys_are_refused(ov, match):
    with pytest.raises(SceneError, match=match):
        build(load_scene("shear_mode_1d.toml", ov))


@pytest.mark.parametrize("case", ["hcs.toml", "heated_plates_1d.toml", "usf_dilute.toml"])
def test_sts_refuses_scenes_without_a_periodic_free_cooling_grid(case):
    with pytest.raises(SceneError, match="numerics.diffusion = 'sts' needs (a periodic freely cooling|an explicit)"):
        load_scene(case, ["numerics.diffusion=sts"])


def test_beyond_the_closure_the_sts_run_stops_cleanly(tmp_path):
    """The coarse default cluster scene without the max_phi stop, super-time-stepped: the run ends on the
    closure's limit (phi > 0.49) with the clean SimulationError, its error checkpoint and error.txt."""
    from granhydro.output.checkpoint import list_checkpoints

    sim = build(load_scene(None, ["domain.cells=24", "stop.scaled_time=400", "stop.max_phi=1", "output.progress=false",
                                  "output.vtk=false", "numerics.diffusion=sts"]))
    with pytest.raises(SimulationError, match=r"phi = 0\.49.*outside the valid range phi <= 0\.49"):
        sim.run(out=tmp_path / "run", progress=False)
    assert (tmp_path / "run" / "error.txt").exists() and list_checkpoints(tmp_path / "run")
    h = sim.history_columns()
    assert np.max(np.abs(np.asarray(h["mass"]) / h["mass"][0] - 1)) < 1e-12
    assert h["sts_stages"][-1] > 0


@pytest.mark.parametrize("case,cells", [("cluster_2d.toml", 16), ("cluster_3d.toml", 8), ("heat_mode_1d.toml", 16),
                                        ("shear_mode_1d.toml", 16)])
def test_compiled_diffusive_rhs_equals_the_numpy_reference(case, cells):
    pytest.importorskip("numba")
    from granhydro.solver._diffusion_nb import CompiledDiffusion

    sim = build(load_scene(case, [f"domain.cells={cells}", "numerics.knudsen_cap=0"]))  # (sts has no Knudsen cap)
    Q = _perturbed(sim)
    cd = CompiledDiffusion(sim.model)
    for fs in (False, True):
        ref, dref = diffusive_rhs(sim.model, Q, free_streaming=fs)
        got, dgot = cd(Q, fs)
        assert np.max(np.abs(got - ref)) <= 1e-12 * np.max(np.abs(ref)) and abs(dgot / dref - 1) < 1e-14
    st = build(load_scene(case, [f"domain.cells={cells}", "numerics.diffusion=sts", "numerics.knudsen_cap=0"])).sts
    assert st._compiled is not None  # the split step uses it on the compiled path


def test_a_diffusivity_that_outgrows_every_split_stops_the_run_cleanly(tmp_path, monkeypatch):
    """The void failure of the 2D late stage at dx = 2 l (docs/accuracy.md), forced on a small scene: the
    sweeps' diffusivity growth test always fails, every split too; the run stops with SimulationError naming
    the emptiest cell, after writing the error checkpoint of the last good state and error.txt."""
    from granhydro.output.checkpoint import list_checkpoints
    from granhydro.solver import sts

    monkeypatch.setattr(sts, "DMAX_GROWTH", -1.0)
    sim = build(load_scene("shear_mode_1d.toml", ["numerics.diffusion=sts", "output.progress=false"]))
    with pytest.raises(SimulationError, match="diffusivity grows without bound within a sweep"):
        sim.run(out=tmp_path / "run", progress=False)
    assert (tmp_path / "run" / "error.txt").exists() and list_checkpoints(tmp_path / "run")
    assert sim.step == 0 and sim.sts.splits > 0
