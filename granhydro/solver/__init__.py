"""The FiPy-grid granular hydrodynamics solver (balance equations (27)-(29), kinetic-model fluxes).

``build(scene)`` returns a :class:`Simulation`; ``Simulation.run(out=...)`` runs it.  See
``docs/numerics.md`` for the formulation.
"""
from .model import Model, StateError
from .simulation import RunInterrupted, Simulation, SimulationError, build, carried_components

__all__ = ["build", "Simulation", "SimulationError", "RunInterrupted", "StateError", "Model", "carried_components"]
