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
