"""Stepping for the hydro solver's tests: ``nsteps`` steps as the run loop takes them (``Simulation.take_step``:
the first evaluation reused, dt the smallest step limit), returning the last step's limits to compare.

Shared by tests/test_solver_kernels.py and tests/test_knudsen_cap.py.
"""
from __future__ import annotations


def steps(sim, nsteps):
    """Advance ``sim`` ``nsteps`` steps at its step limits; the limits of the last step (a dict)."""
    for _ in range(nsteps):
        first = sim.model.rhs(sim.Q)
        lim = sim.step_limits(cached=sim.model.last_check)
        sim.advance(min(lim.values()), first=first)
    return lim
