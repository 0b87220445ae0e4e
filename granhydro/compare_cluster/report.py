"""The cluster compare's outputs (writers only read the results): CSVs, PNGs and the printed table.

* ``compare_clusters.csv``: one row per quantity (``shear_rate``, ``density_rate`` (the heat mode's response
  to its initial amplitude), ``density_rate_energy`` (the heat-mode energy fit, biased up by the DSMC's noise
  feed: docs/clusters.md): amplitude rates lambda in units nu_H at ``k1``; ``doubling_time``: ``s_2`` in
  1/nu_H) with the columns
  ``linear_theory, hydro, hydro_stderr, dsmc, dsmc_stderr, dsmc_vs_theory_rel, dsmc_vs_theory_se,
  linear_theory_cell_viscosity, dsmc_vs_theory_cell_se, dsmc_vs_hydro_se, paired_diff,
  paired_diff_stderr`` (standard errors over replicas; ``linear_theory_cell_viscosity``: the shear
  rate with the viscosity bias expected at the DSMC's collision-cell size);
* ``compare_clusters_replicas.csv``: per replica its seed, both doubling times and the paired difference;
* ``compare_clusters_series.csv``: per code, replica and sample time ``S1, H1, H1x, E_perp1, max_phi_coarse``;
* ``compare_clusters.png``: ``E_perp1``, the heat response ``H1x`` and (faint) the heat energy ``H1`` (replica
  means, DSMC error bars) against ``s`` with the fits and the linear-theory slopes, and ``max phi_coarse`` with
  the doubling level and times;
* ``compare_T.png``, ``compare_fields.png``: as the other compare (granhydro.commands.compare),
  the fields of replica pair 0 at the last time both have.

Every file records alpha, phi, the closure, the transport set, the units and the scales
(:func:`granhydro.output.run_metadata`) and the settings of the comparison.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

__all__ = ["write_report", "write_tables", "mode_figure", "table_lines", "quantity_rows", "metadata", "read_series"]

QUANTITIES = ("shear_rate", "density_rate", "density_rate_energy", "doubling_time")
#: the series columns of compare_clusters_series.csv (H1x: absent in folders written before it existed)
SERIES = ("scaled_time", "S1", "H1", "H1x", "E_perp1", "max_phi_coarse")
COLORS = {"hydro": "C0", "dsmc": "C3"}


def metadata(res) -> dict:
    from ..output import run_metadata

    sc, st = res["scene"], res["settings"]
    m = sc.material
    shape = sc.domain.shape()
    return run_metadata(
        m.alpha, m.phi, m.closure_obj, T0=m.T0, transport=m.transport_obj, replicas=res["replicas"],
        particles=res["particles"], cells=" x ".join(map(str, shape)),
        box_sigma=" x ".join(f"{L:.6g}" for L in sc.box_sigma()), k1_sigma=res["k1"], k1_l=res["k1_l"],
        coarse_cells=f"{res['coarse']} per side (blocks of {st.coarse_block} x {st.coarse_block} cells)",
        fit_window_s=f"[{st.s_from:.4g}, {res['s_lin']:.6g}] (ends where u1 reaches {st.u_linear:g} v0_H; "
                     "shear_rate, density_rate_energy)",
        heat_fit_window_s=f"[{st.heat_s_from:.4g}, {res['s_lin_heat']:.6g}] (ends where u1 reaches "
                          f"{st.heat_u_linear:g} v0_H; density_rate)",
        rates="amplitude rates lambda per unit scaled time s (units nu_H): energies ln <E>(s) = const + 2 lambda s "
              "(shear_rate, density_rate_energy); the heat-mode response ln <H1x>(s) = const + lambda s "
              "(density_rate); jackknife over replicas",
        doubling=f"first s with max phi_coarse >= {st.doubling:g} x phi; mean and std/sqrt(R) over replicas",
        initial_noise="hydro twin r starts from the cell sums of DSMC replica r's initial particles",
        dsmc_scheme=res.get("dsmc_scheme", ""), dsmc_kernel=res.get("dsmc_kernel", ""),
        collision_cell_over_l=res["cell"]["cell_over_l"], expected_viscosity_bias=res["cell"]["viscosity_bias"],
        collision_cells=_cells_text(res),
        linear_theory_cell_viscosity="shear rate with the viscosity raised by expected_viscosity_bias "
                                     "(the DSMC's collision cells, docs/accuracy.md)",
    )


def _cells_text(res) -> str:
    """The DSMC's collision cells: the subdivision at the mean density (what ``collision_cell_over_l`` is of) and,
    for a finished run, the range its replicas used (automatic cells may refine where the density rises)."""
    c = res["cell"]
    used = res.get("dsmc_subcells_used")
    text = f"subcells {c['subcells']} at the mean density"
    if used is not None:
        text += f"; used {used[0]}" + ("" if used[0] == used[1] else f"-{used[1]}") + " (the DSMC rows' subcells)"
    return text


def quantity_rows(res):
    """``{quantity: dict of the columns}``."""
    out = {}
    th = res["theory"]
    for q, mode in (("shear_rate", "shear"), ("density_rate", "density"), ("density_rate_energy", "density_energy")):
        h, d = res["fits"][(mode, "hydro")], res["fits"][(mode, "dsmc")]
        hv, he = (h.rate, h.stderr) if h is not None else (math.nan, math.nan)
        dv, de = (d.rate, d.stderr) if d is not None else (math.nan, math.nan)
        pd, pe = res["paired"][mode]
        t = th[mode]
        tc = th.get(f"{mode}_cell", math.nan)
        out[q] = dict(linear_theory=t, hydro=hv, hydro_stderr=he, dsmc=dv, dsmc_stderr=de,
                      dsmc_vs_theory_rel=(dv - t) / abs(t), dsmc_vs_theory_se=(dv - t) / de if de > 0 else math.nan,
                      linear_theory_cell_viscosity=tc,
                      dsmc_vs_theory_cell_se=(dv - tc) / de if de > 0 and math.isfinite(tc) else math.nan,
                      dsmc_vs_hydro_se=(dv - hv) / math.hypot(de, he) if math.hypot(de, he) > 0 else math.nan,
                      paired_diff=pd, paired_diff_stderr=pe)
    h, d, p = res["doubling"]["hydro"], res["doubling"]["dsmc"], res["paired"]["doubling"]
    se = math.hypot(d.stderr, h.stderr)
    out["doubling_time"] = dict(linear_theory=math.nan, hydro=h.mean, hydro_stderr=h.stderr, dsmc=d.mean,
                                dsmc_stderr=d.stderr, dsmc_vs_theory_rel=math.nan, dsmc_vs_theory_se=math.nan,
                                linear_theory_cell_viscosity=math.nan, dsmc_vs_theory_cell_se=math.nan,
                                dsmc_vs_hydro_se=(d.mean - h.mean) / se if se > 0 else math.nan,
                                paired_diff=p.mean, paired_diff_stderr=p.stderr)
    return out


def _pm(v, e, digits=4):
    if not math.isfinite(v):
        return "-"
    return f"{v:.{digits}g} +- {e:.2g}" if math.isfinite(e) else f"{v:.{digits}g}"


def table_lines(res) -> list[str]:
    """The printed comparison (one header, one line per quantity, then the notes)."""
    sc = res["scene"]
    shape = sc.domain.shape()
    L = sc.box_sigma()
    rows = quantity_rows(res)
    head = (f"cluster compare: {shape[0]} x {shape[1]} cells, box {L[0]:.4g} x {L[1]:.4g} sigma, alpha = "
            f"{sc.material.alpha:g}, phi = {sc.material.phi:g}, {sc.material.closure}, {sc.material.transport}; "
            f"{res['replicas']} replicas x {res['particles']} particles; k1 l = {res['k1_l']:.4g}; "
            f"fit window s = [{res['settings'].s_from:.4g}, {res['s_lin']:.4g}] (heat response: "
            f"[{res['settings'].heat_s_from:.4g}, {res['s_lin_heat']:.4g}])")
    lines = [head, f"{'quantity':<28}{'linear theory':>14}{'hydro twins':>22}{'DSMC':>22}{'DSMC-theory':>20}"
                   f"{'DSMC-hydro':>12}{'paired DSMC-hydro':>24}"]
    names = {"shear_rate": "shear rate lambda_perp(k1)", "density_rate": "heat rate lambda_h(k1)",
             "density_rate_energy": "  heat, energy fit (biased)",
             "doubling_time": f"s at max phi_c = {res['settings'].doubling:g} phi"}
    for q in QUANTITIES:
        r = rows[q]
        t = f"{r['linear_theory']:.5g}" if math.isfinite(r["linear_theory"]) else "-"
        dt = (f"{100 * r['dsmc_vs_theory_rel']:+.1f} % ({r['dsmc_vs_theory_se']:+.1f} se)"
              if math.isfinite(r["dsmc_vs_theory_rel"]) else "-")
        dh = f"{r['dsmc_vs_hydro_se']:+.1f} se" if math.isfinite(r["dsmc_vs_hydro_se"]) else "-"
        lines.append(f"{names[q]:<28}{t:>14}{_pm(r['hydro'], r['hydro_stderr']):>22}{_pm(r['dsmc'], r['dsmc_stderr']):>22}"
                     f"{dt:>20}{dh:>12}{_pm(r['paired_diff'], r['paired_diff_stderr'], 3):>24}")
    c = res["cell"]
    lines.append(f"DSMC collision cells {c['cell_over_l']:.3g} l: viscosity expected {100 * c['viscosity_bias']:+.0f} % "
                 f"(docs/accuracy.md), shear rate then {rows['shear_rate']['linear_theory_cell_viscosity']:.5g} "
                 f"(DSMC {rows['shear_rate']['dsmc_vs_theory_cell_se']:+.1f} se from it)")
    lines += [f"note: {n}" for n in res["notes"]]
    return lines


def read_series(path) -> tuple[list, list]:
    """``(hydro rows, dsmc rows)`` per replica from a ``compare_clusters_series.csv`` (what :func:`compare.analyse` takes)."""
    from ..output import read_csv

    cols, _ = read_csv(path)
    keys = tuple(k for k in SERIES if k in cols)
    out = {"hydro": {}, "dsmc": {}}
    for i, code in enumerate(cols["code"]):
        out[str(code)].setdefault(int(cols["replica"][i]), []).append({k: float(cols[k][i]) for k in keys})
    return tuple([out[c][r] for r in sorted(out[c])] for c in ("hydro", "dsmc"))


def write_report(out: Path, res) -> None:
    """Every output: the CSVs (:func:`write_tables`), compare_clusters.png and the replica-pair figures."""
    write_tables(out, res)
    mode_figure(Path(out) / "compare_clusters.png", res)
    _pair_figures(Path(out), res)


def write_tables(out: Path, res) -> None:
    """compare_clusters.csv, compare_clusters_replicas.csv and compare_clusters_series.csv."""
    from ..output import write_csv

    out = Path(out)
    meta = metadata(res)
    rows = quantity_rows(res)
    cols = {"quantity": list(QUANTITIES)}
    for k in rows["shear_rate"]:
        cols[k] = [rows[q][k] for q in QUANTITIES]
    write_csv(out / "compare_clusters.csv", cols, meta)
    R = res["replicas"]
    seed0 = int(res["scene"].dsmc.seed)
    h, d = res["doubling"]["hydro"].values, res["doubling"]["dsmc"].values
    write_csv(out / "compare_clusters_replicas.csv",
              {"replica": list(range(R)), "seed": [seed0 + r for r in range(R)], "hydro_doubling_time": list(h),
               "dsmc_doubling_time": list(d), "paired_diff": [a - b for a, b in zip(d, h)]}, meta)
    keys = [k for k in SERIES if all(k in row for rr in list(res["hydro_rows"]) + list(res["dsmc_rows"]) for row in rr)]
    ser = {"code": [], "replica": [], **{k: [] for k in keys}}
    for code, rr_all in (("hydro", res["hydro_rows"]), ("dsmc", res["dsmc_rows"])):
        for r, rr in enumerate(rr_all):
            for row in rr:
                ser["code"].append(code)
                ser["replica"].append(r)
                for k in keys:
                    ser[k].append(row[k])
    write_csv(out / "compare_clusters_series.csv", ser, meta)


def mode_figure(path, res):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..output import atomic_path

    s = res["s"]
    sc = res["scene"]
    R = res["replicas"]
    th = res["theory"]
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.6), constrained_layout=True)
    panels = ((axes[0], "shear", "E_perp1", r"$E_{\perp}(k_1)$: shear (vortex) mode", 1.0),
              (axes[1], "density", "H1x", r"heat mode: response $H_x(k_1)$ (dots), energy $H(k_1)$ (faint)", 1.0),
              (axes[1], "density_energy", "H1", None, 0.35))
    for ax, mode, key, label, alpha in panels:
        if ("dsmc", key) not in res["series"]:
            continue
        for code, fmt in (("hydro", "-"), ("dsmc", "o")):
            Y = res["series"][(code, key)]
            m = np.nanmean(Y, axis=0)
            if code == "dsmc":
                e = np.nanstd(Y, axis=0, ddof=1) / math.sqrt(R)
                ax.errorbar(s, m, yerr=e, fmt=fmt, ms=2.5, lw=0.8, color=COLORS[code], alpha=alpha,
                            label=f"DSMC {key} (mean of {R} replicas)")
            else:
                ax.plot(s, m, fmt, color=COLORS[code], alpha=alpha, label=f"hydro twins {key} (mean of {R})")
            f = res["fits"][(mode, code)]
            if f is not None:
                x = np.linspace(f.s_from, f.s_to, 50)
                ax.plot(x, f.A * np.exp(f.power * f.rate * x), "--", lw=2, color=COLORS[code], alpha=0.6 * alpha,
                        label=f"{code} {key} fit: lambda = {f.rate:.4g} +- {f.stderr:.2g}")
        f = res["fits"][(mode, "dsmc")] or res["fits"][(mode, "hydro")]
        if f is not None:
            x = np.linspace(f.s_from, f.s_to, 50)
            y0 = f.A * math.exp(f.power * f.rate * x[0])
            ax.plot(x, y0 * np.exp(f.power * th[mode] * (x - x[0])), "k:", lw=1.2, alpha=alpha,
                    label=f"linear theory: lambda = {th[mode]:.4g}")
        ax.set_yscale("log")
        if label is None:
            continue
        a, b = res["windows"][mode]
        ax.axvspan(a, b, color="0.92", zorder=0)
        ax.set_xlabel(r"scaled time s  [$1/\nu_H$]")
        ax.set_title(label + f", $k_1 l$ = {res['k1_l']:.3g}", fontsize=10)
    for ax in axes[:2]:
        ax.legend(fontsize=6)
    ax = axes[2]
    phi = float(sc.material.phi)
    for code, fmt in (("hydro", "-"), ("dsmc", "o")):
        Y = res["series"][(code, "max_phi_coarse")]
        m = np.nanmean(Y, axis=0)
        if code == "dsmc":
            ax.errorbar(s, m, yerr=np.nanstd(Y, axis=0, ddof=1) / math.sqrt(R), fmt=fmt, ms=2.5, lw=0.8,
                        color=COLORS[code], label="DSMC")
        else:
            ax.plot(s, m, fmt, color=COLORS[code], label="hydro twins")
        dbl = res["doubling"][code]
        if math.isfinite(dbl.mean):
            ax.errorbar([dbl.mean], [res["settings"].doubling * phi], xerr=[dbl.stderr if math.isfinite(dbl.stderr) else 0],
                        fmt="s" if code == "dsmc" else "D", ms=6, capsize=4, color=COLORS[code], mec="k",
                        label=f"{code}: s_2 = {_pm(dbl.mean, dbl.stderr)}")
    ax.axhline(res["settings"].doubling * phi, color="k", lw=0.8, ls=":")
    ax.set_xlabel(r"scaled time s  [$1/\nu_H$]")
    ax.set_ylabel(r"max $\phi$ of the coarse cells")
    ax.set_ylim(bottom=phi)
    ax.set_title(f"coarse-grained max phi ({res['coarse']}$^2$ coarse cells)", fontsize=10)
    ax.legend(fontsize=7)
    fig.suptitle(f"alpha = {sc.material.alpha:g}, phi = {phi:g}, {sc.material.closure}, {sc.material.transport}; "
                 f"{R} replicas x {res['particles']} particles (error bars: standard errors over replicas)", fontsize=10)
    with atomic_path(path) as p:
        fig.savefig(p, dpi=110, format="png")
    plt.close(fig)


def _pair_figures(out, res):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..commands.compare import fields_figure, temperature_figure
    from ..hcs import HCS
    from ..output import atomic_path

    sc = res["scene"]
    m = sc.material
    title = f"alpha = {m.alpha}, phi = {m.phi}, {m.closure}, {m.transport}; replica pair 0"
    hist = res["hydro_summaries"][0].get("history")
    drows = res["dsmc_summary"]["rows"]
    if hist:
        n = min(len(r) for r in drows)
        Td = np.array([[r[i]["mean_T"] for i in range(n)] for r in drows])
        td = np.array([drows[0][i]["time"] for i in range(n)])
        R = Td.shape[0]
        fig = temperature_figure(np.asarray(hist["time"]), np.asarray(hist["mean_T"]), td, Td.mean(axis=0),
                                 Td.std(axis=0, ddof=1) / math.sqrt(R), HCS(m.alpha, m.phi, m.T0, m.closure_obj,
                                                                               m.transport_obj), title)
        with atomic_path(out / "compare_T.png") as p:
            fig.savefig(p, dpi=120, bbox_inches="tight", format="png")
        plt.close(fig)
    hs, ds = res["hydro_snapshots"], res["dsmc_snapshots"]
    if hs and ds:
        # the last time both have (within half a snapshot interval)
        half = 0.5 * sc.output.snapshot_interval
        pairs = [(h, d) for h in hs for d in ds if abs(h.scaled_time - d.scaled_time) <= half]
        if pairs:
            h, d = max(pairs, key=lambda p: p[1].scaled_time)
            fig = fields_figure(h, d, title + f" (hydro at s = {h.scaled_time:.4g})")
            with atomic_path(out / "compare_fields.png") as p:
                fig.savefig(p, dpi=110, bbox_inches="tight", format="png")
            plt.close(fig)
