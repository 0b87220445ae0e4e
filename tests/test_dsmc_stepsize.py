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
def test_step_local_is_omega_E_dt_of_the_densest_block(kernel):
    """``step_local`` against the same quantity computed here from the particles' positions: the densest 3 x 3
    block of output cells (312 particles per cell: the smallest odd block with 500), its mean smoothed density,
    the temperature of its particles (found by their coordinates, not the engine's cell index) about their mean
    velocity, and omega_E = 4 sqrt(pi) chi n sqrt(T) with the Carnahan-Starling chi written out."""
    from dsmc.stepsize import block_halfwidth, local_step

    sim = _sim(0.1, kernel=kernel)
    assert math.isnan(local_step(sim)[0])  # no step yet
    for _ in range(5):
        sim.step()
    assert block_halfwidth(sim) == 1
    got, phi, theta = local_step(sim)
    nx, ny = sim.out_grid.shape
    n_out = sim.out_density().reshape((nx, ny), order="F")
    n_blk = sum(np.roll(np.roll(n_out, -a, axis=0), -b, axis=1) for a in (-1, 0, 1) for b in (-1, 0, 1)) / 9.0
    ox, oy = np.unravel_index(int(np.argmax(n_blk)), (nx, ny))
    dx = np.asarray(sim.out_grid.dx)
    ix = np.minimum((sim.x[0] / dx[0]).astype(int), nx - 1)
    iy = np.minimum((sim.x[1] / dx[1]).astype(int), ny - 1)
    mine = (((ix - ox + 1) % nx) <= 2) & (((iy - oy + 1) % ny) <= 2)
    v = sim.v[:, mine]
    T = sum(float(np.var(v[k], ddof=1)) for k in range(3)) / 3.0
    n = float(n_blk[ox, oy])
    ph = math.pi * n / 6.0
    chi = (1.0 - 0.5 * ph) / (1.0 - ph) ** 3
    want = 4.0 * math.sqrt(math.pi) * chi * n * math.sqrt(T) * sim.last_dt
    assert got == pytest.approx(want, rel=1e-10)
    assert phi == pytest.approx(ph, rel=1e-12) and theta == pytest.approx(T / sim.T_H(), rel=1e-10)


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
    assert 0.2 <= local_step(sim)[0] <= 0.25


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
    for step in (0.1, 0.5):  # a uniform gas at step 0.5 (78 particles per output cell) reads 0.52-0.56: no warning
        sim = _sim(step, N=5000)
        with warnings.catch_warnings(record=True) as got:
            warnings.simplefilter("always")
            for _ in range(60):
                sim.step()
        assert not [w for w in got if issubclass(w.category, StepSizeWarning)], step


def test_a_resumed_replica_does_not_repeat_the_step_warning():
    """The once-per-replica warnings are part of the checkpoint: a replica resumed after it warned stays silent,
    and one resumed before it warned still warns (the flag is restored, not forced)."""
    import json

    from dsmc.engine import SceneDSMC
    from dsmc.stepsize import StepSizeWarning

    def resumed(sim):
        meta = json.loads(json.dumps({**sim.state_meta(), "scaled_time": sim.s, "time": sim.time}))  # as written
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return SceneDSMC(sim.scene, 0, state=(sim.state_arrays(), meta))

    def step_warnings(sim, steps):
        with warnings.catch_warnings(record=True) as got:
            warnings.simplefilter("always")
            for _ in range(steps):
                sim.step()
        return [w for w in got if issubclass(w.category, StepSizeWarning)]

    sim = _sim(0.8, N=5000)
    fresh = resumed(sim)  # resumed before any step: it has not warned yet
    assert len(step_warnings(sim, 30)) == 1
    assert sim.state_meta()["warned"]["step"] is True
    assert not step_warnings(resumed(sim), 30)
    assert len(step_warnings(fresh, 30)) == 1
