"""Particle state: a few arrays plus a JSON-able dict (checkpoint/restart friendly).

Code units ``m = sigma = k_B = 1``.  The simulation works with *internal*
velocities ``v`` kept of order 1 by exact rescalings (hard spheres have no
intrinsic time scale: scaling all velocities by ``lambda`` is the same
trajectory with time scaled by ``1/lambda``).  Physical velocities are
``exp(log_scale) * v``; physical time is accumulated as
``dt_phys = dt_internal * exp(-log_scale)``, so ``T(t)`` is reported through
``log_T`` without underflow however long the run.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["ParticleState"]

STATE_VERSION = 1


@dataclass
class ParticleState:
    """Mutable particle state of a DSMC run.

    Attributes
    ----------
    v : internal velocities, shape ``(3, N)`` (structure of arrays), sigma/tau_internal.
    x : positions, shape ``(3, N)`` in sigma, or None in a homogeneous scene (no grid).
    log_scale : ln of the factor from internal to physical velocities.
    time : physical time t (code units, time unit of the initial temperature).
    step : steps taken.
    collisions : accepted collisions so far (each involves two particles).
    rng : numpy Generator; its ``bit_generator.state`` is part of the checkpoint.
    """

    v: np.ndarray
    rng: np.random.Generator
    x: np.ndarray | None = None
    log_scale: float = 0.0
    time: float = 0.0
    step: int = 0
    collisions: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def n_particles(self) -> int:
        return int(self.v.shape[1])

    @property
    def collisions_per_particle(self) -> float:
        return 2.0 * self.collisions / self.n_particles

    def internal_temperature(self) -> float:
        """``T_internal = <|v - <v>|^2> / 3`` (m = 1)."""
        v = self.v
        mean = v.mean(axis=1)
        return float(np.mean(np.einsum("ij,ij->j", v, v)) / 3.0 - mean @ mean / 3.0)

    def log_temperature(self) -> float:
        """ln of the physical granular temperature."""
        return math.log(self.internal_temperature()) + 2.0 * self.log_scale

    def physical_velocities(self) -> np.ndarray:
        return self.v * math.exp(self.log_scale)

    def rescale(self, factor: float) -> None:
        """Multiply internal velocities by ``factor`` (exact; physical state unchanged)."""
        self.v *= factor
        self.log_scale -= math.log(factor)

    # --- checkpoint form ---------------------------------------------------------
    def to_arrays(self) -> dict[str, np.ndarray]:
        out = {"v": self.v}
        if self.x is not None:
            out["x"] = self.x
        return out

    def to_meta(self) -> dict[str, Any]:
        return {
            "state_version": STATE_VERSION,
            "log_scale": self.log_scale,
            "time": self.time,
            "step": self.step,
            "collisions": self.collisions,
            "rng_state": self.rng.bit_generator.state,
            "bit_generator": type(self.rng.bit_generator).__name__,
            "extra": self.extra,
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> "ParticleState":
        if meta.get("state_version") != STATE_VERSION:
            raise ValueError(f"state_version = {meta.get('state_version')!r} is not the supported {STATE_VERSION}")
        bg = getattr(np.random, meta["bit_generator"])()
        bg.state = meta["rng_state"]
        return cls(
            v=np.ascontiguousarray(arrays["v"], dtype=float),
            x=None if "x" not in arrays else np.ascontiguousarray(arrays["x"], dtype=float),
            rng=np.random.Generator(bg),
            log_scale=float(meta["log_scale"]),
            time=float(meta["time"]),
            step=int(meta["step"]),
            collisions=int(meta["collisions"]),
            extra=dict(meta.get("extra", {})),
        )

    def meta_json(self) -> str:
        return json.dumps(self.to_meta())
