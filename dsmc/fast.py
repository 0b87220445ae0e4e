"""Optional compiled (numba) kernel for the homogeneous collision step.

:func:`process_compiled` takes exactly the inputs of
:func:`dsmc.collisions.process_sequential` (velocities ``v`` of shape ``(3, N)``,
the ordered :class:`dsmc.collisions.Candidates` with their pre-drawn random
numbers, ``g_max``, ``alpha``, the :class:`dsmc.collisions.Direction`) and
processes the candidates one at a time in their drawn order in a compiled loop:
acceptance (``|g|/g_max`` for kernel directions, ``Theta(-g.s)|g.s|/g_max`` for
uniform ones), the contact direction and the collision rule eq. (2) on both
partners, in place.  The floating-point operations are those of the numpy
kernels in the same order (no fastmath, no reassociation), so the velocities
are bitwise those of ``process_sequential`` and of the vectorised rounds of
:func:`dsmc.collisions.process_candidates`; ``energy_lost`` is summed candidate
by candidate (the rounds path sums per round), equal to round-off
(``tests/test_dsmc_fast.py``).

numba is optional (extra ``fast``): :func:`available` says whether it is
importable; the numpy path stays the reference.  The kernel is compiled once
(``cache=True``: later processes load it from ``__pycache__``); call
:func:`warm_up` outside timed loops.
"""
from __future__ import annotations

import math

import numpy as np

from .collisions import Candidates, Direction, RoundStats

__all__ = ["available", "numba_version", "require", "warm_up", "process_compiled"]

_numba = None
_import_error: str | None = None
_kernel = None


def _try_import() -> None:
    global _numba, _import_error
    if _numba is not None or _import_error is not None:
        return
    try:
        import numba
    except Exception as exc:  # ImportError, or a numba that does not support this numpy
        _import_error = f"{type(exc).__name__}: {exc}"
    else:
        _numba = numba


def available() -> bool:
    """Whether numba can be imported (checked once per process)."""
    _try_import()
    return _numba is not None


def numba_version() -> str | None:
    return _numba.__version__ if available() else None


def require() -> None:
    """Raise a clear error when numba is missing."""
    if not available():
        raise ValueError(f"kernel = 'numba' needs the numba package, which is not importable here ({_import_error}); "
                         "install it with pip install 'granhydro[fast]' or use kernel 'numpy' or 'auto'")


def _build():
    global _kernel
    if _kernel is not None:
        return _kernel
    require()
    njit = _numba.njit

    @njit(cache=True, nogil=True)
    def _process(v, ci, cj, cu, cw, g_max, alpha, kernel_dirs):
        """Sequential candidates; returns (accepted, energy_lost, violations, max_speed2).

        Same operations in the same order as dsmc.collisions._accept and collide.
        """
        h = 0.5 * (1.0 + alpha)
        e_coef = 0.25 * (1.0 - alpha * alpha)
        g_max2 = g_max * g_max
        accepted = 0
        violations = 0
        energy = 0.0
        vmax2 = 0.0
        for k in range(ci.shape[0]):
            a = ci[k]
            b = cj[k]
            g0 = v[0, a] - v[0, b]
            g1 = v[1, a] - v[1, b]
            g2 = v[2, a] - v[2, b]
            w0 = cw[0, k]
            w1 = cw[1, k]
            w2 = cw[2, k]
            if kernel_dirs:
                gg = g0 * g0 + g1 * g1 + g2 * g2
                if gg > g_max2:
                    violations += 1
                t = cu[k] * g_max
                if not (t * t < gg):
                    continue
                gn = math.sqrt(gg)
                inv = 1.0 / (gn if gn > 0.0 else 1.0)
                s0 = g0 * inv + w0
                s1 = g1 * inv + w1
                s2 = g2 * inv + w2
                sn = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
                inv = 1.0 / (sn if sn > 0.0 else 1.0)
                s0 *= inv
                s1 *= inv
                s2 *= inv
            else:
                gw = g0 * w0 + g1 * w1 + g2 * w2
                if abs(gw) > g_max:
                    violations += 1
                if not (cu[k] * g_max < -gw):
                    continue
                s0 = w0
                s1 = w1
                s2 = w2
            gs = g0 * s0 + g1 * s1 + g2 * s2
            f = h * gs
            d = f * s0
            na0 = v[0, a] - d
            nb0 = v[0, b] + d
            v[0, a] = na0
            v[0, b] = nb0
            d = f * s1
            na1 = v[1, a] - d
            nb1 = v[1, b] + d
            v[1, a] = na1
            v[1, b] = nb1
            d = f * s2
            na2 = v[2, a] - d
            nb2 = v[2, b] + d
            v[2, a] = na2
            v[2, b] = nb2
            sa = na0 * na0 + na1 * na1 + na2 * na2
            sb = nb0 * nb0 + nb1 * nb1 + nb2 * nb2
            if sa > vmax2:
                vmax2 = sa
            if sb > vmax2:
                vmax2 = sb
            accepted += 1
            energy += e_coef * (gs * gs)
        return accepted, energy, violations, vmax2

    _kernel = _process
    return _kernel


def process_compiled(v: np.ndarray, cand: Candidates, g_max: float, alpha: float,
                     direction: Direction = Direction.KERNEL) -> RoundStats:
    """Compiled :func:`dsmc.collisions.process_sequential`: same inputs, same result, same counters.

    ``v`` (float64, shape ``(3, N)``, C-contiguous) is updated in place.
    """
    direction = Direction(direction)
    if not (v.dtype == np.float64 and v.ndim == 2 and v.shape[0] == 3 and v.flags.c_contiguous and v.flags.writeable):
        raise ValueError(f"v must be a writeable C-contiguous float64 array of shape (3, N), got {v.dtype} {v.shape}")
    kern = _build()
    i = np.ascontiguousarray(cand.i, dtype=np.int64)
    j = np.ascontiguousarray(cand.j, dtype=np.int64)
    u = np.ascontiguousarray(cand.u, dtype=np.float64)
    w = np.ascontiguousarray(cand.w, dtype=np.float64)
    if i.size and (min(i.min(), j.min()) < 0 or max(i.max(), j.max()) >= v.shape[1]):
        raise ValueError(f"candidate indices must lie in 0 <= i, j < N = {v.shape[1]}")  # numba does not bounds-check
    acc, energy, viol, vmax2 = kern(v, i, j, u, w, float(g_max), float(alpha), direction is Direction.KERNEL)
    return RoundStats(candidates=cand.size, accepted=int(acc), energy_lost=float(energy), violations=int(viol),
                      rounds=cand.size, max_speed2=float(vmax2))


def warm_up() -> None:
    """Compile (or load from the cache) the kernel for the types the DSMC uses; cheap when already done."""
    rng = np.random.default_rng(0)
    v = rng.normal(size=(3, 8))
    cand = Candidates(np.array([0, 1], dtype=np.int64), np.array([2, 3], dtype=np.int64),
                      np.zeros(2), np.ascontiguousarray(np.eye(3)[:, :2]))
    process_compiled(v, cand, 100.0, 0.5, Direction.KERNEL)
