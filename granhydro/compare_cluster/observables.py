"""What the cluster compare measures on one field snapshot (hydro or DSMC window): read-only.

Definitions (a periodic box of sides ``L_a`` with ``N`` cells, density contrast ``rho = n/<n> - 1``,
scaled velocity ``u = U / v0_H``, ``v0_H = sqrt(2 T_H)``; Fourier sums ``f_k = sum_x f(x) exp(-i k.x)``
on the grid of :func:`granhydro.analysis.clusters.wavenumbers`):

* ``S1 = < |rho_k|^2 > / N`` and ``E_perp1 = < |u_perp,k|^2 > / (2 N)`` averaged over the modes of
  exactly the lowest wave number ``|k| = k1 = 2 pi / max L_a`` (in a square box the four modes
  ``(+-k1, 0)``, ``(0, +-k1)``).  The normalisation is that of
  :func:`granhydro.analysis.clusters.structure_factor` and ``velocity_spectra`` (white noise of
  variance ``v``: ``S = v``); their shells ``rint(|k|/dk) = 1`` also hold the ``(+-1, +-1)`` modes
  at ``sqrt(2) k1``, which grow at other rates, so the fits use the pure ``|k| = k1`` modes.
  ``E_par1`` is the compressive part of the same modes.
* ``H1x``: the heat-mode *response*, ``< Re a_k(s) conj(a_k(0)) > / N`` over the same modes, ``a_k`` the heat-mode
  amplitude (:func:`heat_mode_left`) and ``a_k(0)`` that of the run's first snapshot (its own reference; at
  ``s = 0``, ``H1x = H1``).  The thermal noise a DSMC keeps generating after ``s = 0`` is uncorrelated with
  ``a_k(0)``, so the replica mean of ``H1x`` grows as ``exp(lambda_h s)`` (one power: an amplitude) with no
  noise-fed part, where the mean of ``H1`` grows as ``(H1(0) + c) exp(2 lambda_h s) - c`` (docs/clusters.md).
* ``max_phi_coarse``: the largest solid fraction of the coarse cells, ``coarse`` x ``coarse``
  blocks of the grid (``phi = pi n / 6``): the cluster density on a scale where the DSMC's
  particle noise is small.

Linear theory (docs/theory.md, :mod:`granhydro.stability`): ``E_perp1 ~ exp(2 lambda_perp(k1) s)``
(the shear/vortex mode) and ``S1 ~ exp(2 lambda_h(k1) s)`` (the heat/density mode,
:func:`granhydro.analysis.clusters.linear_density_rate`).
"""
from __future__ import annotations

import math

import numpy as np

from ..analysis.clusters import linear_density_rate, wavenumbers
from ..closures import phi_from_n

__all__ = ["lowest_modes", "coarse_max_phi", "observe", "mode_reference", "linear_rates", "OBSERVABLES"]

#: The per-snapshot quantities :func:`observe` returns, in order.
OBSERVABLES = ("S1", "H1", "H1x", "E_perp1", "E_par1", "max_phi_coarse", "rho_rms")


def _scaled_fields(snap):
    """``(rho, u (d, *shape), theta - 1, lengths)`` of a :class:`granhydro.output.Snapshot` (hydro or DSMC)."""
    d = snap.dimension
    n = np.asarray(snap.cell_data["n"], dtype=float)
    rho = n / n.mean() - 1.0
    U = np.nan_to_num(np.asarray(snap.cell_data["U"], dtype=float))
    T_H = float(snap.field_data["T_H"])
    v0 = math.sqrt(2.0 * T_H)
    u = np.array([U[..., a] / v0 for a in range(d)])
    dtheta = np.nan_to_num(np.asarray(snap.cell_data["T"], dtype=float) / T_H - 1.0)
    return rho, u, dtheta, tuple(snap.lengths)


def lowest_modes(rho, u, lengths, theta=None, lin=None, ref=None) -> dict:
    """``S1``, ``E_perp1``, ``E_par1`` (module docstring), ``k1`` (1/sigma) and, with ``theta`` (``T/T_H - 1``)
    and ``lin`` (a :class:`granhydro.stability.LinearHCS`), ``H1``: the heat-mode energy of those modes,
    ``heat_amplitudes`` (their complex heat-mode amplitudes ``a_k``, FFT normalisation) and ``H1x``, the response
    ``< Re a_k conj(ref_k) > / N`` to the reference amplitudes ``ref`` (default: ``a_k`` itself, ``H1x = H1``)."""
    rho = np.asarray(rho, dtype=float)
    shape = rho.shape
    K, kmag, _, dk = wavenumbers(shape, lengths)
    sel = np.abs(kmag - dk) <= 1e-9 * dk
    N = rho.size
    rk = np.fft.fftn(rho - rho.mean())[sel]
    uk = np.array([np.fft.fftn(u[a])[sel] for a in range(u.shape[0])])
    khat = np.array([K[a][sel] / dk for a in range(u.shape[0])])
    par = np.sum(khat * uk, axis=0)
    e_tot = 0.5 * np.sum(np.abs(uk) ** 2, axis=0) / N
    e_par = 0.5 * np.abs(par) ** 2 / N
    out = {"S1": float(np.mean(np.abs(rk) ** 2) / N), "E_perp1": float(np.mean(e_tot - e_par)),
           "E_par1": float(np.mean(e_par)), "k1": float(dk), "modes": int(np.count_nonzero(sel))}
    if theta is not None and lin is not None:
        tk = np.fft.fftn(np.asarray(theta, dtype=float))[sel]
        a = heat_mode_left(lin, dk) @ np.vstack([rk, par, tk])
        out["H1"] = float(np.mean(np.abs(a) ** 2) / N)
        a0 = a if ref is None else np.asarray(ref, dtype=complex)
        if a0.shape != a.shape:
            raise ValueError(f"ref: {a0.shape[0]} reference amplitudes for {a.shape[0]} modes of |k| = k1")
        out["H1x"] = float(np.mean(np.real(a * np.conj(a0))) / N)
        out["heat_amplitudes"] = a
    return out


def heat_mode_left(lin, k_sigma: float) -> np.ndarray:
    """The left eigenvector of the heat mode (branch 0) of the longitudinal problem at ``k`` (1/sigma), acting on
    the Fourier amplitudes ``(rho_k, w_k, theta_k)`` (``w`` the velocity along ``k`` in v0_H): the heat-mode
    amplitude, free of the two sound modes (granhydro.solver.initial.longitudinal_mode's projector)."""
    _, vec = lin.longitudinal_modes(k_sigma * lin.l)
    return np.linalg.inv(vec)[0]


def coarse_max_phi(n, coarse: int) -> float:
    """The largest ``phi`` of ``coarse``-per-axis block means of the density grid ``n`` (cells per axis divisible)."""
    n = np.asarray(n, dtype=float)
    shape = []
    for N in n.shape:
        if N % coarse:
            raise ValueError(f"coarse = {coarse} does not divide the {N} cells per side; valid: a divisor of {N}")
        shape += [coarse, N // coarse]
    blocks = n.reshape(shape).mean(axis=tuple(range(1, 2 * n.ndim, 2)))
    return float(phi_from_n(blocks.max()))


def mode_reference(snap, lin) -> np.ndarray:
    """The heat-mode amplitudes ``a_k`` of the ``|k| = k1`` modes of one snapshot: the reference of ``H1x``
    (:func:`observe`), taken from a run's first snapshot."""
    rho, u, dtheta, lengths = _scaled_fields(snap)
    return lowest_modes(rho, u, lengths, dtheta, lin)["heat_amplitudes"]


def observe(snap, coarse: int, lin, ref=None) -> dict:
    """The :data:`OBSERVABLES` of one snapshot (``coarse`` cells per side for max phi; ``lin`` for the heat
    mode; ``ref`` the reference heat-mode amplitudes of ``H1x``, :func:`mode_reference` of the run's first
    snapshot, default this snapshot's own), with its ``scaled_time``."""
    rho, u, dtheta, lengths = _scaled_fields(snap)
    out = {"scaled_time": float(snap.scaled_time)}
    m = lowest_modes(rho, u, lengths, dtheta, lin, ref)
    out.update({k: m[k] for k in ("S1", "H1", "H1x", "E_perp1", "E_par1")})
    out["max_phi_coarse"] = coarse_max_phi(snap.cell_data["n"], coarse)
    out["rho_rms"] = float(np.sqrt(np.mean(rho * rho)))
    return out


def linear_rates(lin, k1_sigma: float) -> dict:
    """Linear-theory amplitude rates at ``k1`` (units nu_H): ``shear`` = lambda_perp, ``density`` = lambda_h."""
    return {"shear": float(lin.shear(k1_sigma * lin.l)), "density": float(linear_density_rate(lin, k1_sigma))}
