"""The step rule's Fourier number in the late cluster stage (docs/accuracy.md, "The late stage without a model change").

There the explicit diffusion limit of the voids sets the step (10-40x below the CFL limit); SSP-RK3
is stable on the negative real axis to |z| = 2.51, i.e. up to ``numerics.fourier`` ~ 1.25 for pure
diffusion, and the scenes accept 0 < fourier <= 1.2.  Raising it from the default 0.5 to 1 halves the
steps of a diffusion-limited run: the smooth shear and heat mode rates (the issue's 1e-4) stay those
of the default to < 1e-6 (measured 2e-8 and 4e-10), and the von Neumann check of the step rule
accepts it on the cluster scenes.
"""
import numpy as np
import pytest

from granhydro.scene import load_scene
from granhydro.solver import build


def _rate(case, overrides):
    sim = build(load_scene(case, overrides + ["output.progress=false"]))
    binding = min(sim.step_limits().items(), key=lambda kv: kv[1])[0]
    sim.run(progress=False)
    h = sim.history_columns()
    return np.polyfit(h["scaled_time"], np.log(h["mode_amplitude"]), 1)[0], sim.step, binding


@pytest.mark.parametrize("case", ["shear_mode_1d.toml", "heat_mode_1d.toml"])
def test_fourier_one_keeps_the_mode_rates(case):
    ref, steps_ref, binding = _rate(case, ["domain.cells=128", "numerics.fourier=0.5"])
    got, steps, _ = _rate(case, ["domain.cells=128", "numerics.fourier=1.0"])
    assert binding == "diffusion" and steps < 0.55 * steps_ref  # the diffusion limit did bind, and doubled
    assert abs(got / ref - 1) < 1e-6


@pytest.mark.parametrize("case", ["cluster_3d.toml", "default_cluster_2d.toml"])
def test_step_rule_accepts_fourier_one_on_the_cluster_scenes(case):
    from granhydro.solver.steprule import SPURIOUS_RATE, spectrum, spurious_rate

    sim = build(load_scene(case, ["numerics.fourier=1.0"]))  # check_step_rule (the von Neumann check) runs in build
    lim = sim.step_limits()
    dt_s = min(lim.values()) * (sim.nu_ref if sim.scaled else float(sim.hcs.nu_H(sim.time)))
    lams = spectrum(sim)
    scheme = sim.scene.numerics.time_scheme.value
    assert spurious_rate(scheme, dt_s, lams) <= SPURIOUS_RATE  # the step fourier = 1 gives is linearly stable
    assert spurious_rate(scheme, 4.0 * dt_s, lams) > SPURIOUS_RATE  # and the check can fail: 4x that step is not
