"""The DSMC step in local collision times (dsmc/stepsize.py): the diagnostics column ``step_local`` against an
independent computation from the particles, the clock identity it rests on, and the warning of a long step."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from dsmc_cases import dsmc_scene, uniform_case


def _sim(step, N=20000, kernel="numba"):
    from dsmc.engine import SceneDSMC

    scene = dsmc_scene(uniform_case(0.9, 0.1, 40.0, 8, dim=2),
                       f"particles = {N}\nstep = {step}\nkernel = \"{kernel}\"\nseed = 4")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return SceneDSMC(scene, 0)


@pytest.mark.parametrize("kernel", ["numba", "numpy"])
def test_step_local_is_omega_E_dt_of_the_densest_output_cell(kernel):
    """``step_local`` against the same quantity computed here from the particles' positions: the particles of
    the densest smoothed output cell (by their coordinates, not the engine's cell index), their temperature
    about their mean velocity, and omega_E = 4 sqrt(pi) chi n sqrt(T) with the Carnahan-Starling chi written out."""
    from dsmc.stepsize import local_step

    sim = _sim(0.1, kernel=kernel)
    assert math.isnan(local_step(sim)[0])  # no step yet
    for _ in range(5):
        sim.step()
    got, phi, theta = local_step(sim)
    n_out = sim.out_density()
    o = int(np.argmax(n_out))
    dx = np.asarray(sim.out_grid.dx)
    shape = sim.out_grid.shape
    ij = np.minimum((sim.x / dx[:, None]).astype(int), np.array(shape)[:, None] - 1)
    mine = (ij[0] + shape[0] * ij[1]) == o
    v = sim.v[:, mine]
    T = sum(float(np.var(v[k], ddof=1)) for k in range(3)) / 3.0
    n = float(n_out[o])
    ph = math.pi * n / 6.0
    chi = (1.0 - 0.5 * ph) / (1.0 - ph) ** 3
    want = 4.0 * math.sqrt(math.pi) * chi * n * math.sqrt(T) * sim.last_dt
    assert got == pytest.approx(want, rel=1e-12)
    assert phi == pytest.approx(ph, rel=1e-12) and theta == pytest.approx(T / sim.T_H(), rel=1e-12)


def test_the_step_is_step_collision_times_at_the_mean_density_and_T_H():
    """The clock the local step is measured against: omega_E(n_mean, T_H) dt = dsmc.step, with T_H at the middle of
    the last step (to 1e-4: T_H cools over a step), and in the uniform start the densest cell's step lies between the step and 1.6x it (density
    noise of ~78 particles per output cell, temperature noise)."""
    from dsmc.stepsize import local_step

    sim = _sim(0.2)
    for _ in range(10):
        sim.step()
    n, T_H = sim.n_mean, sim.T_H(sim.time - 0.5 * sim.last_dt)
    ph = math.pi * n / 6.0
    chi = (1.0 - 0.5 * ph) / (1.0 - ph) ** 3
    assert 4.0 * math.sqrt(math.pi) * chi * n * math.sqrt(T_H) * sim.last_dt == pytest.approx(0.2, rel=1e-4)
    assert 0.2 <= local_step(sim)[0] <= 0.32


def test_a_long_step_warns_once_with_the_expected_bias_and_the_default_does_not():
    from dsmc.stepsize import StepSizeWarning, transport_rate_bias

    assert transport_rate_bias(1.0) == pytest.approx(-0.051) and transport_rate_bias(0.5) == pytest.approx(-0.01275)
    sim = _sim(0.8, N=5000)
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        for _ in range(30):
            sim.step()
    texts = [str(w.message) for w in got if issubclass(w.category, StepSizeWarning)]
    assert len(texts) == 1, texts
    assert texts[0].startswith("dsmc.step = 0.8: the densest region") and "docs/accuracy.md" in texts[0]
    sim = _sim(0.1, N=5000)
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        for _ in range(30):
            sim.step()
    assert not [w for w in got if issubclass(w.category, StepSizeWarning)]
