"""The von Neumann step check carries the Rhie-Chow mass-flux correction (granhydro/solver/steprule.py).

Its density-row term, 4 beta sum_a sin^4(theta_a/2)/dx_a / c times the pressure coefficients, is checked against an
independent computation: the decay rate of a density checkerboard measured in a solver run (elastic, small steps),
which is the least damped eigenvalue at theta = pi. With the correction in, the check refuses the largest step
settings where the run's checkerboard grows (docs/accuracy.md: 128x in s = 20 at rhie_chow 1, fourier 1.2) and
accepts the ones where it decays."""
from __future__ import annotations

import math

import numpy as np
import pytest

from granhydro.scene import SceneError, load_scene
from granhydro.solver import Simulation
from granhydro.solver import steprule

BOX = ["initial.kind=hcs", "domain.length_unit=l", "domain.length=32", "output.progress=false"]


@pytest.mark.parametrize("rc", [0.1, 0.5])
def test_the_checkerboard_decays_at_the_rate_of_the_step_rules_operator(rc):
    sc = load_scene("heat_mode_1d.toml", BOX + ["stop.scaled_time=4", f"numerics.rhie_chow={rc}", "numerics.fourier=0.1",
                                                "numerics.cfl=0.1", "material.alpha=1.0"])
    sim0 = Simulation(sc)
    Q = sim0.Q.copy()
    sign = (-1.0) ** np.arange(Q.shape[1])
    n, T = Q[0] * (1 + 1e-6 * sign), Q[-1] / (1.5 * Q[0])
    Q[0], Q[1], Q[-1] = n, 0.0, 1.5 * n * T
    sim = Simulation(sc, Q=Q)
    a0 = float(np.mean(sim.fields()["rho"] * sign))
    sim.run(progress=False)
    measured = math.log(abs(float(np.mean(sim.fields()["rho"] * sign)) / a0)) / 4.0
    at_pi = steprule.spectrum(sim0, ntheta=129)[: 128 * 3].reshape(128, 3)[-1]  # the one-axis family, theta = pi
    predicted = float(np.max(at_pi.real))
    assert predicted == pytest.approx(measured, rel=1e-4)
    assert predicted < -3.0 * rc  # the correction is what damps it (without it the elastic checkerboard stays)


@pytest.mark.parametrize("rc,stable", [(0.25, True), (0.5, True), (1.0, False)])
def test_the_largest_steps_are_refused_where_the_checkerboard_grows(rc, stable):
    knobs = ["numerics.cfl=1.5", "numerics.fourier=1.2", "numerics.collision_dt=2", f"numerics.rhie_chow={rc}"]
    sc = load_scene("heat_mode_1d.toml", BOX + ["stop.scaled_time=20", *knobs])
    if stable:
        Simulation(sc)
    else:
        with pytest.raises(SceneError, match=r"numerics.fourier = 1.2 .* linearly unstable"):
            Simulation(sc)
    Simulation(load_scene("heat_mode_1d.toml", BOX + ["numerics.cfl=0.5", "numerics.fourier=1.2",
                                                      f"numerics.rhie_chow={rc}"]))  # the CFL limit binds: it decays


def test_an_axis_without_its_velocity_carries_no_correction():
    """shear_mode_1d carries only u_y: the scheme has no mass flux along x, hence no Rhie-Chow term (its density
    right-hand side is the same at rhie_chow 0 and 1), and the check does not add one: the settings rhie_chow = 0
    accepts are accepted at 1 (this run is stable to s = 100)."""
    knobs = ["numerics.cfl=1.5", "numerics.fourier=1.2", "numerics.collision_dt=2"]
    lams = [steprule.spectrum(Simulation(load_scene("shear_mode_1d.toml", knobs + [f"numerics.rhie_chow={rc}"])))
            for rc in (0.0, 1.0)]
    np.testing.assert_array_equal(lams[0], lams[1])


def test_the_refusal_names_a_bound_that_is_itself_stable():
    from granhydro.solver.steprule import _round_down

    assert _round_down(1.1976) == 1.19 and _round_down(0.0123456) == 0.0123 and _round_down(2.0) == 2.0
