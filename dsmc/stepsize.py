"""The DSMC time step in *local* collision times, and the expected transport bias of a long one.

``dsmc.step`` fixes the step in Enskog collisions per particle at the scene's mean density and ``T_H``
(docs/dsmc_scenes.md). Where the gas clusters, the local Enskog collision frequency
``omega_E = 4 sqrt(pi) chi n sigma^2 sqrt(T/m)`` (docs/theory.md) is higher, so the same step is longer
there in local collision times: about ``n chi sqrt(T)`` over its mean-density value. At phi = 0.4 in a
phi = 0.1 gas that is 4 x 3.1 x sqrt(theta).

The step error of DSMC transport was measured on the seeded shear mode (docs/accuracy.md, "DSMC time
step on the shear mode"). Up to step 0.5, no bias is resolved (+-1.5 %). At step 1 the shear rate is
5.1 % low (3.9 standard errors). The known time-step error of DSMC transport is quadratic in the step,
so this module's estimate is ``-5.1 % x step_local^2``: -1.3 % at 0.5, which is consistent with the
unresolved -1.2 +- 1.7 % measured there.

:func:`local_step` is the diagnostics column ``step_local``: the step in local collision times at the
densest smoothed output cell, with the temperature of that cell's particles. It is a largest value over
the cells, so in a uniform gas it reads above ``dsmc.step`` by the density noise (about 1.3x at 60
particles per output cell). The engine warns once per replica (:class:`StepSizeWarning`) when it passes
:data:`STEP_WARN_ABOVE` (0.63, where the expected change reaches 2 %).
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["STEP_WARN_ABOVE", "WARN_BIAS", "StepSizeWarning", "transport_rate_bias", "local_step", "step_warning"]

#: The shear-mode rate's relative change at step 1 (docs/accuracy.md), the coefficient of the quadratic law
_BIAS_AT_STEP_1 = -0.051
#: Expected transport change above which the engine warns
WARN_BIAS = 0.02
#: Local steps (collision times) above which the engine warns: where the quadratic law passes WARN_BIAS (0.63;
#: so step 0.5, whose uniform-gas reading is 0.52-0.54 with the density noise, does not warn)
STEP_WARN_ABOVE = math.sqrt(WARN_BIAS / -_BIAS_AT_STEP_1)


class StepSizeWarning(UserWarning):
    """The step is long in local collision times in the densest region: transport biased there by more than 2 %."""


def transport_rate_bias(step_local: float) -> float:
    """Expected relative change of a transport-limited rate (the shear mode's, docs/accuracy.md) at a step of
    ``step_local`` local collision times: ``-0.051 step_local^2`` (quadratic law, fitted at step 1)."""
    s = float(step_local)
    return _BIAS_AT_STEP_1 * s * s


def local_step(sim) -> tuple[float, float, float]:
    """``(step_local, phi, theta)`` at the densest smoothed output cell of replica ``sim`` (read-only).

    ``step_local = omega_E(n, T) dt``: ``n`` the cell's smoothed density, ``chi`` the closure's at it, ``T``
    the temperature of the cell's particles (peculiar velocities about their mean), ``dt`` the last step.
    ``theta = T / T_H``. The 0D scene steps on its own measured temperature, so it gives ``dsmc.step``.
    It gives ``nan`` before the first step, and for a cell with fewer than 2 particles."""
    dt = getattr(sim, "last_dt", None)
    if not sim.out_grid.dimension:
        return float(sim.cfg.step), float(sim.scene.material.phi), float("nan")
    if dt is None:
        return float("nan"), float("nan"), float("nan")
    n_out = sim.out_density()
    o = int(np.argmax(n_out))
    n = float(n_out[o])
    idx = sim.index
    cells = np.flatnonzero(sim.parent == o)
    parts = [idx.order[idx.start[c]:idx.start[c] + idx.count[c]] for c in cells if idx.count[c]]
    if not parts:
        return float("nan"), float("nan"), float("nan")
    p = np.concatenate(parts)
    if p.size < 2:
        return float("nan"), float("nan"), float("nan")
    v = sim.v[:, p]
    T = float(np.sum(np.var(v, axis=1, ddof=1))) / 3.0
    from granhydro.closures import SQRT_PI, phi_from_n

    phi = float(phi_from_n(n))
    chi = float(np.asarray(sim.closure.chi(np.array([phi])))[0])
    omega = 4.0 * SQRT_PI * chi * n * math.sqrt(max(T, 0.0))
    return omega * float(dt), phi, T / sim.T_H()


def step_warning(step: float, step_local: float, phi: float, theta: float, step_count: int, s: float) -> str:
    """The text of the :class:`StepSizeWarning`."""
    return (f"dsmc.step = {step:g}: the densest region (phi = {phi:.3g}, theta = {theta:.3g}) takes "
            f"{step_local:.2g} local collision times per step at step {step_count}, s = {s:.4g}; expect its "
            f"transport rates there about {100 * transport_rate_bias(step_local):+.1f} % off (docs/accuracy.md, "
            f"\"DSMC time step on the shear mode\"); lower dsmc.step to keep the densest region below "
            f"{STEP_WARN_ABOVE:.2f}")
