"""Initial states: the HCS plus a shear mode, a longitudinal eigenmode, or band-limited noise.

Amplitudes are scaled: velocity in ``v0 = sqrt(2 T0)``, density and temperature relative.
Fields on the grid: ``n = <n> (1 + rho)``, ``U = v0 u``, ``T = T0 (1 + theta)``.
"""
from __future__ import annotations

import math

import numpy as np

from ..scene import InitialKind

AXES = ("x", "y", "z")


def _wave(sim):
    ini = sim.scene.initial
    a = AXES.index(ini.direction)
    L = sim.box.lengths[a]
    k_sigma = 2.0 * math.pi * ini.mode / L  # 1/sigma
    x = sim.box.centers[a]
    return a, k_sigma, x


def longitudinal_mode(sim):
    """(eigenvalue, right eigenvector, left eigenvector) of the seeded branch at the box wave number."""
    ini = sim.scene.initial
    lin = sim.scene.linear()
    _, k_sigma, _ = _wave(sim)
    lam, vec = lin.longitudinal_modes(k_sigma * lin.l)
    left = np.linalg.inv(vec)[ini.branch]
    return lam[ini.branch], vec[:, ini.branch], left


def linear_rate(sim):
    """Linear-theory growth rate (units nu_H, per unit scaled time) of the seeded mode, or None."""
    ini = sim.scene.initial
    if ini.kind is InitialKind.SHEAR:
        _, k_sigma, _ = _wave(sim)
        lin = sim.scene.linear()
        return float(lin.shear(k_sigma * lin.l))
    if ini.kind is InitialKind.LONGITUDINAL:
        return float(longitudinal_mode(sim)[0].real)
    return None


def mode_projector(sim):
    """A function of :meth:`Simulation.fields` giving the complex amplitude of the seeded mode."""
    ini = sim.scene.initial
    if ini.kind is InitialKind.SHEAR:
        a, k, x = _wave(sim)
        j = AXES.index(ini.component)
        ph = np.exp(-1j * k * x) * (2.0 / x.size)
        return lambda f: complex(np.sum(f["u"][j] * ph))
    if ini.kind is InitialKind.LONGITUDINAL:
        a, k, x = _wave(sim)
        _, _, left = longitudinal_mode(sim)
        ph = np.exp(-1j * k * x) * (2.0 / x.size)

        def proj(f):
            X = np.array([np.sum(f["rho"] * ph), np.sum(f["u"][a] * ph), np.sum((f["theta"] - 1.0) * ph)])
            return complex(left @ X)

        return proj
    return None


def _noise(rng, box, cutoff, amplitude):
    """Band-limited (|m| <= cutoff per axis, no mean) random field of rms ``amplitude``."""
    g = rng.standard_normal(box.shape)
    G = np.fft.fftn(g)
    for ax, N in enumerate(box.shape):
        m = np.abs(np.fft.fftfreq(N, 1.0 / N))
        keep = (m <= cutoff).astype(float)
        G = G * keep.reshape([-1 if i == ax else 1 for i in range(len(box.shape))])
    G.flat[0] = 0.0
    f = np.real(np.fft.ifftn(G))
    rms = float(np.sqrt(np.mean(f * f)))
    return box.from_grid(f * (amplitude / rms)) if rms > 0 else box.from_grid(f)


def initial_state(sim):
    ini = sim.scene.initial
    box = sim.box
    N = box.ncells
    rho = np.zeros(N)
    theta = np.zeros(N)
    u = np.zeros((3, N))
    A = ini.amplitude
    if ini.kind is InitialKind.SHEAR:
        _, k, x = _wave(sim)
        u[AXES.index(ini.component)] = A * np.cos(k * x)
    elif ini.kind is InitialKind.LONGITUDINAL:
        a, k, x = _wave(sim)
        _, v, _ = longitudinal_mode(sim)
        v = v / np.max(np.abs(v))
        e = np.exp(1j * k * x)
        rho = A * np.real(v[0] * e)
        u[a] = A * np.real(v[1] * e)
        theta = A * np.real(v[2] * e)
    elif ini.kind is InitialKind.NOISE:
        rng = np.random.default_rng(ini.seed)
        if "rho" in ini.fields:
            rho = _noise(rng, box, ini.cutoff, A)
        if "theta" in ini.fields:
            theta = _noise(rng, box, ini.cutoff, A)
        if "u" in ini.fields:
            for j in sim.comps:
                u[j] = _noise(rng, box, ini.cutoff, A)
    n = sim.n_mean * (1.0 + rho)
    if np.any(n <= 0) or np.any(1.0 + theta <= 0):
        raise ValueError(f"initial.amplitude = {A!r} makes n or T negative; valid range: smaller amplitudes")
    v0 = math.sqrt(2.0 * sim.T_ref)
    U = v0 * u
    if ini.kind is InitialKind.NOISE and "u" in ini.fields:
        U -= (np.sum(n * U, axis=1) / np.sum(n))[:, None]  # zero total momentum
    T = sim.T_ref * (1.0 + theta)
    comps = sim.comps
    Q = np.empty((2 + len(comps), N))
    Q[0] = n
    for jj, j in enumerate(comps):
        Q[1 + jj] = n * U[j]
    Q[-1] = 1.5 * n * T + 0.5 * n * np.sum(U[list(comps)] ** 2, axis=0) if comps else 1.5 * n * T
    return Q, mode_projector(sim)
