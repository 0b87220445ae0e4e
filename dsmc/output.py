"""Writers for HCS runs: CSV time series, speed distribution, summary, plots (the state is the run's checkpoint).

Writers only read the simulation; every file is written atomically
(``granhydro.output``) and records alpha, phi, the closure, units and scales.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from granhydro.output import atomic_path, atomic_write_text, run_metadata, write_csv

from .analysis import HCSStatistics, analyse, speed_distribution
from .hcs import MAXWELL_TAIL, HCSRun
from .stats import MIN_SAMPLES, block_average

__all__ = ["FILES", "metadata", "timeseries_columns", "write_all", "write_partial", "write_plots"]

FILES = {
    "timeseries": "hcs_timeseries.csv",
    "distribution": "hcs_distribution.csv",
    "summary": "hcs_summary.json",
    "temperature_plot": "hcs_temperature.png",
    "distribution_plot": "hcs_distribution.png",
}


def metadata(sim: HCSRun, stats: HCSStatistics | None = None) -> dict:
    from .compiled import kernel_meta

    cfg = sim.config
    extra = {
        "scene": "homogeneous cooling state: the 0D scene of the DSMC engine (no grid)",
        "particles": cfg.particles,
        "step_collisions_per_particle": cfg.step,
        "seed": cfg.seed,
        "init": cfg.init.value,
        "scheme": sim.engine.scheme.value,
        "kernel": sim.kernel.value,
        **kernel_meta(sim.kernel.value),
        "chi": cfg.chi,
        "time": "physical time t in sigma*sqrt(m/T0), T0 = 1",
        "T": "granular temperature in units of T0",
        "majorant_violations": sim.counters.violations,
    }
    if stats is not None:
        extra["scaling_regime_from_collisions_per_particle"] = stats.transient
        extra["scaling_regime_auto"] = stats.transient_auto
        extra["errors"] = "block averaging (Flyvbjerg-Petersen) over the scaling regime"
    return run_metadata(cfg.alpha, cfg.phi, cfg.closure, **extra)


def timeseries_columns(sim: HCSRun, stats: HCSStatistics) -> dict[str, np.ndarray]:
    """Per-sample columns; running a2 mean and standard error over the scaling regime so far."""
    ser = sim.series()
    C = ser["collisions_per_particle"]
    inside = C >= stats.transient
    run_mean = np.full(C.size, np.nan)
    run_se = np.full(C.size, np.nan)
    idx = np.flatnonzero(inside)
    a2 = ser["a2"]
    start = idx[MIN_SAMPLES - 1:]  # rows with enough samples for a blocked error (NaN before)
    # evaluate the running error on at most ~400 rows (blocking is O(n) per row)
    rows = start if start.size <= 400 else start[np.unique(np.linspace(0, start.size - 1, 400).astype(int))]
    for r in rows:
        e = block_average(a2[idx[0] : r + 1])
        run_mean[r], run_se[r] = e.mean, e.stderr
    log10_T = ser["log_T"] / math.log(10.0)
    return {
        "time": ser["time"],
        "collisions_per_particle": C,
        "T": np.exp(ser["log_T"]),
        "log10_T": log10_T,
        "a2": a2,
        "a2_running_mean": run_mean,
        "a2_running_stderr": run_se,
        "tail_ratio": ser["tail"] / MAXWELL_TAIL,
        "scaling_regime": inside.astype(int),
    }


def write_plots(sim: HCSRun, stats: HCSStatistics, dist: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from granhydro.hcs import HCS

    cfg = sim.config
    ser = sim.series()
    h = HCS(alpha=cfg.alpha, phi=cfg.phi, closure=cfg.closure)
    t = ser["time"]
    fig, ax = plt.subplots(figsize=(6, 4.2))
    ax.loglog(1.0 + t / h.t0 if math.isfinite(h.t0) else 1.0 + t, np.exp(ser["log_T"]), "k.", ms=3, label="DSMC")
    if math.isfinite(h.t0):
        x = 1.0 + t / h.t0
        ax.loglog(x, h.temperature(t), "C0-", label="Haff, Enskog Maxwellian rate")
        z = (1.0 + 3.0 * stats.a2.mean / 16.0)
        ax.loglog(x, 1.0 / (1.0 + z * t / h.t0) ** 2, "C3--", label=f"Haff x (1 + 3 a2/16), a2 = {stats.a2.mean:.4f}")
        ax.set_xlabel("1 + t / t0")
    else:
        ax.set_xlabel("1 + t")
    ax.set_ylabel("T / T0")
    ax.set_title(f"HCS, alpha = {cfg.alpha}, phi = {cfg.phi}, N = {cfg.particles}")
    ax.legend()
    fig.tight_layout()
    with atomic_path(out / FILES["temperature_plot"]) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6, 6.5), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    c = dist["c"]
    ok = dist["phi"] > 0
    ax1.semilogy(c, dist["maxwellian"], "C0-", label="Maxwellian")
    ax1.semilogy(c, np.abs(dist["first_sonine"]), "C3--", label=f"first Sonine, a2 = {stats.a2.mean:.4f}")
    ax1.errorbar(c[ok], dist["phi"][ok], yerr=dist["phi_stderr"][ok], fmt="k.", ms=3, label="DSMC")
    ax1.set_ylabel(r"scaled distribution $f^*(c)$,  $\int f^* d^3c = 1$")
    ax1.legend()
    ax1.set_title(f"scaled distribution, alpha = {cfg.alpha}")
    r = dist["phi"] / dist["maxwellian"]
    ax2.errorbar(c[ok], r[ok], yerr=(dist["phi_stderr"] / dist["maxwellian"])[ok], fmt="k.", ms=3)
    ax2.plot(c, dist["first_sonine"] / dist["maxwellian"], "C3--")
    ax2.axhline(1.0, color="C0")
    ax2.set_ylim(0.5, 2.0)
    ax2.set_xlabel("c = |V| / v0")
    ax2.set_ylabel(r"$f^*(c)$ / Maxwellian")
    fig.tight_layout()
    with atomic_path(out / FILES["distribution_plot"]) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)


def write_all(sim: HCSRun, out: Path, transient: float | None = None, plots: bool = True) -> HCSStatistics:
    """Analyse and write every output of a run into ``out``; returns the statistics."""
    out = Path(out)
    stats = analyse(sim, transient)
    meta = metadata(sim, stats)
    write_csv(out / FILES["timeseries"], timeseries_columns(sim, stats), meta)
    dist = speed_distribution(sim, stats)
    write_csv(out / FILES["distribution"], dist, {**meta, "distribution": "column phi: measured scaled distribution of c = |V|/v0, int phi d^3c = 1"})
    summary = {"metadata": meta, "config": sim.config.as_meta(), "statistics": stats.as_dict(),
               "steps": sim.steps, "collisions": sim.collisions}
    atomic_write_text(out / FILES["summary"], json.dumps(summary, indent=2, default=float) + "\n")
    if plots:
        write_plots(sim, stats, dist, out)
    return stats


def write_partial(sim: HCSRun, out: Path, transient: float | None = None) -> str:
    """What an interrupted run can write: everything (no plots) if its regime has enough samples for the
    statistics, else the raw time series (the last state is the run's checkpoint).  Returns a description
    of what was written."""
    out = Path(out)
    try:
        write_all(sim, out, transient, plots=False)
        return "outputs without plots"
    except ValueError:  # too short for the statistics
        pass
    ser = sim.series()
    cols = {"time": ser["time"], "collisions_per_particle": ser["collisions_per_particle"], "T": np.exp(ser["log_T"]),
            "a2": ser["a2"], "tail_ratio": ser["tail"] / MAXWELL_TAIL}
    write_csv(out / FILES["timeseries"], cols, {**metadata(sim), "statistics": "none: interrupted before the "
                                                "scaling regime held enough samples"})
    return f"{FILES['timeseries']} (no statistics yet)"
