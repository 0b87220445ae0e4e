"""The DSMC time step in *local* collision times, and the expected transport bias of a long one.

``dsmc.step`` fixes the step in Enskog collisions per particle at the scene's mean density and ``T_H``
(docs/dsmc_scenes.md). Where the gas clusters, the local Enskog collision frequency
``omega_E = 4 sqrt(pi) chi n sigma^2 sqrt(T/m)`` (docs/theory.md) is higher, so the same step is longer
there in local collision times: about ``n chi sqrt(T)`` over its mean-density value. At phi = 0.4 in a
phi = 0.1 gas that is 4 x 2.84 x sqrt(theta).

The step error of DSMC transport was measured on the seeded shear mode (docs/accuracy.md, "DSMC time
step on the shear mode"). Up to step 0.5, no bias is resolved (+-1.5 %). At step 1 the shear rate is
5.1 % low (3.9 standard errors). The known time-step error of DSMC transport is quadratic in the step,
so this module's estimate is ``-5.1 % x step_local^2``: -1.3 % at 0.5, which is consistent with the
unresolved -1.2 +- 1.7 % measured there.

:func:`local_step` is the diagnostics column ``step_local``: the step in local collision times at the
densest block of output cells (the cell alone from 500 particles per output cell, else the smallest odd block
holding 500), with the temperature of that block's particles. It is a largest value over the cells, so in a
uniform gas it reads above ``dsmc.step`` by the noise: 1.1-1.2x (tests bound it). The engine warns once per
replica (:class:`StepSizeWarning`) when it passes :data:`STEP_WARN_ABOVE` (0.63, where the expected change
reaches 2 %).
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["STEP_WARN_ABOVE", "WARN_BIAS", "MIN_PARTICLES", "block_halfwidth", "StepSizeWarning", "transport_rate_bias",
           "local_step", "step_warning"]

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


#: Particles the estimate averages over at least: a block of output cells about the densest (its density noise)
MIN_PARTICLES = 500


def block_halfwidth(sim) -> int:
    """Output cells on each side of the block :func:`local_step` averages over: the smallest odd block side ``b``
    with ``MIN_PARTICLES`` particles on average (``b = 1``, the cell alone, from 500 particles per output cell)."""
    d = sim.out_grid.dimension
    per_cell = sim.N / sim.out_grid.ncells
    b = 1
    while per_cell * b**d < MIN_PARTICLES and b < max(sim.out_grid.shape):
        b += 2
    return (b - 1) // 2


def local_step(sim) -> tuple[float, float, float]:
    """``(step_local, phi, theta)`` at the densest block of output cells of replica ``sim`` (read-only).

    ``step_local = omega_E(n, T) dt``: ``n`` the block's mean smoothed density, ``chi`` the closure's at it (capped at
    its range), ``T`` the temperature of the block's particles (peculiar velocities about their mean), ``dt`` the
    last step, ``theta = T / T_H``. The block is the output cell alone from 500 particles per output cell, else the
    smallest odd square (cube) of cells about it holding 500 on average (:func:`block_halfwidth`): a largest value
    over the cells reads high by their noise, and that keeps it small. The 0D scene steps on its own measured
    temperature, so it gives ``dsmc.step``. ``nan`` before the first step."""
    dt = getattr(sim, "last_dt", None)
    if not sim.out_grid.dimension:
        return float(sim.cfg.step), float(sim.scene.material.phi), float("nan")
    if dt is None:
        return float("nan"), float("nan"), float("nan")
    from granhydro.closures import SQRT_PI, phi_from_n

    from .cellsize import capped_density
    from .spatial import box_mean

    g = sim.out_grid
    shape = tuple(int(n) for n in g.shape)
    periodic = sim.periodic_axes
    h = block_halfwidth(sim)
    hs = tuple(min(h, (n - 1) // 2) for n in shape)
    n_out = sim.out_density()
    n_blk = box_mean(n_out, shape, hs, periodic) if any(hs) else n_out
    o = int(np.argmax(n_blk))
    centre = np.unravel_index(o, shape, order="F")
    axes = []
    for c, n, ha, per in zip(centre, shape, hs, periodic):
        js = np.arange(c - ha, c + ha + 1)
        axes.append(js % n if per else js[(js >= 0) & (js < n)])
    block = np.ravel_multi_index(np.ix_(*axes), shape, order="F").ravel()
    idx = sim.index
    cells = np.flatnonzero(np.isin(sim.parent, block) & (idx.count > 0))
    if cells.size == 0:
        return float("nan"), float("nan"), float("nan")
    p = np.concatenate([idx.order[idx.start[c]:idx.start[c] + idx.count[c]] for c in cells])
    if p.size < 2:
        return float("nan"), float("nan"), float("nan")
    v = sim.v[:, p]
    T = float(np.sum(np.var(v, axis=1, ddof=1))) / 3.0
    n = capped_density(float(n_blk[o]), sim.closure)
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
