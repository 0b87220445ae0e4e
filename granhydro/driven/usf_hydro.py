"""The hydrodynamic level's uniform shear flow: an ODE for T in the homogeneous sheared frame.

A scene with ``[drive] kind = "uniform_shear"`` (``domain.dimension = 0``, physical variables)
builds a :class:`USFSimulation`: the one-cell state of :class:`granhydro.solver.Simulation`
(``Q = (n, E)``, ``E = (3/2) n T``) whose right-hand side is the freely cooling one
(:class:`granhydro.solver.model.Model`: ``-(3/2) n zeta T``) plus the viscous heating of the
imposed shear, ``-a P_xy = eta a^2`` with the Navier-Stokes ``P_xy = -eta a`` and eta of eq. (40)
(:func:`granhydro.closures.transport`).  With ``drive.thermostat`` the energy equation is frozen
(T = T0, a Gaussian thermostat).  It runs in the one run loop (:class:`granhydro.run.RunLoop` through ``Simulation.run``) with its
writers; the clock is ``s = nu(n, T0) t`` (``stop.scaled_time``) and the diagnostics CSV gets the
USF columns below.  After the run, ``usf_steady.csv`` (the last state against the steady NS and
kinetic-model values of :mod:`granhydro.driven.usf_theory`) and ``usf_transient.png`` are written.

Diagnostics columns (reduced by ``n T`` and the kinetic model's ``nu(n, T)``): ``T`` (code
units), ``T_over_T0``, ``a_star = a / nu(T)``, ``P_xx, P_yy, P_zz, P_xy`` (code units; NS: the
diagonal is the hydrostatic ``p``), ``P_xx_star ... P_xy_star``, ``eta_star = eta nu / (n T)``,
``N1_star = P*_xx - P*_yy`` and ``N2_star = P*_yy - P*_zz`` (0 at NS order), ``zeta_star``,
``heating`` and ``cooling`` (energy per volume and time).
"""
from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from ..closures import n_from_phi, nu as nu_model, transport
from ..scene import Scene, drive_settings
from ..solver.fixed_clock import FixedClock
from ..solver.simulation import Simulation

__all__ = ["USFSimulation", "USFModel"]


class USFModel:
    """The homogeneous model plus the NS viscous heating ``eta a^2`` (delegates everything else)."""

    def __init__(self, base, shear_rate: float, thermostat: bool):
        self.base = base
        self.shear_rate = float(shear_rate)
        self.thermostat = bool(thermostat)

    def __getattr__(self, name):  # primitives, check, dt_limits, last_check, nvar, ...
        return getattr(self.base, name)

    def rhs(self, Q):
        dQ, rate = self.base.rhs(Q)
        n, _U, _T, tr = self.base.last_check
        if self.thermostat:
            dQ[-1] = 0.0
        else:
            dQ[-1] += tr.eta * self.shear_rate**2
        return dQ, rate


class USFSimulation(FixedClock, Simulation):
    """A homogeneous USF run at the NS level (built by ``Simulation(scene)`` for a driven scene)."""

    def __init__(self, scene: Scene, Q=None, step: int = 0, time: float = 0.0, collisions: float = 0.0):
        self.drive = drive_settings(scene)
        if self.drive is None:
            raise ValueError("USFSimulation needs a scene with a [drive] section (drive.kind = 'uniform_shear')")
        m = scene.material
        self.nu0 = float(nu_model(float(n_from_phi(m.phi)), float(m.T0), m.closure_obj, m.transport_obj))  # the clock's rate
        super().__init__(scene, Q=Q, step=step, time=time, collisions=collisions)
        self.nu_ref = self.nu0
        self.shear_rate = self.drive.shear_rate * self.nu0  # a, code units
        self.model = USFModel(self.model, self.shear_rate, self.drive.thermostat)
        self.model.check(self.Q)

    # clocks: s = nu(n, T0) t, physical variables (FixedClock, rate nu0)

    def progress_text(self) -> str:
        st = self.usf_state()
        return f"coll/p={self.collisions:.3g} dt*={self.last_dt * self.nu0:.3g} T/T0={st['T_over_T0']:.4g} a*={st['a_star']:.4g}"

    # --- observables ----------------------------------------------------------------------------
    def usf_state(self) -> dict:
        n, _U, T = self.model.primitives(self.Q)
        n, T = float(n[0]), float(T[0])
        tr = transport(n, T, self.alpha, self.closure, self.transport)
        a = self.shear_rate
        nT = n * T
        nu = float(tr.nu)
        p, eta = float(tr.p), float(tr.eta)
        heating = 0.0 if self.drive.thermostat else eta * a * a
        cooling = 1.5 * n * float(tr.zeta) * T
        return {"T": T, "T_over_T0": T / self.T_ref, "a_star": a / nu,
                "P_xx": p, "P_yy": p, "P_zz": p, "P_xy": -eta * a,
                "P_xx_star": p / nT, "P_yy_star": p / nT, "P_zz_star": p / nT, "P_xy_star": -eta * a / nT,
                "eta_star": eta * nu / nT, "N1_star": 0.0, "N2_star": 0.0, "zeta_star": float(tr.zeta) / nu,
                "heating": heating, "cooling": cooling}

    def diagnostics(self) -> dict:
        n, _U, T = self.model.primitives(self.Q)
        row = {
            "step": self.step,
            "scaled_time": self.scaled_time,
            "time": self.physical_time,
            "collisions_per_particle": self.collisions,
            "dt_scaled": self.last_dt * self.nu0,
            "mass": float(n[0]),
            "energy": float(self.Q[-1][0]),
            "mean_T": float(T[0]),
        }
        row.update(self.usf_state())
        return row

    def run(self, out=None, **kw) -> dict:
        summary = super().run(out, **kw)
        if out is not None:
            self.write_results(Path(out))
        return summary

    # --- post-run outputs (read only the state and the history) -------------------------------
    def steady_table(self) -> list[dict]:
        from .usf_theory import kinetic_model_steady, navier_stokes_steady

        m = self.scene.material
        st = self.usf_state()
        rows = [{"source": "run (NS ODE, final state)", "a_star": st["a_star"], "T": st["T"],
                 "P_xx_star": st["P_xx_star"], "P_yy_star": st["P_yy_star"], "P_zz_star": st["P_zz_star"],
                 "P_xy_star": st["P_xy_star"], "eta_star": st["eta_star"], "N1_star": 0.0, "N2_star": 0.0}]
        if m.alpha < 1.0 and not self.drive.thermostat:
            for th in (navier_stokes_steady(m.alpha, m.phi, m.closure_obj), kinetic_model_steady(m.alpha, m.phi, m.closure_obj)):
                P = th.P_star
                label = f"theory: {th.level.value} steady" + (  # usf_theory is the kinetic model's (its nu, its NS)
                    "" if m.transport == "kinetic_model" else " (kinetic-model coefficients; a*, eta* in its nu)")
                rows.append({"source": label, "a_star": th.a_star,
                             "T": th.temperature(self.shear_rate), "P_xx_star": P[0, 0], "P_yy_star": P[1, 1],
                             "P_zz_star": P[2, 2], "P_xy_star": P[0, 1], "eta_star": th.eta_star,
                             "N1_star": th.N1, "N2_star": th.N2})
        return rows

    def write_results(self, out: Path) -> None:
        from ..output.atomic import atomic_path, atomic_write_text

        m = self.scene.material
        rows = self.steady_table()
        buf = io.StringIO()
        buf.write(f"# uniform shear flow, alpha = {m.alpha}, phi = {m.phi}, closure = {self.closure.name}, "
                  f"shear rate a = {self.shear_rate:.8g} (a* = {self.drive.shear_rate} at T0 = {self.T_ref}), "
                  f"thermostat = {self.drive.thermostat}, transport = {m.transport}, nu0 = nu(n, T0) = {self.nu0:.8g}\n")
        buf.write("# units: m = sigma = k_B = 1; T in code units; P* = P / (n T); a* = a / nu(n, T) "
                  f"(nu of the {m.transport} transport set); eta* = -P*_xy / a*; N1* = P*_xx - P*_yy, "
                  "N2* = P*_yy - P*_zz\n")
        w = csv.DictWriter(buf, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.10g}" if isinstance(v, float) else v) for k, v in r.items()})
        atomic_write_text(out / "usf_steady.csv", buf.getvalue())
        try:
            import matplotlib
        except ImportError:  # pragma: no cover - matplotlib is a base dependency of the plots
            return
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        h = self.history_columns()
        s = np.asarray(h["scaled_time"])
        fig, ax = plt.subplots(1, 2, figsize=(9, 3.5))
        ax[0].plot(s, h["T_over_T0"], label="NS ODE (this run)")
        ax[1].plot(s, h["a_star"], label="NS ODE (this run)")
        if m.alpha < 1.0 and not self.drive.thermostat:
            from .usf_theory import transient

            tr = transient("kinetic_model", m.alpha, m.phi, m.closure_obj, self.drive.shear_rate, self.T_ref,
                           s_end=max(float(s[-1]), 1e-9))
            ax[0].plot(tr["s"], tr["T"] / self.T_ref, "--", label="kinetic model (moment ODEs)")
            ax[1].plot(tr["s"], tr["a_star"], "--", label="kinetic model (moment ODEs)")
            for th, ls in ((rows[1], ":"), (rows[2], "-.")):
                ax[1].axhline(th["a_star"], color="0.5", ls=ls, lw=0.8)
        ax[0].set_ylabel("T / T0")
        ax[1].set_ylabel("a* = a / nu(T)")
        for a_ in ax:
            a_.set_xlabel("s = nu(n, T0) t")
            a_.legend(fontsize=8)
        fig.suptitle(f"USF transient: alpha = {m.alpha}, phi = {m.phi} ({self.closure.name})", fontsize=10)
        fig.tight_layout()
        with atomic_path(out / "usf_transient.png") as tmp:
            fig.savefig(tmp, format="png", dpi=100)
        plt.close(fig)
