"""The balance equations (27)-(29) with the kinetic-model fluxes (38)-(46), finite volumes.

Conservative variables per cell: ``n``, momentum ``m = n U`` (only the carried components) and
total energy ``E = 3/2 n T + 1/2 n U^2`` (``m = 1``).  The semi-discrete system is

    dn/dt + div(F_n) = 0
    dm_j/dt + div(F_n U_j + p e_j - tau_.j) = gamma m_j
    dE/dt + div(F_n E/n + p U - tau.U + q) = -3/2 n zeta T - 3/2 n T zeta_U div U + 2 gamma E

with ``tau = eta (grad U + grad U^T - 2/3 div U) + kappa div U``, ``q = -lam grad T - mu grad n``.
``gamma = zeta(<n>, T_ref)/2`` in the scaled (HCS) frame, 0 in physical variables: with it the
fields are the scaled ``theta T_ref`` and ``u v0_ref`` of docs/theory.md (section 2) and the HCS is steady.
The coefficients are those of the transport set ``transport`` (default kinetic_model, whose
``zeta_U`` is 0; for a set with one, ``div U`` is the cell-centred central divergence).

Faces: central averages; normal derivatives compact ``(q+ - q)/dx``; tangential derivatives the
average of the two cells' central gradients.  The mass flux carries a Rhie-Chow style
correction ``-beta (dx/c) [(p+ - p)/dx - avg(grad p)]`` that is ``O(dx^3)`` for smooth fields
and damps the collocated-grid checkerboard; momentum and energy are convected with the
corrected mass flux, so every flux still telescopes (mass, momentum and, at alpha = 1, energy
are conserved to round-off).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .. import equations as eq
from ..closures import Closure, phi_from_n, transport
from ..transport import TransportSet, get_transport
from .convection import face_dissipation
from .knudsen import knudsen_cap
from .mesh import PeriodicBox

AXES = ("x", "y", "z")


class StateError(FloatingPointError):
    """An unphysical state (NaN, n <= 0, T <= 0, phi beyond the closure): stop the run."""

    def __init__(self, message: str, field: str, index, value: float):
        super().__init__(message)
        self.field, self.index, self.value = field, index, value


@dataclass
class Model:
    box: PeriodicBox
    comps: tuple[int, ...]  # carried velocity components (axis indices)
    alpha: float
    closure: Closure
    gamma: float  # frame rate zeta_ref/2 (scaled variables) or 0
    rhie_chow: float = 0.25
    convection: str = "central"  # numerics.convection (granhydro.solver.convection)
    transport: TransportSet | str | None = None  # material.transport (granhydro.transport); None: kinetic_model
    knudsen_length: float = math.inf  # numerics.knudsen_cap * dx_min (sigma; inf: off): granhydro.solver.knudsen

    def __post_init__(self):
        self.transport = get_transport(self.transport)
        self.cooling = self.alpha < 1.0
        self.transfer = self.closure.collisional_transfer
        self.nvar = 2 + len(self.comps)
        self.last_check = None

    # --- primitive variables ------------------------------------------------------------
    def primitives(self, Q):
        n = Q[0]
        m = Q[1 : 1 + len(self.comps)]
        U = m / n
        kin = 0.5 * np.sum(U * U, axis=0)
        T = (2.0 / 3.0) * (Q[-1] / n - kin)
        return n, U, T

    def check(self, Q):
        """Raise :class:`StateError` naming the field, the cell and the value of the first bad cell."""
        n, U, T = self.primitives(Q)
        phi = phi_from_n(n)
        phi_max = min(self.closure.phi_max, self.transport.phi_max)
        tests = (
            ("n", n, ~np.isfinite(n) | (n <= 0.0), "0 < n"),
            ("T", T, ~np.isfinite(T) | (T <= 0.0), "0 < T"),
            ("U", U, ~np.isfinite(U), "finite"),
            ("phi", phi, phi > phi_max, f"phi <= {phi_max} ({self.closure.name}, {self.transport.name})"),
        )
        for name, val, bad, rng in tests:
            if np.any(bad):
                flat = int(np.argmax(bad.reshape(-1)))
                cell = flat % self.box.ncells
                v = float(val.reshape(-1)[flat])
                where = self.box.centers[:, cell] if self.box.dimension else np.zeros(0)
                at = "(" + ", ".join(f"{AXES[i]}={x:.4g}" for i, x in enumerate(where)) + ")"
                raise StateError(f"{name} = {v!r} in cell {cell} at {at} sigma is outside the valid range {rng}", name, cell, v)
        return n, U, T

    # --- right-hand side ----------------------------------------------------------------
    def rhs(self, Q):
        """``(dQ/dt, mean collision rate per particle)`` at state Q (validated first)."""
        n, U, T = self.check(Q)
        tr = self.coefficients(n, T)
        nc = len(self.comps)
        dQ = np.zeros_like(Q)
        box = self.box
        d = box.dimension
        if d:
            e_n = Q[-1] / n
            cg = eq.cell_gradients(box, U)
            beta = self.rhie_chow
            upwinded = self.convection != "central"
            if beta > 0.0 or upwinded:
                c = self.sound_speed(n, T, tr)
            for a in range(d):
                f = eq.Faces(box, a)
                # every physical face flux: granhydro.equations.axis_fluxes (the linear theory evaluates the same)
                Fn, Fm, FE, ia = eq.axis_fluxes(f, box, self.comps, n, U, T, e_n, tr, cg, self.transfer, self.cooling,
                                                beta, c if beta > 0.0 else None)
                # added numerical dissipation (numerics.convection), only along axes that convect
                D = face_dissipation(Q, c + np.abs(U[ia]), f.P, f.M, self.convection) if (upwinded and ia is not None) else None
                if Fn is not None:
                    dQ[0] -= f.div(Fn if D is None else Fn + D[0])
                for jj in range(nc):
                    F = Fm[jj] if D is None else Fm[jj] + D[1 + jj]
                    dQ[1 + jj] -= f.div(F)
                if D is not None:
                    FE = FE + D[-1]
                dQ[-1] -= f.div(FE)
        if self.cooling:
            dQ[-1] -= eq.cooling_sink(n, T, tr.zeta)
            if self.transport.zeta_u is not None and d:
                dQ[-1] -= eq.zeta_u_sink(n, T, self.zeta_u(n, T), self.divergence(U))
        if self.gamma:
            dQ[1 : 1 + nc] += self.gamma * Q[1 : 1 + nc]
            dQ[-1] += 2.0 * self.gamma * Q[-1]
        rate = self.transport.collisions_per_nu * float(np.sum(n * tr.nu) / np.sum(n))
        self.last_check = (n, U, T, tr)
        return dQ, rate

    def coefficients(self, n, T):
        """The transport coefficients at (n, T), capped at free streaming (:func:`granhydro.solver.knudsen.knudsen_cap`) if on."""
        tr = transport(n, T, self.alpha, self.closure, self.transport)
        if self.knudsen_length < math.inf:
            eta, kappa, lam, mu = knudsen_cap(n, T, tr.eta, tr.kappa, tr.lam, tr.mu, self.knudsen_length)
            tr = replace(tr, eta=eta, kappa=kappa, lam=lam, mu=mu)
        return tr

    def zeta_u(self, n, T):
        """The set's first-order cooling coefficient ``zeta_U`` at (n, T) (cells; 0 if the set has none)."""
        if self.transport.zeta_u is None:
            return np.zeros_like(n)
        phi = phi_from_n(n)
        return self.transport.zeta_u(n, T, self.alpha, self.closure.chi(phi), self.closure.dlnchi_dlnphi(phi),
                                     1.0 if self.transfer else 0.0)

    def divergence(self, U):
        """Cell-centred central divergence of the carried velocity components (:func:`granhydro.equations.divergence`)."""
        return eq.divergence(self.box, self.comps, U)

    # --- time-step limits ---------------------------------------------------------------
    def sound_speed(self, n, T, tr):
        """Adiabatic sound speed at (n, T) with the coefficients ``tr`` (see :func:`sound_speed`)."""
        return sound_speed(n, T, tr, self.closure)

    def dt_limits(self, Q, cfl: float, fourier: float, collision_dt: float, cached=None) -> dict:
        """Step limits at Q (``cached``: the ``(n, U, T, tr)`` of a just-evaluated :meth:`rhs` at Q)."""
        if cached is None:
            n, U, T = self.check(Q)
            tr = self.coefficients(n, T)
        else:
            n, U, T, tr = cached
        lim = {"collision": collision_dt / float(np.max(tr.nu))}
        box = self.box
        if box.dimension:
            c = self.sound_speed(n, T, tr)
            s = 0.0
            for a in range(box.dimension):
                ua = np.abs(U[self.comps.index(a)]) if a in self.comps else 0.0
                s = s + (c + ua) / box.dx[a]
            lim["cfl"] = cfl / float(np.max(s))
            D = np.maximum((4.0 / 3.0 * tr.eta + tr.kappa) / n, 2.0 * tr.lam / (3.0 * n))
            inv = sum(1.0 / h**2 for h in box.dx)
            lim["diffusion"] = fourier / (2.0 * float(np.max(D)) * inv)
        return lim


def sound_speed(n, T, tr, closure: Closure):
    """Adiabatic sound speed (:func:`granhydro.equations.sound_speed`, kept here for its callers)."""
    return eq.sound_speed(n, T, tr, closure)


def frame_rate(alpha: float, n_mean: float, T_ref: float, closure: Closure, transport=None) -> float:
    """``gamma = zeta(<n>, T_ref)/2`` of the transport set: the rate of the scaled frame (0 if elastic)."""
    from ..closures import zeta

    return 0.5 * float(zeta(n_mean, T_ref, alpha, closure, transport)) if alpha < 1.0 else 0.0


def sspr_stages(scheme: str):
    """Shu-Osher coefficients: per stage (a: weight of Q0, b: weight of previous stage)."""
    if scheme == "ssprk3":
        return [(0.0, 1.0), (0.75, 0.25), (1.0 / 3.0, 2.0 / 3.0)]
    if scheme == "ssprk2":
        return [(0.0, 1.0), (0.5, 0.5)]
    if scheme == "euler":
        return [(0.0, 1.0)]
    raise ValueError(f"time_scheme = {scheme!r} is not known")  # pragma: no cover


ORDER = {"ssprk3": 3, "ssprk2": 2, "euler": 1}
_ = math  # noqa
