"""Von Neumann check of the explicit step rule, before a run starts.

The step rule (``numerics.cfl``, ``fourier``, ``collision_dt``, ``dt_max``; docs/numerics.md) picks
``dt`` from separate convective, diffusive and collisional limits.  Whether the resulting ``dt`` is
stable depends on the time scheme: forward Euler and SSP-RK2 do not contain the imaginary axis in
their stability region, so the central convection is stable with them only through the physical
damping; SSP-RK3 contains ``|Im z| <= sqrt(3)`` and ``-2.51 <= Re z``.  This module checks the
actual choice on the actual grid.

The linearised discrete operator around the mean HCS state (scaled variables, the matrix of
``granhydro.stability``, itself generated from the face fluxes and sources of ``granhydro.equations``
that the solver steps with (``granhydro.linearize``), with the symbols of the finite-volume stencils: ``i k -> i s1``,
``s1 = |(sin theta_a / dx_a)_a|`` for the central derivatives, ``k^2 -> s2 = sum_a (2 - 2 cos
theta_a) / dx_a^2`` for the compact second differences, plus the convective shift ``-i s1 |U|_max``
and, for ``numerics.convection = "upwind"``, the Rusanov damping ``-a/2 sum_a dx_a (2 - 2 cos
theta_a)/dx_a^2``) is evaluated on the grid wave numbers along one axis and along the diagonal.
Each eigenvalue ``lambda`` gives ``z = dt lambda`` and the scheme's amplification ``G(z)``
(``1 + z``, ``1 + z + z^2/2``, ``1 + z + z^2/2 + z^3/6``).  The choice is refused if a mode grows
numerically, ``(ln|G(z)| - max(Re z, 0)) / dt > SPURIOUS_RATE`` (in units of ``nu_H``): growth the
equations do not have.  The MUSCL limiter's damping at fronts is left
out; the Rhie-Chow correction is in (it is what keeps the density checkerboard damped, and at the largest
steps it can also push that damping out of the scheme's stability region: docs/accuracy.md).
"""
from __future__ import annotations

import math

import numpy as np

#: Largest tolerated numerical growth rate, in units of nu_H (one e-fold per 1000 mean free times).
SPURIOUS_RATE = 1e-3


def amplification(scheme: str, z: np.ndarray) -> np.ndarray:
    """Amplification factor ``G(z)`` of one step of the (linear) SSP Runge-Kutta scheme."""
    if scheme == "euler":
        return 1.0 + z
    if scheme == "ssprk2":
        return 1.0 + z + 0.5 * z * z
    if scheme == "ssprk3":
        return 1.0 + z + 0.5 * z * z + z**3 / 6.0
    raise ValueError(f"time_scheme = {scheme!r} has no explicit amplification factor")


def _state_temperature(sim) -> float:
    """The HCS temperature in the units of the state: T_ref in the scaled frame, T_H(t) in physical variables."""
    return sim.T_ref if sim.scaled else sim.T_H()


def spectrum(sim, ntheta: int = 129) -> np.ndarray:
    """Eigenvalues (units nu_H) of the linearised discrete operator on grid wave numbers."""
    lin = sim.scene.linear()
    if getattr(sim.model, "knudsen_length", math.inf) < math.inf:  # numerics.knudsen_cap: the capped coefficients (granhydro.solver.knudsen)
        from ..stability import LinearHCS
        from .knudsen import capped_transport_set

        lin = LinearHCS(lin.alpha, lin.phi, lin.closure, capped_transport_set(lin.transport, sim.model.knudsen_length))
    box = sim.box
    dx = np.asarray(box.dx) / lin.l  # in l
    theta = np.linspace(0.0, math.pi, ntheta)[1:]
    n, U, T = sim.model.primitives(sim.Q)
    T_now = _state_temperature(sim)
    v0 = math.sqrt(2.0 * T_now)
    u_max = float(np.max(np.sqrt(np.sum(U * U, axis=0)))) / v0 if U.size else 0.0
    lams = []
    families = [np.eye(box.dimension)[int(np.argmin(dx))], np.ones(box.dimension)]  # one axis, diagonal
    from ..closures import transport

    nm, Tm = np.array([sim.n_mean]), np.array([T_now])
    c = float(sim.model.sound_speed(nm, Tm, transport(nm, Tm, sim.alpha, sim.closure, sim.model.transport))[0]) / v0
    for fam in families:
        th = theta[:, None] * fam[None, :]  # (ntheta, d)
        s1 = np.sqrt(np.sum((np.sin(th) / dx) ** 2, axis=1))
        s2 = np.sum((2.0 - 2.0 * np.cos(th)) / dx**2, axis=1)
        shift = -1j * s1 * u_max
        damp = 0.0
        if sim.model.convection == "upwind":
            damp = -0.5 * (c + u_max) * np.sum(dx * (2.0 - 2.0 * np.cos(th)) / dx**2, axis=1)
        M = lin.longitudinal_symbol(s1, s2)  # granhydro.stability's operator with the stencils' symbols
        beta = float(getattr(sim.model, "rhie_chow", 0.0))
        if beta > 0.0:  # the Rhie-Chow mass-flux correction (docs/numerics.md): d rho/ds += 4 beta (v0/c) S4 Pi.x
            # its face bracket has the symbol -(E - 1)^3 / (4 E dx), the divergence (E - 1) / (E dx), so the density
            # row gains 4 beta sum_a sin^4(theta_a / 2) / dx_a / c times the momentum row's pressure coefficients Pi
            # (variables rho, w, theta: dw/ds = i k (L1[1, 0] rho + L1[1, 2] theta) + ...): a grid-scale damping of
            # the pressure, O((k dx)^3) for smooth fields
            L1 = lin._L[1]
            # only along the axes whose velocity the scene carries: the scheme corrects those faces' mass flux
            # (equations.axis_fluxes has no mass flux along an axis without its velocity component)
            carried = np.array([a in tuple(getattr(sim, "comps", range(box.dimension))) for a in range(box.dimension)])
            S4 = np.sum(np.where(carried, np.sin(0.5 * th) ** 4 / dx, 0.0), axis=1)
            M[:, 0, 0] += 4.0 * beta * S4 / c * L1[1, 0]
            M[:, 0, 2] += 4.0 * beta * S4 / c * L1[1, 2]
        for i in range(3):
            M[:, i, i] += shift + damp
        lams.append(np.linalg.eigvals(M).reshape(-1))
        lams.append(lin.shear_symbol(s2) + shift + damp)  # shear
    return np.concatenate(lams)


def spurious_rate(scheme: str, dt_scaled: float, lams: np.ndarray) -> float:
    """Largest numerical growth rate (units nu_H) of step ``dt_scaled`` on the eigenvalues ``lams``."""
    z = dt_scaled * lams
    g = np.abs(amplification(scheme, z))
    with np.errstate(divide="ignore"):
        excess = np.log(np.maximum(g, 1e-300)) - np.maximum(z.real, 0.0)
    return float(np.max(excess)) / dt_scaled


def _round_down(x: float, digits: int = 3) -> float:
    """``x`` rounded down to ``digits`` significant digits (a bound that, printed, does not exceed the true one)."""
    if not (x > 0 and math.isfinite(x)):
        return x
    scale = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
    return math.floor(x / scale) * scale


def check_step_rule(sim) -> None:
    """Refuse (``SceneError``, before anything runs) a step choice that is linearly unstable."""
    from ..scene import SceneError

    if sim.box.dimension == 0:
        return  # the homogeneous ODE: collision_dt <= 2 keeps |G| < 1 for the cooling term
    scheme = sim.scene.numerics.time_scheme.value
    if scheme.startswith("fipy_"):
        return  # IMEX: diffusion and cooling implicit; its explicit part is bounded by numerics.cfl alone
    if getattr(sim, "sts", None) is not None:
        return  # super-time-stepped diffusion: the RKL2 stage count bounds D, numerics.cfl the rest (solver/sts.py)
    lim = sim.step_limits()
    dt = min(lim.values())
    # the step in scaled time: nu_H is constant in the scaled frame, nu_H(t) in physical variables
    dt_s = dt * (sim.nu_ref if sim.scaled else float(sim.hcs.nu_H(sim.time)))
    lams = spectrum(sim)
    rate = spurious_rate(scheme, dt_s, lams)
    if rate <= SPURIOUS_RATE:
        return
    lo, hi = 0.0, 1.0  # the largest stable fraction of this dt
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if spurious_rate(scheme, mid * dt_s, lams) <= SPURIOUS_RATE:
            lo = mid
        else:
            hi = mid
    active = min(lim, key=lim.get)
    knob = {"cfl": "numerics.cfl", "diffusion": "numerics.fourier", "collision": "numerics.collision_dt", "dt_max": "numerics.dt_max"}[active]
    nm = sim.scene.numerics
    val = {"cfl": nm.cfl, "diffusion": nm.fourier, "collision": nm.collision_dt, "dt_max": nm.dt_max}[active]
    ok = _round_down(val * lo)  # printed rounded down: the bound it names must itself be stable
    raise SceneError(
        f"{knob} = {val!r} with numerics.time_scheme = {scheme!r} is linearly unstable on this grid "
        f"(step dt = {dt_s:.4g}/nu_H, set by the {active} limit, grows a grid mode at {rate:.3g} nu_H); "
        f"stable here: {knob} <= {ok:g} (dt <= {dt_s * lo:.4g}/nu_H), or numerics.time_scheme = 'ssprk3'"
        if scheme != "ssprk3" else
        f"{knob} = {val!r} with numerics.time_scheme = {scheme!r} is linearly unstable on this grid "
        f"(step dt = {dt_s:.4g}/nu_H, set by the {active} limit, grows a grid mode at {rate:.3g} nu_H); "
        f"stable here: {knob} <= {ok:g} (dt <= {dt_s * lo:.4g}/nu_H)"
    )
