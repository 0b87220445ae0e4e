"""The read-only view of a simulation's state that every writer consumes.

Both the FiPy solver and dsmc produce a :class:`Snapshot` (``sim.snapshot()``);
writers (VTK series, diagnostics CSV, checkpoints, plots) only read it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Snapshot:
    """Fields on a periodic box at one instant.

    Attributes
    ----------
    step : time steps taken so far.
    time : physical time t (code units).
    scaled_time : HCS scaled time s (``ds = nu_H dt``).
    collisions_per_particle : collisions per particle so far.
    lengths : box side per resolved direction, in sigma (len = dimension, 0 for a homogeneous scene).
    shape : cells per resolved direction (same length as ``lengths``).
    cell_data : name -> array of shape ``shape`` (scalar) or ``shape + (3,)`` (vector), index order (x, y, z).
        Conventional names: ``n, phi, T, theta, U, p, vorticity``; dsmc adds ``count`` and ``<name>_stderr``.
    field_data : name -> scalar or string (alpha, phi, closure, units, scales, ...; see ``run_metadata``).
    """

    step: int
    time: float
    scaled_time: float
    collisions_per_particle: float
    lengths: tuple[float, ...]
    shape: tuple[int, ...]
    cell_data: dict[str, np.ndarray] = field(default_factory=dict)
    field_data: dict[str, Any] = field(default_factory=dict)

    @property
    def dimension(self) -> int:
        return len(self.shape)
