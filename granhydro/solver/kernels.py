"""Compiled (numba), fused explicit right-hand side of the finite-volume model (``numerics.kernel``).

The same semi-discrete equations, faces, Rhie-Chow mass flux, convection options and sources
(including the first-order cooling ``-3/2 n T zeta_U div U`` of a transport set that has one, e.g.
``enskog``) as :meth:`granhydro.solver.model.Model.rhs` (docs/numerics.md), written as loops over
cells instead of whole-array numpy expressions.  Two kernels (``solver/_kernels_nb.py``):

* the **specialised central kernels** ``central2`` / ``central3``: a 2D or 3D grid that carries every
  resolved velocity component, central convection (the cluster scenes).  One parallel region per
  evaluation: blocks of planes along the last axis (y in 2D, z in 3D), one per thread (:meth:`CompiledModel._blocks`),
  each computing its planes of dQ in its own scratch with two halo planes on each side recomputed;
  inside a block, passes over x-rows (chi and g of the Carnahan-Starling closure, primitives,
  validity, coefficients and sound speed; velocity gradients; every face flux once, from one inlined
  face function called with its axis as a literal; flux differences and sources), on x-rows padded
  with periodic ghosts and indexed with unsigned integers, which LLVM vectorises (3D: a block's scratch is a
  ring of RING planes, the step-limit terms taken per row); products with
  ``1/dx`` replace the divisions; the step-limit maxima come from the same fields;
* the **whole-step kernel** ``step2`` (:meth:`CompiledModel.ssp_step`): in 2D with the Carnahan-Starling
  closure and the default transport set without the Knudsen cap (the kernels cached on disk; a bound copy
  would compile for ~30 s in every process), every stage of an SSP step, its update and its scan in one call and one parallel region
  (each block recomputing HALO more rows per later stage); the central kernel's passes, so the stage
  loop's state bit for bit; a troubled stage or an invalid state goes back to the stage loop;
* the **generic kernel** ``rhs`` for every other case (1D, a subset of the components, upwind/muscl
  dissipation): four passes over cells with neighbour tables, numpy's operation order (bit for bit).

Both equal the numpy path to round-off: ``tests/test_solver_kernels.py`` holds them equal to 1e-12
relative after 100 SSP-RK3 steps on the 2D and 3D cluster scenes (kinetic-model and Enskog sets;
measured 1e-15) and for every option (convection, Rhie-Chow, frame, dimension, closure, alpha = 1).

The coefficient functions are bound at build time: ``numba.njit(set.arith)`` (and
``numba.njit(set.zeta_u)``) of the transport set (:mod:`granhydro.transport`; ``arith(n, T, alpha,
chi, g, transfer) -> (p, zeta, nu, eta, kappa, lam, mu)``, pure arithmetic and ``sqrt``), the same
functions ``closures.transport`` calls, so the physics is written once; so are the Carnahan-Starling
``chi`` and ``g`` (``numba.njit`` of ``closures._chi_cs`` / ``_dlnchi_cs``).  The default set's kernels
are compiled once and cached on disk (:func:`build_kernel`; another set compiles bound copies).
Other closures' ``chi`` and ``g = d ln chi / d ln n`` come from the closure (numpy, once per evaluation).

The SSP stage update is compiled with a scan of its output (sum and extrema of ``n`` and of the
internal energy): the positivity check (``PositivityLimiter.stage``) and the end-of-step validation
read it (:meth:`CompiledModel.untroubled`, :meth:`CompiledModel.validate`) instead of a numpy pass;
a stage it flags goes to the limiter's numpy test and fallback as before.

``numerics.kernel``: ``"auto"`` (default: numba if it can be imported, else numpy), ``"numba"``
(an error if numba is missing), ``"numpy"``.  The explicit schemes only: the FiPy IMEX path
(``time_scheme = "fipy_*"``) reads the numpy coefficient objects and keeps the numpy model.
Threads: numba's default (all cores; ``NUMBA_NUM_THREADS`` caps them); OpenMP waits passively
(``OMP_WAIT_POLICY=PASSIVE`` unless set): on a machine shared with other jobs, spinning threads made
the threaded kernel 10x slower than one thread.
"""
from __future__ import annotations

import math
import os

import numpy as np

from ..closures import ContactClosure, phi_from_n
from .model import Model

#: Valid values of ``numerics.kernel``.
KERNELS = ("auto", "numpy", "numba")

_numba = None
_import_error = None


def _import_numba():
    global _numba, _import_error
    if _numba is None and _import_error is None:
        # OpenMP threads that spin at barriers are 10x slower than one thread when another job holds
        # a core (measured, benchmarks/bench_hydro.py); passive waiting costs little on an idle machine
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
        try:
            import numba

            _numba = numba
        except Exception as exc:  # ImportError, or a numba that does not support this numpy
            _import_error = exc
    return _numba


def available() -> bool:
    """Whether numba can be imported (checked once per process)."""
    return _import_numba() is not None


def resolve(kernel: str) -> str:
    """``"auto"`` -> ``"numba"`` if importable else ``"numpy"``; ``"numba"`` without numba: an error."""
    if kernel not in KERNELS:
        raise ValueError(f"numerics.kernel = {kernel!r} is not known; valid: {', '.join(KERNELS)}")
    if kernel == "auto":
        return "numba" if available() else "numpy"
    if kernel == "numba" and not available():
        raise ValueError(f"numerics.kernel = 'numba' needs numba, which cannot be imported ({_import_error}); "
                         "pip install numba, or numerics.kernel = 'numpy'")
    return kernel


# ---------------------------------------------------------------------------------------------
# the compiled functions (granhydro/solver/_kernels_nb.py, imported on first use)
# ---------------------------------------------------------------------------------------------
def build_kernel(transport_set=None, knudsen=False):
    """The compiled ``(rhs, central2, central3, step2, combine_scan, validate, NW, NV, XPAD, HALO)`` bound to
    ``numba.njit(transport_set.arith)`` (and ``numba.njit(transport_set.zeta_u)`` if the set has one).

    ``None`` or the default set without the Knudsen cap: the kernels compiled once and cached on disk by numba;
    ``knudsen``: variants with the cap of ``numerics.knudsen_cap`` (compiled per process).
    """
    if _import_numba() is None:
        resolve("numba")  # raises with the reason
    from ..transport import get_transport
    from . import _kernels_nb as K

    ts = get_transport(transport_set)
    if ts is get_transport(None) and not knudsen:
        rhs = (K.rhs, K.central2, K.central3, K.step2)
    else:
        key = (ts.name, bool(knudsen))
        if key not in _BOUND:
            nb = _import_numba()
            zu = nb.njit(error_model="numpy", inline="always")(ts.zeta_u) if ts.zeta_u is not None else None
            ar = K.arith if ts is get_transport(None) else nb.njit(error_model="numpy", inline="always")(ts.arith)
            _BOUND[key] = K.rhs_for(ar, zu, knudsen=knudsen)
        rhs = _BOUND[key]
    return (*rhs, K.combine_scan, K.validate, K.NW, K.NV, K.XPAD, K.HALO)


def compile_note(kernel: str = "auto") -> str | None:
    """A line for the user when the default hydro kernels are not yet in numba's disk cache (the first run
    after an install compiles them before its first step: up to about a minute), else None;
    None also for ``kernel = "numpy"`` or without numba (:mod:`granhydro.numba_cache`)."""
    if resolve(kernel) != "numba":
        return None
    from ..numba_cache import first_compile_note
    from . import _kernels_nb as K

    return first_compile_note((K.rhs, K.central2, K.central3, K.step2, K.combine_scan), "hydro kernels")


class CompiledCheck:
    """``last_check`` of the compiled model: the step-limit maxima of the kernel (``lim``), and, on
    unpacking, the numpy ``(n, U, T, tr)`` of :class:`Model` (computed on demand, for callers of
    ``Model.last_check`` such as the equations' tests)."""

    def __init__(self, model, Q, lim):
        self.model, self.Q, self.lim = model, Q, lim

    def __iter__(self):
        m = self.model
        n, U, T = m.primitives(self.Q)
        return iter((n, U, T, m.coefficients(n, T)))


_BOUND: dict = {}
#: the whole-step kernel's smallest block (rows of y): each block recomputes HALO rows per later stage on each side
#: (measured, 2 threads: 32^2 in two blocks of 16 rows 20 % slower than in one, 64^2 in two of 32 20 % faster)
STEP_BLOCK_ROWS = 32
#: steps the stage loop takes after the whole-step kernel handed one over (a troubled stage or an invalid state):
#: a step it hands over costs a whole step more, so in a late stage where the limiter acts on most steps only one in
#: STEP_SKIP + 1 is tried twice
STEP_SKIP = 16
_CONV = {"central": 0, "upwind": 1, "muscl": 2}


class CompiledModel(Model):
    """:class:`Model` with the compiled, fused right-hand side (same fields, same results)."""

    def __post_init__(self):
        super().__post_init__()
        (self._rhs, central2, central3, step2, self._combine, self._validate, nw, nv, xpad, halo) = build_kernel(
            self.transport, knudsen=self.knudsen_length < math.inf)
        self._has_zu = getattr(self.transport, "zeta_u", None) is not None
        self._phi_max = float(min(self.closure.phi_max, getattr(self.transport, "phi_max", 1.0)))
        box = self.box
        N, d = box.ncells, box.dimension
        self._plus = np.ascontiguousarray(np.array(box.plus, dtype=np.int64).reshape(d, N)) if d else np.zeros((0, N), np.int64)
        self._minus = np.ascontiguousarray(np.array(box.minus, dtype=np.int64).reshape(d, N)) if d else np.zeros((0, N), np.int64)
        self._dx = np.array(box.dx, dtype=float)
        self._comps = np.array(self.comps, dtype=np.int64)
        nc = len(self.comps)
        self._conv = _CONV[self.convection]
        self._lim = np.zeros(5)
        self._stats = np.zeros(5)
        self._scanned = None  # the last combine output, which self._stats describe
        # the specialised kernel: a 2D/3D grid carrying every resolved velocity component, central convection
        self._central = None
        self._step = None  # the 2D whole-step kernel (:meth:`ssp_step`)
        if d in (2, 3) and tuple(self.comps) == tuple(range(d)) and self._conv == 0 and box.shape[0] >= 2:
            self._central = central2 if d == 2 else central3
            self._shape = np.array(box.shape, dtype=np.int64)
            self._nv, self._xpad, self._halo = nv, xpad, halo
            self._scratch = {}  # block count -> (block bounds, V, X, CG, F, bad): :meth:`_blocks`
            # the default closure's chi and g are computed in the kernel
            self._cs_chi = self.closure.kind is ContactClosure.CARNAHAN_STARLING
            self._chi = self._g = np.zeros(1)
            if d == 2 and self._cs_chi and step2 is not None:  # chi, g of every stage in the kernel: the whole step in one call
                self._step = step2
                self._step_scratch = {}  # (block count, stages) -> (block bounds, V, X, CG, F, SB, bad, rows): :meth:`_step_blocks`
                self._st = np.zeros((3, 7))
                self._step_nb = None  # the block count (None: numba's thread count; tests set more)
                self._step_skip = 0  # steps left to the stage loop after one the whole-step kernel handed over
        self._W = np.empty((nw, N))
        self._U = np.empty((max(nc, 1), N))
        self._CG = np.empty((max(d * nc, 1), N))
        self._F = np.empty((self.nvar, N))

    def _blocks(self):
        """The central kernel's blocks for numba's current thread count: ``(bounds, V, X, CG, F, bad)`` (3D: and
        the per-row step-limit terms ``LR``).

        The blocked axis is the last one (y in 2D, z in 3D); one block per thread, each with its own
        scratch rows (its planes and the kernel's HALO planes on each side, x-rows padded with periodic
        ghosts)."""
        nb = max(1, min(_numba.get_num_threads(), int(self._shape[-1]) // 2))
        got = self._scratch.get(nb)
        if got is None:
            d = self.box.dimension
            planes = int(self._shape[-1])
            per = int(self._shape[1]) if d == 3 else 1  # x-rows per plane
            bounds = np.array([planes * b // nb for b in range(nb + 1)], dtype=np.int64)
            rows = (int(np.max(np.diff(bounds))) + 2 * self._halo) * per
            if d == 3:  # central3 keeps RING planes per block (plane lp at slot lp mod RING)
                from ._kernels_nb import RING

                rows = RING * per
            L = int(self._shape[0]) + 2 * self._xpad
            S = rows * L  # the columns of each block
            got = (bounds, np.zeros((self._nv, nb * S)), np.zeros((2, nb * S)), np.zeros((d * d, nb * S)),
                   np.zeros((d * (d + 2), nb * S)), np.zeros(nb, np.uint8))
            if d == 3:  # the per-row step-limit terms of central3
                got = got + (np.zeros((int(self._shape[1]) * int(self._shape[2]), 5)),)
            self._scratch[nb] = got
        return got

    def _step_blocks(self, nst):
        """The whole-step kernel's blocks and scratch for numba's current thread count and ``nst`` stages:
        ``(bounds, V, X, CG, F, SB, bad, rows)``.  A block computes its rows and HALO more on each side per later
        stage, so a block has at least :data:`STEP_BLOCK_ROWS` rows (fewer blocks than threads on small grids); its
        ``nst`` stage slots in SB hold its rows and ``HALO nst`` more on each side (at most the grid)."""
        ny, nx = int(self._shape[1]), int(self._shape[0])
        nb = self._step_nb or max(1, min(_numba.get_num_threads(), ny // STEP_BLOCK_ROWS))
        got = self._step_scratch.get((nb, nst))
        if got is None:
            bounds = np.array([ny * b // nb for b in range(nb + 1)], dtype=np.int64)
            most = int(np.max(np.diff(bounds)))
            rows = min(most + 2 * self._halo * (nst - 1), ny) + 2 * self._halo
            S = rows * (nx + 2 * self._xpad)
            W = min(most + 2 * self._halo * nst, ny)  # rows of a stage slot: the first stage's input
            got = (bounds, np.zeros((self._nv, nb * S)), np.zeros((2, nb * S)), np.zeros((4, nb * S)), np.zeros((8, nb * S)),
                   np.zeros((4, nb * nst * W * nx)), np.zeros(nb, np.uint8), np.zeros((nst, ny, 7)))
            self._step_scratch[nb, nst] = got
        return got

    def ssp_step(self, Q0, dt, stages, first=None, crit=None):
        """One SSP step from Q0 in one compiled call (the 2D central kernel: every stage in one parallel region):
        ``(Q, collisions per particle)``, the same values as the stage loop of
        :meth:`granhydro.solver.simulation.Simulation._ssp_step`; or None: let that loop do the step (a stage
        input invalid, or with ``crit = (n_floor, eps)`` a stage the positivity limiter would look at:
        :meth:`untroubled`; then the next :data:`STEP_SKIP` calls return None at once).  ``first``: ``rhs(Q0)`` if
        evaluated.  The result's scan is kept for :meth:`validate`."""
        if self._step is None or len(stages) > 3:
            return None
        if self._step_skip > 0:  # trouble is rarely alone (a late-stage run limits most steps): the stage loop for a while
            self._step_skip -= 1
            return None
        nst = len(stages)
        Q0 = np.ascontiguousarray(Q0, dtype=float)
        blk, V, X, CG, F, SB, bad, rows = self._step_blocks(nst)
        # a = 0: the stage Q + dt dQ of combine (b = 1 there: the same values)
        SA = np.array([a for a, b in stages])
        SBB = np.array([b if a != 0.0 else 1.0 for a, b in stages])
        out = np.empty_like(Q0)
        st = self._st
        dQ0 = first[0] if first is not None else Q0
        if self._step(Q0, np.ascontiguousarray(dQ0, dtype=float), first is not None, self._chi, self._g, self._shape, self._dx,
                      float(self.alpha), float(self.gamma), float(self.rhie_chow), 1.0 if self.transfer else 0.0, bool(self.cooling),
                      self._phi_max, self._has_zu, True, V, X, CG, F, SB, SA, SBB, float(dt), out, bad, rows, st, blk,
                      float(self.knudsen_length)):
            self._step_skip = STEP_SKIP
            return None
        cpn = self.transport.collisions_per_nu
        cstage = 0.0
        for s, (a, b) in enumerate(stages):
            se, sn, mn = st[s, 0], st[s, 1], st[s, 2]
            if crit is not None and not (math.isfinite(se + sn) and mn > crit[0] and st[s, 4] > crit[1] * se / sn):
                self._step_skip = STEP_SKIP
                return None
            rate = first[1] if (s == 0 and first is not None) else cpn * float(st[s, 5] / st[s, 6])
            cstage = b * (cstage + dt * rate)  # the collision clock, as the stage loop
        self._stats[:] = st[nst - 1, :5]
        self._scanned = out
        return out, cstage

    def _chi_g(self, n):
        phi = phi_from_n(n)
        with np.errstate(all="ignore"):
            chi = np.ascontiguousarray(self.closure.chi(phi), dtype=float)
            g = np.ascontiguousarray(self.closure.dlnchi_dlnphi(phi), dtype=float)
        return chi, g

    def rhs(self, Q):
        """``(dQ/dt, mean collision rate per particle)`` at Q (validated), as :meth:`Model.rhs`."""
        Q = np.ascontiguousarray(Q, dtype=float)
        dQ = np.empty_like(Q)
        if self._central is not None:
            if self._cs_chi:
                chi, g = self._chi, self._g
            else:
                chi, g = self._chi_g(Q[0])
            blk, V, X, CG, F, bad, *LR = self._blocks()
            flag = self._central(Q, chi, g, self._shape, self._dx, float(self.alpha), float(self.gamma), float(self.rhie_chow),
                                 1.0 if self.transfer else 0.0, bool(self.cooling), self._phi_max, self._has_zu, self._cs_chi,
                                 V, X, CG, F, dQ, bad, self._lim, blk, float(self.knudsen_length), *LR)
        else:
            chi, g = self._chi_g(Q[0])
            flag = self._rhs(Q, chi, g, self._plus, self._minus, self._dx, self._comps, float(self.alpha), float(self.gamma),
                             float(self.rhie_chow), 1.0 if self.transfer else 0.0, bool(self.cooling), self._conv,
                             self._phi_max, self._has_zu, self._W, self._U, self._CG, self._F, dQ, self._lim,
                             float(self.knudsen_length))
        if flag:
            Model.check(self, Q)  # raises the StateError with field, cell and value
            raise FloatingPointError("compiled kernel flagged an invalid state that Model.check accepts")  # pragma: no cover
        lim = self._lim.copy()
        rate = self.transport.collisions_per_nu * float(lim[0] / lim[1])
        self.last_check = CompiledCheck(self, Q, lim)
        return dQ, rate

    def validate(self, Q) -> None:
        """Raise :class:`StateError` if Q is invalid (compiled test; the message from :meth:`Model.check`).

        The last stage computed by :meth:`combine` is judged from its scan, without another pass."""
        if Q is self._scanned:
            se, sn, mn, mx, me = self._stats
            if math.isfinite(se + sn) and mn > 0.0 and me > 0.0 and (math.pi / 6.0) * mx <= self._phi_max:
                return
        if self._validate(np.ascontiguousarray(Q, dtype=float), len(self.comps), self._phi_max):
            Model.check(self, Q)

    def combine(self, Q0, Q, dQ, a, b, dt):
        """One SSP stage ``a Q0 + b (Q + dt dQ)`` (compiled), with the scan that :meth:`untroubled` and
        :meth:`validate` read."""
        out = self._combine(Q0, Q, dQ, float(a), float(b), float(dt), np.empty_like(Q), self._stats)
        self._scanned = out
        return out

    def untroubled(self, Qs, n_floor: float, eps: float) -> bool:
        """True if no cell of the stage ``Qs`` (the last :meth:`combine` output) is troubled in the sense of
        :meth:`granhydro.solver.positivity.PositivityLimiter.troubled` (every value finite, ``n > n_floor``,
        ``T > eps T_mean``), from the stage's scan; False: let the limiter look (also for another array)."""
        if Qs is not self._scanned:
            return False
        se, sn, mn, mx, me = self._stats
        return math.isfinite(se + sn) and mn > n_floor and me > eps * se / sn

    def dt_limits(self, Q, cfl, fourier, collision_dt, cached=None) -> dict:
        if not isinstance(cached, CompiledCheck):
            self.rhs(Q)
            cached = self.last_check
        lim = cached.lim
        out = {"collision": collision_dt / float(lim[2])}
        if self.box.dimension:
            out["cfl"] = cfl / float(lim[3])
            inv = sum(1.0 / h**2 for h in self.box.dx)
            out["diffusion"] = fourier / (2.0 * float(lim[4]) * inv)
        return out
