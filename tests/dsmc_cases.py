"""Scene text for the DSMC tests: a uniform box at rest (``[initial] kind = "hcs"``) and its parse with a ``[dsmc]`` section.

Shared by tests/test_dsmc_engine.py and tests/test_dsmc_scenes.py; no output files, no progress line.
"""
from __future__ import annotations

from granhydro.scene import Scene, parse_scene


def uniform_case(alpha, phi, L, cells, closure="carnahan_starling", dim=1) -> str:
    """``[material]``, ``[domain]`` (``dim`` dimensions, ``cells`` output cells a side, length ``L`` in sigma),
    ``[initial]`` and ``[stop]`` (scaled time 1000) of a uniform case; no ``[output]`` nor ``[dsmc]``."""
    return f"""
[material]
alpha = {alpha}
phi = {phi}
closure = "{closure}"
[domain]
dimension = {dim}
length = {L}
length_unit = "sigma"
cells = {cells}
[initial]
kind = "hcs"
[stop]
scaled_time = 1000.0
"""


def equilibrium_observables(sim, steps: int, blocks: int):
    """Step ``sim`` (a ``SceneDSMC``) ``steps`` times, sampling every step into ``blocks`` windows: the mean p*,
    the mean collisional p* (diagonal) and the collision frequency per particle."""
    from dsmc.sampling import CellSampler

    sim.sampler = CellSampler(sim.out_grid.ncells, blocks, sim.n_mean, sim.w_out)
    sim.sampler.reset(steps)
    for _ in range(steps):
        sim.step()
        sim.sample()
    f, _ = sim.sampler.fields()
    return float(f["p_star"].mean()), float(f["P_collisional_diag"].mean()), sim.collisions_per_particle / sim.time


def dsmc_scene(body: str, dsmc: str) -> Scene:
    """Parse ``body`` with ``[output] vtk = false, progress = false`` and the ``[dsmc]`` lines ``dsmc``."""
    return parse_scene(body + "\n[output]\nvtk = false\nprogress = false\n[dsmc]\n" + dsmc)


def assert_refused_step_keeps_state(sim, phi_max: float) -> None:
    """A step of ``sim`` (a ``SceneDSMC``) under a closure whose range ends at ``phi_max`` (below the gas's
    density) raises ``DSMCError`` and leaves positions, velocities, smoothed densities, the generator and the
    clock as they were; the scene's closure is put back afterwards."""
    import json

    import numpy as np
    import pytest

    from dsmc.scene_run import DSMCError

    class Tight:  # a closure whose range ends below the gas's density
        name, valid_range = "tight", f"phi < {phi_max:g}"

        def chi(self, phi):
            return np.ones_like(phi)

    Tight.phi_max = phi_max
    before = (sim.x.copy(), sim.v.copy(), sim.density.n_bar.copy(), json.dumps(sim.rng.bit_generator.state),
              sim.step_count, sim.time)
    closure, sim.closure = sim.closure, Tight()
    try:
        with pytest.raises(DSMCError, match="exceeds the tight closure's range"):
            sim.step()
    finally:
        sim.closure = closure
    assert np.array_equal(sim.x, before[0]) and np.array_equal(sim.v, before[1])
    assert np.array_equal(sim.density.n_bar, before[2])
    assert json.dumps(sim.rng.bit_generator.state) == before[3] and (sim.step_count, sim.time) == before[4:]
