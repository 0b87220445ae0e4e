"""Growth rates and doubling times from replica time series, with standard errors over replicas.

Each replica (a DSMC replica, or the hydro run started from its initial particles) gives one
estimate; the result is their mean and the standard error ``std(ddof=1) / sqrt(R)`` (replicas are
independent: different seeds).  Rates are *amplitude* rates ``lambda`` (units ``nu_H``, per unit
scaled time ``s``), i.e. half the slope of ``ln E`` for an energy ``E ~ |amplitude|^2``, so they
compare with :mod:`granhydro.stability` directly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ReplicaEstimate", "GrowthFit", "estimate", "log_slope", "fit_growth", "fit_mean_growth",
           "fit_mean_response", "common_grid", "first_crossing", "doubling_times", "paired_jackknife"]


@dataclass(frozen=True)
class ReplicaEstimate:
    """Mean and standard error of per-replica values (NaN entries: replicas without a value)."""

    mean: float
    stderr: float
    values: tuple
    count: int  # replicas with a finite value

    def sigmas(self, other: "ReplicaEstimate | float") -> float:
        """``(self - other) / combined standard error`` (a float ``other`` has no error)."""
        if isinstance(other, ReplicaEstimate):
            se = math.hypot(self.stderr, other.stderr)
            return (self.mean - other.mean) / se if se > 0 else math.nan
        return (self.mean - float(other)) / self.stderr if self.stderr > 0 else math.nan


def estimate(values) -> ReplicaEstimate:
    """Mean and ``std(ddof=1)/sqrt(R)`` of the finite ``values`` (stderr NaN below 2 values)."""
    v = np.asarray(list(values), dtype=float)
    ok = v[np.isfinite(v)]
    R = ok.size
    mean = float(ok.mean()) if R else math.nan
    se = float(ok.std(ddof=1) / math.sqrt(R)) if R >= 2 else math.nan
    return ReplicaEstimate(mean, se, tuple(float(x) for x in v), R)


def log_slope(s, E, s_from: float, s_to: float) -> float:
    """Least-squares slope of ``ln E`` against ``s`` over ``s_from <= s <= s_to`` (NaN below 3 points)."""
    s, E = np.asarray(s, dtype=float), np.asarray(E, dtype=float)
    ok = (s >= s_from) & (s <= s_to) & np.isfinite(E) & (E > 0)
    if np.count_nonzero(ok) < 3:
        return math.nan
    return float(np.polyfit(s[ok], np.log(E[ok]), 1)[0])


def fit_growth(runs, s_from, s_to) -> ReplicaEstimate:
    """Amplitude growth rate ``(1/2) d ln E / ds`` of each replica over its window, mean +- se.

    ``runs``: per replica ``(s, E)``; ``s_from``, ``s_to``: one window for all, or one per replica.
    """
    R = len(runs)
    a = np.broadcast_to(np.asarray(s_from, dtype=float), (R,))
    b = np.broadcast_to(np.asarray(s_to, dtype=float), (R,))
    return estimate(0.5 * log_slope(s, E, a[r], b[r]) for r, (s, E) in enumerate(runs))


def first_crossing(s, y, threshold: float) -> float:
    """The first ``s`` where ``y`` reaches ``threshold`` (linear between samples); NaN if it never does
    (or already does at the first sample)."""
    s, y = np.asarray(s, dtype=float), np.asarray(y, dtype=float)
    above = np.nonzero(y >= threshold)[0]
    if not above.size or above[0] == 0:
        return math.nan
    i = int(above[0])
    f = (threshold - y[i - 1]) / (y[i] - y[i - 1])
    return float(s[i - 1] + f * (s[i] - s[i - 1]))


def doubling_times(runs, phi_mean: float, factor: float = 2.0) -> ReplicaEstimate:
    """Per replica (``runs``: ``(s, max phi)`` each) the first time the coarse max phi reaches ``factor * phi_mean``."""
    return estimate(first_crossing(s, y, factor * phi_mean) for s, y in runs)


@dataclass(frozen=True)
class GrowthFit:
    """Amplitude rate of the replica-mean energy, ``<E>(s) = A exp(2 lambda s)``, with its jackknife error."""

    rate: float  # lambda, units nu_H
    stderr: float  # jackknife over replicas
    A: float
    s_from: float
    s_to: float
    points: int
    replicas: int
    jackknife: tuple  # the leave-one-out rates (for paired differences)
    power: int = 2  # <E>(s) = A exp(power lambda s): 2 for an energy, 1 for a response (fit_mean_response)

    def sigmas(self, other: "GrowthFit | float") -> float:
        if isinstance(other, GrowthFit):
            se = math.hypot(self.stderr, other.stderr)
            return (self.rate - other.rate) / se if se > 0 else math.nan
        return (self.rate - float(other)) / self.stderr if self.stderr > 0 else math.nan


def common_grid(runs, s, log: bool = True):
    """Each replica's ``(s_r, E_r)`` interpolated (in ``ln E``; ``log=False``: linearly, for a response that may
    change sign) onto the sample times ``s``: array ``(R, len(s))``."""
    out = []
    for s_r, E_r in runs:
        s_r, E_r = np.asarray(s_r, dtype=float), np.asarray(E_r, dtype=float)
        if not log:
            out.append(np.interp(s, s_r, E_r, left=np.nan, right=np.nan))
            continue
        with np.errstate(divide="ignore", invalid="ignore"):
            out.append(np.exp(np.interp(s, s_r, np.log(np.maximum(E_r, 1e-300)), left=np.nan, right=np.nan)))
    return np.array(out)


def _log_mean_fit(s, Y, ok, power: int, s_from: float, s_to: float, what: str, more: str) -> GrowthFit:
    """The least-squares slope of ``ln <Y>`` (replica mean) over the samples ``ok``, divided by ``power``, with its
    jackknife error over the replicas (the fit both :func:`fit_mean_growth` and :func:`fit_mean_response` make)."""
    R = Y.shape[0]
    npts = int(np.count_nonzero(ok))
    if npts < 3:
        raise ValueError(f"fit window s = [{s_from:.4g}, {s_to:.4g}] holds {npts} {what}; need at least 3 "
                         f"(a longer run, a denser output.snapshot_interval, or {more})")
    ss = s[ok]

    def one(Ys):
        r, lnA = np.polyfit(ss, np.log(Ys.mean(axis=0)), 1)
        return float(r) / power, math.exp(lnA)

    lam, A = one(Y[:, ok])
    jk = tuple(one(np.delete(Y[:, ok], r, axis=0))[0] for r in range(R)) if R >= 3 else ()
    se = float(math.sqrt((R - 1) / R * np.sum((np.array(jk) - np.mean(jk)) ** 2))) if jk else math.nan
    return GrowthFit(lam, se, A, float(ss[0]), float(ss[-1]), npts, R, jk, power=power)


def fit_mean_growth(s, E, s_from: float, s_to: float) -> GrowthFit:
    """Amplitude rate ``lambda`` of the replica mean of ``E`` (``(R, len(s))``, common times ``s``): the
    least-squares slope of ``ln <E>`` over ``s_from <= s <= s_to``, halved; error: jackknife over replicas.

    The mean (not the mean of per-replica slopes) is what linear theory predicts as one exponential
    whatever the replicas' random initial amplitudes; ``s_from`` must lie past the transients (in the DSMC
    the particle noise feeds the growing mode at first: docs/clusters.md).
    """
    s = np.asarray(s, dtype=float)
    E = np.atleast_2d(np.asarray(E, dtype=float))
    ok = (s >= s_from) & (s <= s_to) & np.all(np.isfinite(E), axis=0) & np.all(E > 0, axis=0)
    return _log_mean_fit(s, E, ok, 2, s_from, s_to, "samples", "more particles")


def fit_mean_response(s, X, s_from: float, s_to: float) -> GrowthFit:
    """Amplitude rate ``lambda`` of a mode's response to its initial amplitude, ``X_r(s) = Re a_r(s) conj(a_r(0))``
    per replica (``(R, len(s))``, common times ``s``; :func:`~granhydro.compare_cluster.observables.observe`'s
    ``H1x``): the least-squares slope of ``ln sum_r X_r`` over ``s_from <= s <= s_to`` (one power of the
    amplitude: not halved); error: jackknife over replicas.

    Why not :func:`fit_mean_growth` of the energies: a mode fed by a noise source (the DSMC's thermal
    fluctuations, which go on after ``s = 0``: fluctuating hydrodynamics) has the mean energy
    ``(E0 + c) exp(2 lambda s) - c``, whose log-slope exceeds ``2 lambda`` until the mode has outgrown the fed
    part ``c`` many times: the slowly growing heat mode never does before the clusters form (docs/clusters.md:
    +6 % at the measured ``c/E0 = 0.45``).  The noise after ``s = 0`` is uncorrelated with ``a(0)``, so
    ``< Re a(s) conj(a(0)) > = <|a(0)|^2> exp(lambda s)`` exactly in linear theory, whatever the noise (it only
    adds scatter).  Samples where the replica sum (or a leave-one-out sum) is not positive are left out.
    """
    s = np.asarray(s, dtype=float)
    X = np.atleast_2d(np.asarray(X, dtype=float))
    R = X.shape[0]
    tot = X.sum(axis=0)
    ok = (s >= s_from) & (s <= s_to) & np.all(np.isfinite(X), axis=0) & (tot > 0)
    if R >= 3:
        ok &= np.all(tot[None, :] - X > 0, axis=0)
    return _log_mean_fit(s, X, ok, 1, s_from, s_to, "samples with a positive response", "more replicas")


def paired_jackknife(a: GrowthFit, b: GrowthFit) -> tuple[float, float]:
    """``(a - b, its jackknife error)`` for two fits over the same (paired) replicas."""
    if not a.jackknife or len(a.jackknife) != len(b.jackknife):
        return a.rate - b.rate, math.nan
    d = np.array(a.jackknife) - np.array(b.jackknife)
    R = d.size
    return a.rate - b.rate, float(math.sqrt((R - 1) / R * np.sum((d - d.mean()) ** 2)))
