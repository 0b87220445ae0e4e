"""``granhydro compare`` for a uniform-shear scene: every level side by side, with error bars.

Called by :mod:`granhydro.commands.compare` for a scene with ``[drive] kind = "uniform_shear"``.
The levels, all on the same scene (alpha, phi, closure, T0, ``drive.shear_rate`` a* at T0,
``stop.scaled_time``):

* ``navier_stokes``: the hydro level's run (the NS ODE for T in the one run loop, OUT/hydro);
* ``kinetic_model``: the kinetic model's exact moment equations from the Maxwellian (transient) and
  its algebraic steady state (:mod:`granhydro.driven.usf_theory`);
* ``kinetic_dvm`` (``--kinetic``): the kinetic level's discrete-velocity run (OUT/kinetic, dilute:
  its kinetic pressure tensor is the whole tensor only there);
* ``grad``: Grad's published solution of the Boltzmann equation (dilute) or Grad's method for the
  Enskog equation evaluated by quadrature (dense; steady, :mod:`granhydro.driven.usf_grad`);
* ``dsmc``: ``dsmc usf`` (Boltzmann or Enskog, :mod:`dsmc.usf`), ``dsmc.replicas`` replicas with
  seeds ``seed, seed + 1, ...``.  Steady values: block averages over ``s >= s_end / 5`` per
  replica, combined over replicas (standard error ``sqrt(sum se_k^2) / R``); T(s): the replica mean
  with the standard error of the mean over replicas (R >= 2).

Outputs in OUT: ``usf_compare.csv`` (one row per quantity: a*, T/T0, P*_xx, P*_yy, P*_zz, P*_xy,
eta*, N1*, N2*, zeta*; one column per level and ``dsmc_stderr``), ``usf_transient.csv`` (T/T0 and
a* against s for every level on one grid), ``usf_compare.png`` (T(s), a*(s), the reduced stresses
per level) and the printed table.  Units: code units m = sigma = k_B = 1; s = nu(n, T0) t;
a* = a / nu(n, T) and P* = P / (n T) with the kinetic model's nu (c = 1.016).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

QUANTITIES = ("a_star", "T_over_T0", "P_xx_star", "P_yy_star", "P_zz_star", "P_xy_star", "eta_star", "N1", "N2",
              "zeta_star")
LEVELS = ("navier_stokes", "kinetic_model", "kinetic_dvm", "grad", "dsmc")

__all__ = ["run_usf_compare", "dsmc_levels", "combine_replicas", "QUANTITIES"]


def _steady_row(th, T_over_T0) -> dict:
    P = th.P_star
    return {"a_star": th.a_star, "T_over_T0": T_over_T0, "P_xx_star": float(P[0, 0]), "P_yy_star": float(P[1, 1]),
            "P_zz_star": float(P[2, 2]), "P_xy_star": float(P[0, 1]), "eta_star": th.eta_star, "N1": th.N1,
            "N2": th.N2, "zeta_star": th.zeta_star}


def combine_replicas(summaries: list[dict]) -> dict:
    """Mean over replicas of each steady estimate; standard error ``sqrt(sum se_k^2) / R``."""
    R = len(summaries)
    out = {}
    for q in QUANTITIES:
        key = "T_over_T0" if q == "T_over_T0" else q
        m = np.array([s[key]["mean"] for s in summaries], float)
        se = np.array([s[key]["stderr"] for s in summaries], float)
        out[q] = (float(m.mean()), float(math.sqrt(np.sum(se * se)) / R))
    return out


def dsmc_levels(cfg, replicas: int, s_start: float, grid: np.ndarray, progress=None):
    """Run ``replicas`` DSMC USF replicas; returns (combined steady, per-replica summaries, T and a* on ``grid``)."""
    from dataclasses import replace

    from dsmc.usf import USFRun, summarize

    sums, Ts, As = [], [], []
    for k in range(replicas):
        run = USFRun(replace(cfg, seed=cfg.seed + k))
        run.run()
        sums.append(summarize(run, s_start))
        ser = run.series()
        s = np.concatenate([[0.0], ser["scaled_time"]])
        Ts.append(np.interp(grid, s, np.concatenate([[1.0], ser["T"] / cfg.T0])))
        As.append(np.interp(grid, s, np.concatenate([[cfg.shear_rate], ser["a_star"]])))
        if progress is not None:
            progress(k + 1, replicas, sums[-1])
    Ts, As = np.array(Ts), np.array(As)
    R = len(sums)
    err = (lambda a: a.std(axis=0, ddof=1) / math.sqrt(R)) if R > 1 else (lambda a: np.full(a.shape[1], np.nan))
    return combine_replicas(sums), sums, {"T": Ts.mean(axis=0), "T_se": err(Ts), "a": As.mean(axis=0), "a_se": err(As)}


def run_usf_compare(scene, args) -> int:
    from dsmc.commands.usf import config_from_scene

    from ..cliutil import EXIT_RUN_FAILED, UsageError
    from ..output import OutdirInUse, run_metadata, write_csv
    from ..scene import SceneError, drive_settings
    from ..solver import Simulation, SimulationError
    from .usf_theory import kinetic_model_steady, navier_stokes_steady, transient

    drive = drive_settings(scene)
    m = scene.material
    out = Path(args.out or (scene.output.dir + "-compare"))
    if out.exists() and any(out.iterdir()) and not args.force:
        raise UsageError(f"{out} is not empty; use --force to overwrite")
    try:
        cfg = config_from_scene(scene)
    except (SceneError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    from dataclasses import replace

    if args.particles is not None:
        try:
            cfg = replace(cfg, particles=int(args.particles))
        except ValueError as exc:
            raise UsageError(f"--particles: {exc}") from None
    replicas = int(args.replicas if args.replicas is not None else scene.dsmc.replicas)
    if replicas < 1:
        raise UsageError(f"--replicas = {replicas} is outside the valid range 1 <= replicas")
    dilute = not cfg.enskog
    if getattr(args, "kinetic", False) and not dilute:
        raise UsageError(f"--kinetic with material.closure = {m.closure!r}: the kinetic level's USF pressure tensor is "
                         "its kinetic part only; valid: a dilute (boltzmann) scene, or leave out --kinetic")
    if drive.thermostat:
        raise UsageError("drive.thermostat = true: compare runs the free steady USF (alpha < 1, no thermostat); "
                         "valid: drive.thermostat = false")
    if m.alpha >= 1.0:
        raise UsageError(f"material.alpha = {m.alpha}: the elastic gas has no steady USF; valid: alpha < 1")
    if m.transport != "kinetic_model":
        raise UsageError(f"material.transport = {m.transport!r}: the compare's theory columns (the kinetic model, Grad) "
                         "reduce a*, P* and zeta* with the kinetic model's nu; valid: material.transport = "
                         "'kinetic_model' (granhydro run and dsmc usf take either set)")
    s_end = cfg.s_end
    s_start = s_end / 5.0
    progress = not args.no_progress and scene.output.progress
    grid = np.linspace(0.0, s_end, 301)
    cols: dict[str, dict] = {}
    curves: dict[str, dict] = {}
    try:
        sim = Simulation(scene)
        hsum = sim.run(out=out / "hydro", progress=progress, force=True)
        H = {k: np.asarray(v, float) for k, v in sim.history_columns().items()}
        st = sim.usf_state()
        cols["navier_stokes"] = {q: (st[q] if q in st else float("nan")) for q in QUANTITIES}
        cols["navier_stokes"]["N1"], cols["navier_stokes"]["N2"] = st["N1_star"], st["N2_star"]
        curves["navier_stokes"] = {"T": np.interp(grid, H["scaled_time"], H["T_over_T0"]),
                                   "a": np.interp(grid, H["scaled_time"], H["a_star"])}
        if getattr(args, "kinetic", False):
            from ..kinetic import KineticSimulation

            ksim = KineticSimulation(scene)
            ksim.run(out=out / "kinetic", progress=progress, force=True)
            K = {k: np.asarray(v, float) for k, v in ksim.history_columns().items()}
            Pk = {q: float(K[q][-1]) for q in ("P_xx_star", "P_yy_star", "P_zz_star", "P_xy_star")}
            a_k = float(K["a_star"][-1])
            cols["kinetic_dvm"] = {"a_star": a_k, "T_over_T0": float(K["mean_T"][-1] / m.T0), **Pk,
                                   "eta_star": -Pk["P_xy_star"] / a_k, "N1": Pk["P_xx_star"] - Pk["P_yy_star"],
                                   "N2": Pk["P_yy_star"] - Pk["P_zz_star"], "zeta_star": float("nan")}
            curves["kinetic_dvm"] = {"T": np.interp(grid, K["scaled_time"], K["mean_T"] / m.T0),
                                     "a": np.interp(grid, K["scaled_time"], K["a_star"])}
        D, dsums, dcurve = dsmc_levels(cfg, replicas, s_start, grid)
    except (OutdirInUse, SceneError) as exc:
        raise UsageError(str(exc)) from None
    except (SimulationError, ValueError) as exc:
        import sys

        print(f"granhydro compare: error: {exc}", file=sys.stderr)
        return EXIT_RUN_FAILED
    tr = transient("kinetic_model", m.alpha, m.phi, m.closure_obj, drive.shear_rate, m.T0, s_end=s_end, samples=301)
    model = kinetic_model_steady(m.alpha, m.phi, m.closure_obj)
    cols["kinetic_model"] = _steady_row(model, (drive.shear_rate / model.a_star) ** 2)
    curves["kinetic_model"] = {"T": np.interp(grid, tr["s"], tr["T"] / m.T0), "a": np.interp(grid, tr["s"], tr["a_star"])}
    ns_th = navier_stokes_steady(m.alpha, m.phi, m.closure_obj)
    from .usf_grad import grad_enskog, grad_steady

    g = grad_steady(m.alpha) if dilute else grad_enskog(m.alpha, m.phi, m.closure_obj)
    cols["grad"] = _steady_row(g, (drive.shear_rate / g.a_star) ** 2)
    cols["dsmc"] = {q: D[q][0] for q in QUANTITIES}
    curves["dsmc"] = dcurve
    levels = [lv for lv in LEVELS if lv in cols]
    table = {"quantity": list(QUANTITIES)}
    for lv in levels:
        table[lv] = [cols[lv][q] for q in QUANTITIES]
    table["dsmc_stderr"] = [D[q][1] for q in QUANTITIES]
    table["navier_stokes_theory"] = [_steady_row(ns_th, (drive.shear_rate / ns_th.a_star) ** 2)[q] for q in QUANTITIES]
    meta = run_metadata(m.alpha, m.phi, m.closure_obj, T0=m.T0, transport=m.transport_obj, hcs_cooling=False,
                        scene="uniform_shear",
                        shear_rate_star0=drive.shear_rate,
                        replicas=replicas, particles=cfg.particles, scheme="enskog" if cfg.enskog else "boltzmann",
                        s_end=s_end, steady_average="s >= " + f"{s_start:g}",
                        units="m = sigma = k_B = 1; s = nu(n, T0) t; a* = a / nu(n, T); P* = P / (n T); nu of the "
                              "kinetic model (c = 1.016)",
                        dsmc_stderr="block averages per replica, sqrt(sum se^2) / R over replicas",
                        grad="Grad: the Boltzmann solution (dilute) or Grad's method for the Enskog equation (dense), docs/theory.md 7.4")
    write_csv(out / "usf_compare.csv", table, meta)
    trans = {"s": grid}
    for lv in levels:
        if lv in curves:
            trans[f"T_over_T0_{lv}"] = curves[lv]["T"]
            trans[f"a_star_{lv}"] = curves[lv]["a"]
    trans["T_over_T0_dsmc_stderr"] = dcurve["T_se"]
    trans["a_star_dsmc_stderr"] = dcurve["a_se"]
    write_csv(out / "usf_transient.csv", trans, meta)
    _plot(out / "usf_compare.png", scene, grid, curves, cols, D, levels, s_start)
    print(f"granhydro compare (uniform shear): alpha = {m.alpha}, phi = {m.phi} ({m.closure}), a*(T0) = "
          f"{drive.shear_rate}, s = {s_end:g}; hydro {hsum['steps']} steps, dsmc {replicas} x {cfg.particles} "
          f"particles ({'Enskog' if cfg.enskog else 'Boltzmann'}); steady averages over s >= {s_start:g}; outputs in {out}")
    head = f"  {'quantity':10s}" + "".join(f" {lv:>14s}" for lv in levels) + f" {'dsmc_stderr':>12s}"
    print(head)
    for i, q in enumerate(QUANTITIES):
        print(f"  {q:10s}" + "".join(f" {table[lv][i]:14.5f}" for lv in levels) + f" {table['dsmc_stderr'][i]:12.5f}")
    return 0


_STYLE = {"navier_stokes": ("C2", ":"), "kinetic_model": ("C0", "--"), "kinetic_dvm": ("C1", "-."),
          "grad": ("k", "-"), "dsmc": ("C3", "-")}


def _plot(path, scene, grid, curves, cols, D, levels, s_start) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..output.atomic import atomic_path

    m = scene.material
    fig, ax = plt.subplots(1, 4, figsize=(18, 4))
    for lv in levels:
        if lv not in curves:
            continue
        c, ls = _STYLE[lv]
        ax[0].plot(grid, curves[lv]["T"], color=c, ls=ls, label=lv)
        ax[1].plot(grid, curves[lv]["a"], color=c, ls=ls, label=lv)
    d = curves["dsmc"]
    if np.all(np.isfinite(d["T_se"])):
        ax[0].fill_between(grid, d["T"] - 2 * d["T_se"], d["T"] + 2 * d["T_se"], color="C3", alpha=0.25, lw=0)
        ax[1].fill_between(grid, d["a"] - 2 * d["a_se"], d["a"] + 2 * d["a_se"], color="C3", alpha=0.25, lw=0)
    if "grad" in cols:
        ax[1].axhline(cols["grad"]["a_star"], color="k", lw=0.8, label="grad (steady)")
    for a_ in ax[:2]:
        a_.axvline(s_start, color="0.6", lw=0.6)
        a_.set_xlabel("s = nu(n, T0) t")
    ax[0].set_ylabel("T / T0")
    ax[1].set_ylabel("a* = a / nu(T)")
    ax[0].legend(fontsize=7)
    qs = ("P_xx_star", "P_yy_star", "P_zz_star", "P_xy_star", "N1", "N2")
    x = np.arange(len(qs))
    w = 0.8 / len(levels)
    for k, lv in enumerate(levels):
        c, _ = _STYLE[lv]
        y = [cols[lv][q] for q in qs]
        e = [D[q][1] for q in qs] if lv == "dsmc" else None
        ax[2].errorbar(x + (k - (len(levels) - 1) / 2) * w, y, yerr=e, fmt="o", color=c, ms=4, capsize=2, label=lv)
    labels = ["P*xx", "P*yy", "P*zz", "P*xy", "N1*", "N2*"]
    ax[2].set_xticks(x, labels)
    ax[2].axhline(0.0, color="0.7", lw=0.6)
    ax[2].set_ylabel("steady reduced stress")
    ax[2].legend(fontsize=7)
    # the same, as differences from the DSMC (its 2-standard-error band in grey)
    qd = ("a_star",) + qs + ("eta_star",)
    xd = np.arange(len(qd))
    se = np.array([D[q][1] for q in qd])
    ax[3].bar(xd, 4 * se, bottom=-2 * se, width=0.8, color="0.85", label="DSMC +- 2 se")
    others = [lv for lv in levels if lv != "dsmc"]
    wd = 0.8 / max(1, len(others))
    for k, lv in enumerate(others):
        c, _ = _STYLE[lv]
        ax[3].plot(xd + (k - (len(others) - 1) / 2) * wd, [cols[lv][q] - cols["dsmc"][q] for q in qd], "o", color=c,
                   ms=4, label=lv)
    ax[3].set_xticks(xd, ["a*"] + labels + ["eta*"])
    ax[3].axhline(0.0, color="C3", lw=0.8)
    ax[3].set_ylabel("level - DSMC (steady)")
    ax[3].legend(fontsize=7)
    fig.suptitle(f"Uniform shear flow, alpha = {m.alpha}, phi = {m.phi} ({m.closure}): every level "
                 "(DSMC band: 2 standard errors over replicas)", fontsize=10)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)
