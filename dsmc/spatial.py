"""Inhomogeneous DSMC kernels: cells on a periodic box, candidate partners, recorded collisions.

Code units ``m = sigma = k_B = 1``; positions ``x`` have shape ``(d, N)`` (only the resolved
axes of the scene: a 1D/2D run is a 3D gas uniform in the other directions), velocities
``v`` shape ``(3, N)`` as in :mod:`dsmc.collisions`.

Candidate pairs (one step of length ``dt``), majorant form of section 4 with the pairwise update:

* **enskog** (dense, eq. 34): a Poisson number of candidates of total rate
  ``N * 2 pi (chi n)_max g_max`` (half the paper's per-particle rate ``4 pi sigma^2 ...`` because
  each accepted candidate updates both particles); each draws a particle ``i`` uniformly, a
  direction ``w`` uniform on the sphere and a partner ``j`` uniformly from the collision cell of
  the contact point ``x_i - sigma w`` (``w`` points from ``j`` to ``i``).  It is kept with
  probability ``chi(n_bar at the contact midpoint x_i - sigma w / 2) n_cell(j) / (chi n)_max``
  (positions do not change during the collision stage, so this factor is drawn up front) and
  ``j == i`` is refused, which makes the effective partner density ``(count - 1) / V_cell``.
  The survivors are processed in their order with acceptance ``Theta(-g.w) |g.w| / g_max``
  (:func:`process_recorded`), i.e. exactly eq. (34) with ``omega / (chi n)_max g_max dt``.
* **ntc** (dilute, Bird): the partner is drawn from ``i``'s own collision cell, rate
  ``N (pi/2) (chi n)_max g_max``, acceptance ``|g| / g_max`` and the contact direction from
  ``p(s) ~ g^.s`` (:func:`dsmc.collisions.kernel_directions`).  No collisional transfer.

``chi`` is evaluated at ``n_bar``, the cell density relaxed in time (:class:`CellDensity`), not
at the instantaneous count: a convex ``chi`` of a noisy count is biased by
``chi''/2 var(n)`` (4 % at phi = 0.3 with 20 particles per cell).

Processing reuses the homogeneous kernels (:func:`dsmc.collisions.first_for_both` rounds and
:func:`dsmc.collisions.collide`): candidates are handled in order, each seeing the velocities
the sequential process would give it, and the accepted pairs are returned for the
collisional-transfer sums (:class:`Collisions`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .collisions import Candidates, Collisions, Direction, RoundStats, process_candidates, uniform_directions

__all__ = ["CellGrid", "CellIndex", "CellDensity", "Collisions", "enskog_candidates", "ntc_candidates",
           "process_recorded", "stream"]


@dataclass(frozen=True)
class CellGrid:
    """A uniform grid of ``shape`` cells over a periodic box of sides ``lengths`` (sigma).

    Flat cell ids are x fastest (as FiPy and :class:`granhydro.solver.mesh.PeriodicBox`).
    ``shape == ()``: one cell (homogeneous scene).
    """

    shape: tuple[int, ...]
    lengths: tuple[float, ...]

    @property
    def dimension(self) -> int:
        return len(self.shape)

    @property
    def ncells(self) -> int:
        return int(np.prod(self.shape)) if self.shape else 1

    @property
    def dx(self) -> tuple[float, ...]:
        return tuple(L / n for L, n in zip(self.lengths, self.shape))

    def cell_of(self, x: np.ndarray) -> np.ndarray:
        """Flat cell id of points ``x`` (shape ``(d, m)``), positions wrapped periodically."""
        if not self.shape:
            return np.zeros(x.shape[1] if x.ndim == 2 else 0, dtype=np.int64)
        flat = None
        stride = 1
        for a, (L, n) in enumerate(zip(self.lengths, self.shape)):
            ia = np.floor(x[a] * (n / L)).astype(np.int64) % n
            flat = ia if flat is None else flat + stride * ia
            stride *= n
        return flat

    def refine(self, factor: int) -> "CellGrid":
        return CellGrid(tuple(n * int(factor) for n in self.shape), self.lengths)

    def parent(self, fine: "CellGrid") -> np.ndarray:
        """For each cell of the finer grid ``fine`` (an integer refinement), the id of the cell of ``self`` holding it."""
        if not self.shape:
            return np.zeros(fine.ncells, dtype=np.int64)
        ids = np.arange(fine.ncells)
        out = np.zeros(fine.ncells, dtype=np.int64)
        s_f, s_c = 1, 1
        for nf, nc in zip(fine.shape, self.shape):
            i = (ids // s_f) % nf
            out += s_c * (i // (nf // nc))
            s_f *= nf
            s_c *= nc
        return out


@dataclass
class CellIndex:
    """Particles sorted by cell: ``order`` (particle ids by cell), ``start``, ``count`` per cell, ``cell`` per particle."""

    cell: np.ndarray
    order: np.ndarray
    start: np.ndarray
    count: np.ndarray

    @classmethod
    def build(cls, grid: CellGrid, x: np.ndarray | None, n_particles: int) -> "CellIndex":
        if x is None or not grid.shape:
            cell = np.zeros(n_particles, dtype=np.int64)
        else:
            cell = grid.cell_of(x)
        order = np.argsort(cell, kind="stable")
        count = np.bincount(cell, minlength=grid.ncells)
        start = np.cumsum(count) - count
        return cls(cell, order, start, count)

    def pick(self, cells: np.ndarray, u: np.ndarray) -> np.ndarray:
        """A uniformly chosen particle of each of ``cells`` (counts must be > 0) from uniforms ``u``."""
        c = self.count[cells]
        k = np.minimum((u * c).astype(np.int64), c - 1)
        return self.order[self.start[cells] + k]


class SortedCellIndex:
    """The :class:`CellIndex` of particles stored in cell order (the compiled dilute step, which sorts the
    particle arrays themselves): ``order`` is the identity, ``start``/``count`` per cell, and ``cell`` per
    particle is made on first use (``np.repeat``: only the steps that sample pay for it)."""

    def __init__(self, start: np.ndarray, count: np.ndarray, order: np.ndarray):
        self.start, self.count, self.order = start, count, order
        self._cell = None

    @property
    def cell(self) -> np.ndarray:
        if self._cell is None:
            self._cell = np.repeat(np.arange(self.count.size, dtype=np.int64), self.count)
        return self._cell

    pick = CellIndex.pick


def box_halfwidths(width: float, dx) -> tuple[int, ...]:
    """Cells on each side of a cell in the box of ``width`` (sigma) per axis: ``h = round(width / (2 dx))``, the
    cells whose centres lie within about ``width / 2`` (``width = 0``: the cell alone).  The box of ``2 h + 1``
    cells spans ``width + dx`` to within ``dx``: 5 cells (1.28 sigma) at ``dx = 0.256``, 3 cells (up to 3 sigma)
    for ``width / 3 < dx <= width``, the cell alone above."""
    return tuple(int(math.floor(float(width) / (2.0 * float(h)) + 0.5)) if width > 0 else 0 for h in dx)


def box_mean(values: np.ndarray, shape, h, periodic) -> np.ndarray:
    """The mean of ``values`` (flat, axis 0 fastest) over the box of ``2 h[a] + 1`` cells about each cell, axis by
    axis (separable): wrapped on a periodic axis; on the others (walls) the box stays symmetric and shrinks near
    the ends, ``min(h, i, n - 1 - i)`` cells a side at cell ``i`` (a one-sided box would bias chi at first order in
    the density gradient there).  The reference of :func:`dsmc.kernels.box_mean` (the same floats: the same sums
    in the same order)."""
    arr = np.asarray(values, dtype=float).reshape(tuple(shape), order="F")
    for a, (ha, per) in enumerate(zip(h, periodic)):
        n = arr.shape[a]
        if ha <= 0 or n == 1:
            continue
        acc = np.zeros_like(arr)
        idx = np.arange(n)
        reach = np.full(n, ha) if per else np.minimum(ha, np.minimum(idx, n - 1 - idx))
        for j in range(-ha, ha + 1):
            src = (idx + j) % n if per else np.clip(idx + j, 0, n - 1)
            ok = np.abs(j) <= reach
            take = np.take(arr, src, axis=a)
            mask = ok.reshape([-1 if b == a else 1 for b in range(arr.ndim)])
            acc = acc + np.where(mask, take, 0.0)
        arr = acc / (2 * reach + 1).astype(float).reshape([-1 if b == a else 1 for b in range(arr.ndim)])
    return np.ascontiguousarray(arr.reshape(-1, order="F"))


class CellDensity:
    """The smoothed collision-cell density ``n_bar`` that ``chi`` is evaluated at.

    After each streaming stage ``n_bar += eps (n_cell - n_bar)`` with ``eps = 1 - exp(-step /
    chi_relax)`` (``step`` the time step and ``chi_relax`` the relaxation time, both in mean free
    times; ``chi_relax = 0``: the instantaneous count).  Starts from the initial density field.
    """

    def __init__(self, n0: np.ndarray, step: float, chi_relax: float):
        self.n_bar = np.array(n0, dtype=float)
        self.eps = 1.0 if chi_relax <= 0 else -math.expm1(-step / chi_relax)

    def update(self, n_cell: np.ndarray) -> np.ndarray:
        self.n_bar += self.eps * (n_cell - self.n_bar)
        return self.n_bar

    def relaxed(self, n_cell: np.ndarray) -> np.ndarray:
        """What :meth:`update` would give (the same floats), without changing ``n_bar``."""
        return self.n_bar + self.eps * (n_cell - self.n_bar)


def enskog_candidates(rng, x, index: CellIndex, grid: CellGrid, chi_of_cell: np.ndarray, n_per_particle: float,
                      chin_max: float, m: int):
    """``m`` i.i.d. Enskog candidates thinned by the position factor; returns ``(i, j, u, w, kept_fraction)``.

    ``chi_of_cell``: ``chi(n_bar)`` per collision cell; ``n_per_particle``: density one particle
    adds to a collision cell (sigma^-3); ``chin_max >= max chi * max n_cell``.
    """
    N = index.cell.size
    i = rng.integers(N, size=m)
    w = uniform_directions(rng, m)
    u_pos = rng.random(m)
    u_pick = rng.random(m)
    u = rng.random(m)
    if x is None or not grid.shape:
        cp = np.zeros(m, dtype=np.int64)
        cm = cp
    else:
        d = grid.dimension
        xi = x[:, i]
        cp = grid.cell_of(xi - w[:d])  # contact point, sigma = 1
        cm = grid.cell_of(xi - 0.5 * w[:d])  # contact midpoint
    ncount = index.count[cp]
    keep = u_pos * chin_max < chi_of_cell[cm] * (ncount * n_per_particle)
    keep &= ncount > 0
    i, w, u, cp, u_pick = i[keep], w[:, keep], u[keep], cp[keep], u_pick[keep]
    j = index.pick(cp, u_pick)
    ok = j != i
    return i[ok], j[ok], u[ok], w[:, ok], float(np.count_nonzero(ok)) / max(m, 1)


def ntc_candidates(rng, index: CellIndex, chi_of_cell: np.ndarray, n_per_particle: float, chin_max: float, m: int):
    """``m`` i.i.d. within-cell (NTC) candidates thinned by ``chi n_cell / (chi n)_max``: ``(i, j, u, w, kept)``."""
    N = index.cell.size
    i = rng.integers(N, size=m)
    w = uniform_directions(rng, m)
    u_pos = rng.random(m)
    u_pick = rng.random(m)
    u = rng.random(m)
    c = index.cell[i]
    ncount = index.count[c]
    keep = u_pos * chin_max < chi_of_cell[c] * (ncount * n_per_particle)
    i, w, u, c, u_pick = i[keep], w[:, keep], u[keep], c[keep], u_pick[keep]
    j = index.pick(c, u_pick)
    ok = j != i
    return i[ok], j[ok], u[ok], w[:, ok], float(np.count_nonzero(ok)) / max(m, 1)


def process_recorded(v: np.ndarray, i, j, u, w, g_max: float, alpha: float, scratch: np.ndarray,
                     kernel: bool) -> tuple[RoundStats, Collisions]:
    """Process ordered candidates ``(i, j, u, w)`` as the sequential DSMC would, recording the collisions:
    :func:`dsmc.collisions.process_candidates` with ``record=True`` (kernel directions for ntc,
    ``kernel=True``; uniform ``s = w`` with ``Theta(-g.s)`` for enskog)."""
    return process_candidates(v, Candidates(i, j, u, w), g_max, alpha, scratch,
                              Direction.KERNEL if kernel else Direction.UNIFORM, record=True)


def stream(x: np.ndarray, v: np.ndarray, dt: float, lengths: tuple[float, ...]) -> None:
    """Free streaming ``x += v dt`` on the resolved axes with periodic wrap (in place)."""
    for a, L in enumerate(lengths):
        xa = x[a]
        xa += v[a] * dt
        np.mod(xa, L, out=xa)
