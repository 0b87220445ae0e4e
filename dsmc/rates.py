"""Growth/decay rate of a seeded mode from DSMC replicas, with its standard error.

The seeded mode's projection ``A_r(s)`` (column ``mode_real``: the real part of the particle
projection, in granhydro's normalisation, against the scaled time ``s``) is averaged over the
``R`` replicas; ``ln <A>`` is fitted by weighted least squares, ``d ln A / ds = lambda``
(units of ``nu_H``, to compare with :mod:`granhydro.stability`), over ``s >= s_skip`` (kinetic
transients, a few collisions) and while ``<A>`` exceeds ``min_snr`` of its standard error.

Error: jackknife over replicas (the thermal noise of a mode is correlated over the mode's own
relaxation time, so points of one replica are not independent); with one replica only the
weighted-fit error with the noise level ``sqrt(theta / N)`` of the projection (an underestimate
for the same reason; flagged ``error_kind = "fit"``).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["ModeRate", "fit_mode_rate", "fit_log_slope"]


@dataclass(frozen=True)
class ModeRate:
    rate: float  # d ln A / ds, units nu_H
    stderr: float
    replicas: int
    s_from: float
    s_to: float
    points: int
    error_kind: str  # "jackknife" or "fit"
    amplitude0: float  # fitted A at s = 0

    def sigmas(self, value: float) -> float:
        return abs(self.rate - value) / self.stderr if self.stderr > 0 else math.inf

    def as_dict(self) -> dict:
        return asdict(self)


def fit_log_slope(s: np.ndarray, A: np.ndarray, sigma: np.ndarray) -> tuple[float, float, float]:
    """Weighted fit ``ln A = a + lambda s`` (weights ``(A / sigma)^2``): ``(lambda, its error, a)``."""
    y = np.log(A)
    w = (A / sigma) ** 2
    W = w.sum()
    sm = (w * s).sum() / W
    ym = (w * y).sum() / W
    Sxx = (w * (s - sm) ** 2).sum()
    lam = float((w * (s - sm) * (y - ym)).sum() / Sxx)
    return lam, float(1.0 / math.sqrt(Sxx)), float(ym - lam * sm)


def _select(s, mean, err, s_skip, min_snr):
    ok = (s >= s_skip) & (mean > min_snr * err) & np.isfinite(err) & (err > 0)
    # stop at the first point below the threshold (after s_skip): the rest is noise
    idx = np.nonzero(s >= s_skip)[0]
    sel = np.zeros_like(ok)
    for i in idx:
        if not ok[i]:
            break
        sel[i] = True
    return sel


def fit_mode_rate(s, A, particles: int, theta=None, s_skip: float = 2.0, min_snr: float = 4.0) -> ModeRate:
    """Rate of the seeded mode from replicas ``A`` (shape ``(R, len(s))``) of its projection.

    ``theta``: ``T/T_H`` per replica and row (the projection's noise is ``sqrt(theta/N)``),
    default 1.  Sign convention: the initial projection is positive.
    """
    s = np.asarray(s, dtype=float)
    A = np.atleast_2d(np.asarray(A, dtype=float))
    R = A.shape[0]
    th = np.ones_like(A) if theta is None else np.atleast_2d(np.asarray(theta, dtype=float))
    noise = np.sqrt(np.mean(th, axis=0) / particles) / math.sqrt(R)
    mean = A.mean(axis=0)
    if R >= 2:
        err = np.maximum(A.std(axis=0, ddof=1) / math.sqrt(R), 0.25 * noise)
    else:
        err = noise
    sel = _select(s, mean, err, s_skip, min_snr)
    if np.count_nonzero(sel) < 3:
        raise ValueError(f"too few points above {min_snr} standard errors after s = {s_skip} to fit a rate "
                         f"({np.count_nonzero(sel)}); raise the amplitude, the particles or the replicas")
    lam, lam_err, a = fit_log_slope(s[sel], mean[sel], err[sel])
    kind = "fit"
    if R >= 3:
        jk = []
        for r in range(R):
            keep = np.arange(R) != r
            m = A[keep].mean(axis=0)
            e = np.maximum(A[keep].std(axis=0, ddof=1) / math.sqrt(R - 1), 0.25 * noise * math.sqrt(R / (R - 1)))
            ok = sel & (m > 0)
            jk.append(fit_log_slope(s[ok], m[ok], e[ok])[0])
        jk = np.array(jk)
        lam_err = float(math.sqrt((R - 1) / R * np.sum((jk - jk.mean()) ** 2)))
        kind = "jackknife"
    return ModeRate(lam, lam_err, R, float(s[sel][0]), float(s[sel][-1]), int(np.count_nonzero(sel)), kind,
                    float(math.exp(a)))


def linear_rate(scene) -> float:
    """Linear-theory rate (units nu_H) of the scene's seeded mode (granhydro.stability), NaN without one."""
    from granhydro.scene import InitialKind

    ini = scene.initial
    if scene.domain.dimension == 0 or ini.kind not in (InitialKind.SHEAR, InitialKind.LONGITUDINAL):
        return float("nan")
    lin = scene.linear()
    a = "xyz".index(ini.direction)
    k = 2.0 * math.pi * ini.mode / scene.box_sigma()[a] * lin.l
    if ini.kind is InitialKind.SHEAR:
        return float(lin.shear(k))
    lam, _ = lin.longitudinal_modes(k)
    return float(np.real(lam[ini.branch]))
