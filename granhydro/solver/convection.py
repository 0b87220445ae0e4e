"""Convection options (``numerics.convection``): numerical dissipation added to the face fluxes.

``central`` (default) adds nothing: the face fluxes of :mod:`granhydro.solver.model` are central
averages, second order, non-dissipative and therefore not positivity preserving: at under-resolved
density fronts (a void next to a cluster on a coarse grid) their dispersive over/undershoots drive
``n`` or ``T`` negative (docs/accuracy.md, "Robustness").

``upwind`` and ``muscl`` add a local Lax-Friedrichs (Rusanov) dissipation to the face flux of every
conservative variable ``Q = (n, n U, E)`` along each axis that carries a velocity component:

    F_face += -1/2 a_f (Q_R - Q_L),     a_f = max(c + |U_a|) of the two cells,

``c`` the adiabatic sound speed.  ``upwind``: ``Q_L, Q_R`` are the two cell values (first order, a
numerical diffusivity ``a dx / 2``).  ``muscl``: ``Q_L = Q_i + s_i/2``, ``Q_R = Q_{i+1} - s_{i+1}/2``
with van Leer limited slopes ``s`` (harmonic mean of the one-sided differences, zero at extrema), so
the jump is ``O(dx^3)`` in smooth regions and the scheme falls back to ``upwind`` at fronts and
extrema.  The added terms are face fluxes: mass, momentum and energy still telescope (conserved to
round-off).  An axis without a carried velocity component (a 1D shear scene's x axis carries only
``u_y``) has no convection and no sound waves; it gets no added dissipation.
"""
from __future__ import annotations

import numpy as np

#: Valid values of ``numerics.convection``.
CONVECTION_SCHEMES = ("central", "upwind", "muscl")


def _van_leer(d_minus: np.ndarray, d_plus: np.ndarray) -> np.ndarray:
    """Limited slope: ``2 d- d+ / (d- + d+)`` where both have the same sign, else 0."""
    prod = d_minus * d_plus
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(prod > 0.0, 2.0 * prod / (d_minus + d_plus), 0.0)
    return s


def face_dissipation(Q: np.ndarray, speed: np.ndarray, plus: np.ndarray, minus: np.ndarray, scheme: str) -> np.ndarray | None:
    """Dissipative face flux ``-1/2 a_f (Q_R - Q_L)`` at the ``+a`` face of every cell.

    ``Q``: conservative variables ``(nvar, ncells)``; ``speed``: ``c + |U_a|`` per cell;
    ``plus``/``minus``: neighbour tables along the axis.  Returns ``(nvar, ncells)`` (the face
    quantity stored at the cell on its minus side, as in the model) or ``None`` for ``central``.
    """
    if scheme == "central":
        return None
    Qp = np.take(Q, plus, axis=1)
    jump = Qp - Q
    if scheme == "muscl":
        d_minus = Q - np.take(Q, minus, axis=1)
        s = _van_leer(d_minus, jump)  # slope in cell i
        s_p = np.take(s, plus, axis=1)  # slope in cell i+1
        jump = jump - 0.5 * (s + s_p)
    elif scheme != "upwind":
        raise ValueError(f"numerics.convection = {scheme!r} is not a known scheme; valid: {', '.join(CONVECTION_SCHEMES)}")
    a_f = np.maximum(speed, np.take(speed, plus))
    return -0.5 * a_f * jump
