"""Collision-cell size: the default (cells <= l/4) and the expected bias of a coarser setting.

The transport coefficients the DSMC reproduces grow with the collision-cell size ``dx``
(measured on the dilute shear mode against the cell-converged run, docs/accuracy.md: viscosity
-0.4 +- 1.8 / +2.5 +- 1.7 / +13.8 +- 1.8 / +40.7 +- 2.0 % at ``dx / l`` = 0.25 / 0.49 / 0.98 / 1.96, ``l = v0 / nu_H`` the mean free path of the kinetic-model
nu, the unit that table was measured in, whatever the scene's transport set).  The
default ``dsmc.subcells = 0`` (auto) subdivides each output cell into the fewest collision
cells per axis that keep ``dx <= l/4``: at the mean density when a replica is built
(:func:`resolve_subcells`), then at the densest smoothed output cell every
:data:`REGRID_EVERY` steps (:func:`local_subcells`, called by the engine:
``SceneDSMC._follow_density``), so the cells stay ``<= l_local/4`` wherever the density goes,
within the particle floor (``DSMC_MIN_PER_CELL`` particles per collision cell on average).  A
coarser setting, explicit or forced by the floor, gets a :class:`CellSizeWarning` with the
expected bias.  The diagnostics column ``cell_over_l`` reports ``dx / l`` at the densest smoothed
collision cell, ``subcells`` the current subdivision.
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from granhydro.closures import n_from_phi
from granhydro.hcs import mean_free_path_l
from granhydro.scene import DSMC_MIN_PER_CELL, Scene

__all__ = ["TARGET_CELL_OVER_L", "REGRID_EVERY", "CellSizeWarning", "viscosity_bias", "viscosity_bias_se", "resolve_subcells",
           "subcells_for_density", "local_subcells", "cell_over_l"]

#: Largest collision cell, in mean free paths, the default keeps (no resolved viscosity bias there: -0.4 +- 1.8 %).
TARGET_CELL_OVER_L = 0.25
#: Measured viscosity bias (fraction) against dx / l (docs/accuracy.md, "Dilute shear mode": the decay rate of the
#: dilute elastic shear mode, 96 replicas x 2e4 particles per cell size, against the run at dx = 0.123 l; one
#: standard error 0.017-0.020). The l/4 point, unresolved (-0.004 +- 0.018), is taken as 0.
_BIAS_DX = np.array([0.0, 0.25, 0.49, 0.98, 1.96])
_BIAS = np.array([0.0, 0.0, 0.025, 0.138, 0.407])
#: One standard error of each measured point of :data:`_BIAS` (the warning quotes it)
_BIAS_SE = np.array([0.0, 0.018, 0.017, 0.018, 0.020])


#: Steps between two re-evaluations of the automatic collision cells from the local density (a mean free
#: time at the default step 0.1: the smoothed density chi and the cells see changes on that scale).
REGRID_EVERY = 10


class CellSizeWarning(UserWarning):
    """Collision cells coarser than l/4: the transport coefficients are biased upwards."""


def viscosity_bias_se(cell_over_l: float) -> float:
    """One standard error of :func:`viscosity_bias` (interpolated between the measured points, the last one's
    beyond them)."""
    return float(np.interp(float(cell_over_l), _BIAS_DX, _BIAS_SE))


def viscosity_bias(cell_over_l: float) -> float:
    """Expected relative viscosity bias at collision cells of ``cell_over_l`` mean free paths
    (interpolated in the measured table; linear beyond its last point)."""
    r = float(cell_over_l)
    if r <= _BIAS_DX[-1]:
        return float(np.interp(r, _BIAS_DX, _BIAS))
    slope = (_BIAS[-1] - _BIAS[-2]) / (_BIAS_DX[-1] - _BIAS_DX[-2])
    return float(_BIAS[-1] + slope * (r - _BIAS_DX[-1]))


def _dx_out(scene: Scene) -> float:
    return max(L / n for L, n in zip(scene.box_sigma(), scene.domain.shape()))


def resolve_subcells(scene: Scene, warn: bool = True) -> int:
    """Collision cells per output cell per axis for ``scene`` at the start (``dsmc.subcells``, 0 = auto: at
    the mean density; the engine then follows the local density); warns (:class:`CellSizeWarning`) when the
    cells are coarser than ``l/4`` at the mean density."""
    cfg = scene.dsmc
    d = scene.domain.dimension
    if d == 0:
        return 1
    m = scene.material
    n_mean = float(n_from_phi(m.phi))
    l_mean = mean_free_path_l(n_mean, m.closure_obj)
    dx = _dx_out(scene)
    want = subcells_for_density(scene, n_mean)
    if cfg.subcells:
        sub = int(cfg.subcells)
        why = "dsmc.subcells = %d" % sub
    else:
        sub = min(want, _floor(scene), 64)
        why = (f"dsmc.subcells = 0 (auto) is capped at {sub} by dsmc.particles = {cfg.particles} "
               f"({DSMC_MIN_PER_CELL} per collision cell at least; l/4 needs {want})")
    r = dx / sub / l_mean
    if warn and r > TARGET_CELL_OVER_L * (1 + 1e-9):
        warnings.warn(
            f"{why}: collision cells of {r:.3g} l (l = {l_mean:.3g} sigma at the mean density) are coarser than "
            f"l/4; expect the viscosity about {100 * viscosity_bias(r):+.0f} % (+-{100 * viscosity_bias_se(r):.0f} %) too "
            f"large (docs/accuracy.md); "
            f"use dsmc.subcells = 0 (auto) with enough particles, or dsmc.subcells >= {want}",
            CellSizeWarning, stacklevel=3)
    return sub


def _floor(scene: Scene) -> int:
    """The most collision cells per output cell per axis the particles allow (``DSMC_MIN_PER_CELL`` each on average)."""
    d = scene.domain.dimension
    ncells = math.prod(scene.domain.shape())
    return max(1, int((scene.dsmc.particles / (DSMC_MIN_PER_CELL * ncells)) ** (1.0 / d)))


def capped_density(n: float, closure) -> float:
    """``n`` capped at the closure's range (``phi_max``). chi sees box means of the cell densities
    (``dsmc.chi_width``), so a single cell, or an output cell narrower than the box, may pass ``phi_max`` while the
    run stays valid. The cell-size and step heuristics then take the range's edge instead of raising."""
    top = float(getattr(closure, "phi_max", float("nan")))
    return min(float(n), float(n_from_phi(top))) if math.isfinite(top) else float(n)


def subcells_for_density(scene: Scene, n: float, dx_out: float | None = None) -> int:
    """The fewest collision cells per output cell per axis that keep ``dx <= l/4`` at density ``n``
    (``l = v0 / nu`` there: shorter in denser regions), uncapped.  ``dx_out``: the scene's largest output-cell
    side (sigma) when the caller has it (computing it solves for the scene's box: about 20 ms)."""
    l_n = mean_free_path_l(capped_density(n, scene.material.closure_obj), scene.material.closure_obj)
    dx = _dx_out(scene) if dx_out is None else float(dx_out)
    return max(1, math.ceil(dx / (TARGET_CELL_OVER_L * l_n) - 1e-9))


def local_subcells(scene: Scene, n_max: float, current: int, dx_out: float | None = None) -> tuple[int, int]:
    """The automatic subdivision for a largest smoothed output-cell density ``n_max`` now:
    ``(subcells, wanted)``, ``subcells = min(wanted, particle floor, 64)``.

    ``wanted`` keeps the cells ``<= l/4`` at ``n_max`` (so everywhere: ``l`` only grows where the
    density is lower).  Coarsening has hysteresis: a finer ``current`` is kept until it is finer than
    needed at ``1.2 n_max`` (the noise of ``n_max`` must not flip the grid back and forth).  ``dx_out``: as
    :func:`subcells_for_density` (the engine passes its output grid's)."""
    want = subcells_for_density(scene, n_max, dx_out)
    if want < current and subcells_for_density(scene, 1.2 * n_max, dx_out) >= current:
        want = current
    return min(want, _floor(scene), 64), want


def cell_over_l(sim) -> float:
    """``dx / l`` of a running replica at its densest smoothed collision cell (``l`` there: the local
    mean free path ``v0 / nu`` at ``n_bar``, capped at the closure's range, :func:`capped_density`; shorter than
    at the mean density); nan in 0D."""
    g = sim.coll_grid
    if not g.dimension:
        return float("nan")
    n = float(np.max(sim.density.n_bar))
    if not n > 0:
        return float("nan")
    return max(g.dx) / mean_free_path_l(capped_density(n, sim.closure), sim.closure)
