"""DSMC of the uniform shear flow (USF): homogeneous, velocity-space shear, dilute and dense Enskog.

USF ``U = (a y, 0, 0)`` is homogeneous in the Lees-Edwards frame, so the particles carry only
peculiar velocities ``V`` and no positions.  One step of length ``dt`` (Strang split):

1. half a step of the shear, exact: ``V_x -= a (dt/2) V_y`` (``dV_x/dt = -a V_y``);
2. collisions for ``dt``: candidate pairs ``(i, j)`` uniform, a contact direction ``s`` uniform on
   the sphere (``s`` from ``j`` to ``i``), as a Poisson process of rate ``4 pi chi n g_max N / 2``
   (:func:`dsmc.collisions.candidate_rate`, ``Direction.UNIFORM``); a candidate collides with
   probability ``Theta(-g.s) |g.s| / g_max``.  Enskog (dense): the relative velocity at contact
   includes the Lees-Edwards shift of the two centres, ``g = V_i - V_j + a sigma s_y x^``, and
   ``chi`` is taken at the mean density; Boltzmann (closure ``boltzmann``): ``chi = 1``, no shift.
   The collision rule is eq. (2) with that ``g`` (momentum exact pair by pair);
3. the other half step of the shear;
4. optionally (``thermostat``): the velocities are rescaled to the initial temperature (a
   Gaussian thermostat, for the elastic limit, where T otherwise grows without bound).

Collisional stress: each collision transfers the momentum ``dp_i = -(1 + alpha)/2 (g.s) s`` across
the separation ``r_i - r_j = sigma s``; ``Pc_kl = sum_collisions sigma s_k dp_il / (V dt)``
(virial), with ``V = N / n``.  The kinetic part is ``Pk_kl = n <V_k V_l>``.  The energy balance of
the peculiar motion, ``(3/2) N dT/dt = -a V (Pk_xy + Pc_xy) - (energy lost)``, holds collision by
collision (the shift's work is ``-a sigma s_x s_y dp`` each), so the measured total ``P_xy``
balances the measured dissipation in the steady state.

Reduced output (the T-independent USF state): ``a* = a / nu(n, T)`` with the ``nu`` of the scene's
transport set (:func:`granhydro.closures.nu`; the kinetic model's, c = 1.016, by default), ``P*_ij = P_ij / (n T)``, ``eta* = -P*_xy / a*``
(viscosity in units of ``n T / nu``), ``N1* = P*_xx - P*_yy``, ``N2* = P*_yy - P*_zz``, and the
cooling rate ``zeta* = zeta / nu`` from the energy lost.  Code units ``m = sigma = k_B = 1``.

The collision loop is a small compiled (numba) kernel of its own; numba is required
(``pip install 'granhydro[fast]'``).  Runs are reproducible for a fixed ``seed``.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass

import numpy as np

from granhydro.closures import check_alpha, collision_frequency, get_closure, n_from_phi, nu as nu_model

__all__ = ["USFConfig", "USFRun", "SERIES", "summarize"]

#: Columns of the per-step series (physical code units unless reduced: ``*_star``).
SERIES = ("time", "scaled_time", "T", "a_star", "Pk_xx", "Pk_yy", "Pk_zz", "Pk_xy", "Pc_xx", "Pc_yy", "Pc_zz", "Pc_xy",
          "P_xx_star", "P_yy_star", "P_zz_star", "P_xy_star", "collisions", "energy_lost")

_kernel = None


def _build():
    global _kernel
    if _kernel is not None:
        return _kernel
    try:
        import numba
    except Exception as exc:  # pragma: no cover - numba is in the test extras
        raise ValueError(f"dsmc usf needs the numba package, not importable here ({type(exc).__name__}: {exc}); "
                         "install it with pip install 'granhydro[fast]'") from None

    @numba.njit(cache=True, nogil=True)
    def seed(s):
        np.random.seed(s)

    @numba.njit(cache=True, nogil=True)
    def steps(V, nsteps, dt, a, alpha, chi_n, shift, thermostat, T_target, n_density, out):
        """``nsteps`` USF steps on V (3, N) in place; per step row of ``out``:
        T, Pk xx yy zz xy (n <VV>), Pc xx yy zz xy, accepted, energy_lost, violations."""
        N = V.shape[1]
        vol = N / n_density
        h = 0.5 * (1.0 + alpha)
        e_coef = 0.25 * (1.0 - alpha * alpha)
        for k in range(nsteps):
            for p in range(N):
                V[0, p] -= a * 0.5 * dt * V[1, p]
            vmax2 = 0.0
            for p in range(N):
                v2 = V[0, p] * V[0, p] + V[1, p] * V[1, p] + V[2, p] * V[2, p]
                if v2 > vmax2:
                    vmax2 = v2
            g_max = 2.2 * math.sqrt(vmax2) + shift
            rate = 2.0 * math.pi * chi_n * g_max * N  # 4 pi chi n g_max N / 2
            m = np.random.poisson(rate * dt)
            cxx = 0.0
            cyy = 0.0
            czz = 0.0
            cxy = 0.0
            acc = 0
            lost = 0.0
            viol = 0
            for c in range(m):
                i = np.random.randint(0, N)
                j = np.random.randint(0, N - 1)
                if j >= i:
                    j += 1
                mu = 2.0 * np.random.random() - 1.0
                ph = 2.0 * math.pi * np.random.random()
                st = math.sqrt(max(0.0, 1.0 - mu * mu))
                sx = st * math.cos(ph)
                sy = st * math.sin(ph)
                sz = mu
                gx = V[0, i] - V[0, j] + shift * sy
                gy = V[1, i] - V[1, j]
                gz = V[2, i] - V[2, j]
                gs = gx * sx + gy * sy + gz * sz
                if abs(gs) > g_max:
                    viol += 1
                if np.random.random() * g_max < -gs:
                    f = h * gs
                    V[0, i] -= f * sx
                    V[1, i] -= f * sy
                    V[2, i] -= f * sz
                    V[0, j] += f * sx
                    V[1, j] += f * sy
                    V[2, j] += f * sz
                    w = -f  # sigma * |dp_i| along s (sigma = 1)
                    cxx += w * sx * sx
                    cyy += w * sy * sy
                    czz += w * sz * sz
                    cxy += w * sx * sy
                    acc += 1
                    lost += e_coef * gs * gs
            for p in range(N):
                V[0, p] -= a * 0.5 * dt * V[1, p]
            sxx = 0.0
            syy = 0.0
            szz = 0.0
            sxy = 0.0
            for p in range(N):
                sxx += V[0, p] * V[0, p]
                syy += V[1, p] * V[1, p]
                szz += V[2, p] * V[2, p]
                sxy += V[0, p] * V[1, p]
            T = (sxx + syy + szz) / (3.0 * N)
            if thermostat:
                f2 = math.sqrt(T_target / T)
                for p in range(N):
                    V[0, p] *= f2
                    V[1, p] *= f2
                    V[2, p] *= f2
                sxx *= f2 * f2
                syy *= f2 * f2
                szz *= f2 * f2
                sxy *= f2 * f2
                T = T_target
            out[k, 0] = T
            out[k, 1] = n_density * sxx / N
            out[k, 2] = n_density * syy / N
            out[k, 3] = n_density * szz / N
            out[k, 4] = n_density * sxy / N
            out[k, 5] = cxx / (vol * dt)
            out[k, 6] = cyy / (vol * dt)
            out[k, 7] = czz / (vol * dt)
            out[k, 8] = cxy / (vol * dt)
            out[k, 9] = acc
            out[k, 10] = lost
            out[k, 11] = viol

    _kernel = (seed, steps)
    return _kernel


def warm_up() -> None:
    """Compile (or load from cache) the kernel outside timed loops."""
    seed, steps = _build()
    V = np.random.default_rng(0).normal(size=(3, 8))
    out = np.zeros((1, 12))
    steps(V, 1, 1e-3, 0.1, 0.9, 0.1, 0.1, False, 1.0, 0.1, out)


@dataclass(frozen=True)
class USFConfig:
    """One DSMC USF run.

    alpha (0, 1]; phi (0, closure's phi_max]; closure (``boltzmann``: Boltzmann DSMC, otherwise
    Enskog with chi at phi); shear_rate: ``a* = a / nu(n, T0)`` at the initial temperature, in
    [0, 10]; T0 initial temperature (Maxwellian, zero momentum); particles >= 100; step: Enskog
    collisions per particle per step at the current T, in (0, 1]; s_end: run length in scaled time
    ``s = nu(n, T0) t`` (> 0); thermostat: rescale to T0 every step (for alpha = 1);
    seed >= 0.
    """

    alpha: float = 0.9
    phi: float = 0.01
    closure: str = "boltzmann"
    shear_rate: float = 0.5
    T0: float = 1.0
    particles: int = 5000
    step: float = 0.05
    s_end: float = 100.0
    thermostat: bool = False
    seed: int = 0
    record_every: int = 1
    transport: str = "kinetic_model"

    def __post_init__(self):
        from granhydro.transport import get_transport

        check_alpha(self.alpha)
        cl = get_closure(self.closure)
        cl.check_phi(self.phi)
        get_transport(self.transport)  # a clear error for an unknown set
        checks = [("shear_rate", self.shear_rate, 0.0, 10.0), ("step", self.step, 1e-6, 1.0),
                  ("T0", self.T0, 1e-100, 1e100), ("s_end", self.s_end, 1e-9, 1e9)]
        for name, v, lo, hi in checks:
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{name} = {v!r} is outside the valid range {lo} <= {name} <= {hi}")
        if not (isinstance(self.particles, int) and 100 <= self.particles <= 10**8):
            raise ValueError(f"particles = {self.particles!r} is outside the valid range 100 <= particles <= 1e8")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ValueError(f"seed = {self.seed!r} is outside the valid range 0 <= seed")
        if not (isinstance(self.record_every, int) and self.record_every >= 1):
            raise ValueError(f"record_every = {self.record_every!r} is outside the valid range 1 <= record_every")

    @property
    def enskog(self) -> bool:
        return get_closure(self.closure).collisional_transfer

    @property
    def n(self) -> float:
        return float(n_from_phi(self.phi))

    @property
    def chi(self) -> float:
        return float(get_closure(self.closure).chi(self.phi))

    @property
    def nu0(self) -> float:
        """``nu(n, T0)`` of the transport set: the clock ``s`` and the unit of ``a*``, ``zeta*`` (the same as the
        hydro's, so one scene is one shear rate ``a`` at both levels)."""
        return float(nu_model(self.n, self.T0, self.closure, self.transport))

    @property
    def shear_rate_physical(self) -> float:
        return self.shear_rate * self.nu0

    def as_meta(self) -> dict:
        return {"alpha": self.alpha, "phi": self.phi, "closure": self.closure, "chi": self.chi, "n": self.n,
                "shear_rate_star0": self.shear_rate, "shear_rate": self.shear_rate_physical, "T0": self.T0,
                "particles": self.particles, "step": self.step, "s_end": self.s_end, "thermostat": self.thermostat,
                "seed": self.seed, "scheme": "enskog" if self.enskog else "boltzmann", "transport": self.transport,
                "units": f"m = sigma = k_B = 1; s = nu(n, T0) t; a* = a / nu(n, T); P* = P / (n T); nu of the "
                         f"{self.transport} transport set"}


class USFRun:
    """A DSMC USF run: :meth:`run` advances to ``s_end`` recording one row per step."""

    def __init__(self, config: USFConfig):
        self.config = config
        self._seed, self._steps = _build()
        rng = np.random.default_rng(config.seed)
        V = rng.normal(scale=math.sqrt(config.T0), size=(3, config.particles))
        V -= V.mean(axis=1, keepdims=True)
        V *= math.sqrt(config.T0 / (np.sum(V * V) / (3 * config.particles)))
        self.V = np.ascontiguousarray(V)
        self._seed(int(config.seed) + 7919)
        self.time = 0.0
        self.rows: list[np.ndarray] = []
        self.violations = 0
        self.collisions = 0
        self.wall_s = 0.0

    @property
    def T(self) -> float:
        return float(np.sum(self.V * self.V) / (3 * self.V.shape[1]))

    def run(self, s_end: float | None = None, chunk: int = 20) -> None:
        cfg = self.config
        s_end = cfg.s_end if s_end is None else float(s_end)
        nu0 = cfg.nu0
        a = cfg.shear_rate_physical
        shift = a if cfg.enskog else 0.0  # a sigma: Lees-Edwards shift of the contact (Enskog only)
        chi_n = cfg.chi * cfg.n
        wall0 = _time.perf_counter()
        while nu0 * self.time < s_end * (1 - 1e-12):
            dt = cfg.step / float(collision_frequency(cfg.n, self.T, cfg.closure))
            k = chunk
            if self.time + k * dt > s_end / nu0:
                k = max(1, int(math.ceil((s_end / nu0 - self.time) / dt)))
            out = np.zeros((k, 12))
            self._steps(self.V, k, dt, a, cfg.alpha, chi_n, shift, cfg.thermostat, cfg.T0, cfg.n, out)
            t = self.time + dt * np.arange(1, k + 1)
            self.time = float(t[-1])
            self.violations += int(out[:, 11].sum())
            self.collisions += int(out[:, 9].sum())
            T = out[:, 0]
            nT = cfg.n * T
            a_star = a / (nu0 * np.sqrt(T / cfg.T0))
            Pk = out[:, 1:5]
            Pc = out[:, 5:9] if cfg.enskog else np.zeros_like(Pk)
            Pstar = (Pk + Pc) / nT[:, None]
            rows = np.column_stack([t, nu0 * t, T, a_star, Pk, Pc, Pstar, out[:, 9], out[:, 10]])
            self.rows.append(rows[:: cfg.record_every])
        self.wall_s += _time.perf_counter() - wall0

    def series(self) -> dict[str, np.ndarray]:
        data = np.concatenate(self.rows) if self.rows else np.zeros((0, len(SERIES)))
        return {name: data[:, i] for i, name in enumerate(SERIES)}


def summarize(run: USFRun, s_start: float) -> dict:
    """Steady-state estimates (block averages over ``s >= s_start``) with standard errors.

    Every reduced quantity is averaged as a per-step ratio (``P*_ij`` per step, ``a*`` per step);
    ``zeta*`` is the ratio of the summed energy loss to the summed ``(3/2) N T nu dt``;
    ``eta* = -<P*_xy>/<a*>`` with the error propagated from the two block errors (conservative:
    their correlation is ignored).  Values are ``{"mean", "stderr", ...}`` dicts.
    """
    from .stats import block_average

    cfg = run.config
    ser = run.series()
    keep = ser["scaled_time"] >= s_start
    if keep.sum() < 64:
        raise ValueError(f"s_start = {s_start!r} leaves {int(keep.sum())} samples; the valid range keeps at least 64 "
                         f"(run to s_end = {cfg.s_end})")
    est = {}
    for name in ("a_star", "P_xx_star", "P_yy_star", "P_zz_star", "P_xy_star"):
        est[name] = block_average(ser[name][keep])
    n1 = block_average(ser["P_xx_star"][keep] - ser["P_yy_star"][keep])
    n2 = block_average(ser["P_yy_star"][keep] - ser["P_zz_star"][keep])
    T_ratio = block_average(ser["T"][keep] / cfg.T0)
    out = {k: e.as_dict() for k, e in est.items()}
    out["N1"] = n1.as_dict()
    out["N2"] = n2.as_dict()
    out["T_over_T0"] = T_ratio.as_dict()
    a_s, pxy = est["a_star"], est["P_xy_star"]
    eta = -pxy.mean / a_s.mean if a_s.mean > 0 else float("nan")
    eta_se = abs(eta) * math.hypot(pxy.stderr / pxy.mean, a_s.stderr / a_s.mean) if a_s.mean > 0 else float("nan")
    out["eta_star"] = {"mean": eta, "stderr": eta_se}
    # cooling rate per nu from the energy lost: zeta = loss / ((3/2) N T dt), so zeta* = zeta / nu(T)
    t = ser["time"]
    dt = np.diff(np.concatenate([[0.0], t]))[keep]
    T = ser["T"][keep]
    nuT = cfg.nu0 * np.sqrt(T / cfg.T0)
    z = block_average(ser["energy_lost"][keep] / (1.5 * cfg.particles * T * dt * nuT))
    out["zeta_star"] = z.as_dict()
    out["samples"] = int(keep.sum())
    out["s_start"] = float(s_start)
    out["violations"] = int(run.violations)
    out["collisions_per_particle"] = 2.0 * run.collisions / cfg.particles
    out["wall_s"] = run.wall_s
    out["meta"] = cfg.as_meta()
    return out
