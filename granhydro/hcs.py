"""The homogeneous cooling state (HCS): Haff's law (19) and the scaled variables.

Code units ``m = sigma = k_B = 1``.  With ``T_H(t)`` the HCS temperature,
``nu_H(t) = nu(n, T_H(t))`` the kinetic-model collision frequency and
``v0_H = sqrt(2 T_H / m)``, the scaled variables of docs/theory.md are

* scaled time ``s`` with ``ds = nu_H(t) dt``,
* length in units of ``l = v0_H / nu_H`` (constant in time for hard spheres),
* ``theta = T / T_H``, ``u = U / v0_H``.

In these variables the HCS is the steady state and the balance equations gain
``+ (zeta*/2) u`` and ``+ zeta* theta`` with ``zeta* = zeta_H / nu_H`` (``(5c/12)(1 - alpha^2)``
for the kinetic model).  ``nu`` and ``zeta`` are those of the transport set
(:mod:`granhydro.transport`; default ``kinetic_model``), so Haff's law uses the set's cooling
rate and the scaled clock the set's collision frequency.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .closures import (
    Closure,
    check_state,
    collision_frequency,
    get_closure,
    n_from_phi,
    nu,
    zeta,
)
from .transport import TransportSet, get_transport

__all__ = ["zeta_star", "mean_free_path_l", "HCS"]


def zeta_star(alpha: float, transport=None) -> float:
    """``zeta* = zeta_H / nu_H`` of the transport set, independent of density.

    Kinetic model: ``(5c/12)(1 - alpha^2)``; enskog: ``(5/12)(1 - alpha^2)(1 + 3 a2/16)``.
    """
    return get_transport(transport).zeta_star(alpha)


def mean_free_path_l(n, closure=None, transport=None):
    """The length unit ``l = v0 / nu`` (in sigma; kinetic model: ``(5c / 16) sqrt(2/pi) / (n chi sigma^2)``)."""
    cl = get_closure(closure)
    return float(math.sqrt(2.0) / nu(n, 1.0, cl, transport))  # v0 = sqrt(2) at T = 1; l independent of T


@dataclass(frozen=True)
class HCS:
    """Haff's law and the scales of the homogeneous cooling state.

    Parameters
    ----------
    alpha : restitution coefficient, 0 < alpha <= 1.
    phi : solid fraction (range-checked against the closure).
    T0 : initial granular temperature (code units, m sigma^2/tau^2), default 1.
    closure : contact-value closure (name or :class:`~granhydro.closures.Closure`).
    transport : transport set (name or :class:`~granhydro.transport.TransportSet`; default kinetic_model).
    """

    alpha: float
    phi: float
    T0: float = 1.0
    closure: Closure | str | None = None
    transport: TransportSet | str | None = None

    def __post_init__(self):
        cl = get_closure(self.closure)
        object.__setattr__(self, "closure", cl)
        ts = get_transport(self.transport)
        object.__setattr__(self, "transport", ts)
        ts.check_alpha(self.alpha)
        n, T, a, _ = check_state(n_from_phi(self.phi), self.T0, self.alpha, cl)
        object.__setattr__(self, "alpha", a)
        object.__setattr__(self, "phi", float(self.phi))
        object.__setattr__(self, "T0", float(T))

    # -- constants ----------------------------------------------------------------
    @property
    def n(self) -> float:
        return float(n_from_phi(self.phi))

    @cached_property  # a constant of the frozen state: the run loop's clock reads it every step
    def zeta_star(self) -> float:
        return zeta_star(self.alpha, self.transport)

    @cached_property  # a constant of the frozen state: the run loop's clock reads it every step
    def zeta0(self) -> float:
        """Cooling rate at t = 0."""
        return float(zeta(self.n, self.T0, self.alpha, self.closure, self.transport))

    @cached_property  # a constant of the frozen state: the run loop's clock reads it every step
    def nu0(self) -> float:
        """Collision frequency nu at t = 0."""
        return float(nu(self.n, self.T0, self.closure, self.transport))

    @cached_property  # a constant of the frozen state: the run loop's clock reads it every step
    def t0(self) -> float:
        """Haff time ``t0 = 2 / zeta(T0)`` (infinite for alpha = 1)."""
        z = self.zeta0
        return math.inf if z == 0.0 else 2.0 / z

    @property
    def l(self) -> float:
        """Length unit ``l = v0/nu`` in sigma (constant in time)."""
        return mean_free_path_l(self.n, self.closure, self.transport)

    # -- time dependence ----------------------------------------------------------
    def temperature(self, t):
        """Haff's law ``T(t) = T0 (1 + t/t0)^-2``."""
        t = np.asarray(t, dtype=float)
        return self.T0 / (1.0 + t / self.t0) ** 2

    def nu_H(self, t):
        return self.nu0 / (1.0 + np.asarray(t, dtype=float) / self.t0)

    def v0_H(self, t):
        return np.sqrt(2.0 * self.temperature(t))

    def scaled_time(self, t):
        """``s(t) = int_0^t nu_H dt' = (2/zeta*) ln(1 + t/t0)`` (``nu0 t`` if elastic)."""
        t = np.asarray(t, dtype=float)
        if math.isinf(self.t0):
            return self.nu0 * t
        return (2.0 / self.zeta_star) * np.log1p(t / self.t0)

    def physical_time(self, s):
        """Inverse of :meth:`scaled_time`."""
        s = np.asarray(s, dtype=float)
        if math.isinf(self.t0):
            return s / self.nu0
        return self.t0 * np.expm1(0.5 * self.zeta_star * s)

    def collisions_per_particle(self, t):
        """Collisions per particle up to t: ``int omega_E dt = collisions_per_nu s`` (5c/4 s for the kinetic model)."""
        return self.transport.collisions_per_nu * self.scaled_time(t)

    def time_from_collisions(self, c):
        return self.physical_time(np.asarray(c, dtype=float) / self.transport.collisions_per_nu)

    def collision_frequency0(self) -> float:
        return float(collision_frequency(self.n, self.T0, self.closure, self.transport))
