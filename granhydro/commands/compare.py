"""``granhydro compare``: the same scene with the hydrodynamic solver and the DSMC, side by side."""
from __future__ import annotations

import argparse


def add_parser(sub):
    p = sub.add_parser(
        "compare",
        help="run a scene with the hydrodynamics and the DSMC; plot and tabulate both",
        description=(
            "Run CASE with granhydro's solver (OUT/hydro) and with dsmc (OUT/dsmc), then plot side by side the seeded "
            "mode's amplitude against collisions per particle (with the linear-theory line), T(t) and the final fields, "
            "write OUT/compare.csv and print the measured rates with their errors.  Overrides section.key=value apply "
            "to both runs (e.g. initial.amplitude=0.1: the DSMC needs amplitudes well above its noise 1/sqrt(N)).  "
            "A [drive] uniform-shear scene compares every level instead: NS, kinetic model, Grad, DSMC "
            "(usf_compare.csv, usf_transient.csv, usf_compare.png; docs/verification.md)."
        ),
    )
    p.add_argument("items", nargs=argparse.REMAINDER, metavar="CASE.toml [key=value ...]",
                   help="case file (or a packaged case name), then overrides section.key=value")
    _options(p)
    p.set_defaults(func=run)
    return p


def _options(p):
    p.add_argument("--particles", type=int, default=None, help="DSMC particles per replica (overrides dsmc.particles)")
    p.add_argument("--replicas", type=int, default=None, help="DSMC replicas (overrides dsmc.replicas)")
    p.add_argument("--out", default=None, help="output folder (default: the case's output.dir + '-compare')")
    p.add_argument("--force", action="store_true", help="overwrite an output folder that holds a previous comparison")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--kinetic", action="store_true",
                   help="also run the kinetic-model level (OUT/kinetic; 1D and homogeneous scenes): a 'kinetic' column and curve")
    p.add_argument("--clusters", action="store_true",
                   help="the cluster comparison (the default for 2D hcs/noise scenes): mode growth against linear theory "
                        "and the doubling time of max phi, hydro twins vs DSMC replicas (granhydro/compare_cluster, docs/clusters.md)")
    p.add_argument("--coarse-block", type=int, default=4, metavar="B",
                   help="cluster comparison: coarse cells of B x B output cells for max phi (default 4)")


def hydro_rate(s, A, s_skip: float = 2.0) -> float:
    """Least-squares slope of ln A against s for s >= s_skip (the solver is deterministic)."""
    import numpy as np

    s, A = np.asarray(s, float), np.asarray(A, float)
    ok = (s >= s_skip) & (A > 0)
    if np.count_nonzero(ok) < 3:
        return float("nan")
    return float(np.polyfit(s[ok], np.log(A[ok]), 1)[0])


def run(args) -> int:
    import math
    from pathlib import Path

    import numpy as np

    from dsmc.commands.run import parse_items
    from dsmc.rates import fit_mode_rate, linear_rate
    from dsmc.scene_run import DSMCError, run_scene

    from ..cliutil import EXIT_RUN_FAILED, UsageError
    from ..output import OutdirInUse, write_csv
    from ..scene import SceneError
    from ..solver import Simulation, SimulationError

    case, overrides = parse_items(args, "granhydro compare", _options)
    try:
        from ..cliutil import load_case

        scene = load_case(case, overrides)  # + the box-unit check every command shares
        scene.dsmc
    except (SceneError, FileNotFoundError) as exc:
        raise UsageError(str(exc)) from None
    from ..scene import drive_settings

    if drive_settings(scene) is not None:  # [drive] uniform_shear: every level side by side (granhydro.driven)
        from ..driven.usf_compare import run_usf_compare

        return run_usf_compare(scene, args)
    if scene.domain.dimension == 0:
        raise UsageError("domain.dimension = 0: compare needs a periodic box (dimension 1 to 3), or a [drive] scene")
    out = Path(args.out or (scene.output.dir + "-compare"))
    if out.exists() and any(out.iterdir()) and not args.force:
        raise UsageError(f"{out} is not empty; use --force to overwrite")
    progress = not args.no_progress and scene.output.progress
    if scene.walls is not None:  # steady wall profiles, hydro vs DSMC (granhydro/walls/compare.py)
        if getattr(args, "kinetic", False):
            raise UsageError("--kinetic: the kinetic level has no walls; compare a wall scene without --kinetic")
        from ..walls.compare import compare_walls

        return compare_walls(scene, out, progress)
    from .. import compare_cluster

    if getattr(args, "clusters", False) or compare_cluster.is_cluster_scene(scene):  # 2D clustering: its own branch
        return _run_clusters(args, scene, out, progress)
    try:
        sim = Simulation(scene)
        hsum = sim.run(out=out / "hydro", progress=progress, force=True)
        K = None
        if getattr(args, "kinetic", False):  # the kinetic-model level on the same scene (granhydro.kinetic)
            from ..kinetic import KineticSimulation

            ksim = KineticSimulation(scene)
            ksim.run(out=out / "kinetic", progress=progress, force=True)
            K = {k: np.asarray(v, dtype=float) for k, v in ksim.history_columns().items()}
        dsum = run_scene(scene, out / "dsmc", force=True, progress=progress)
    except (OutdirInUse, SceneError) as exc:
        raise UsageError(str(exc)) from None
    except (SimulationError, DSMCError) as exc:
        import sys

        print(f"granhydro compare: error: {exc}", file=sys.stderr)
        return EXIT_RUN_FAILED
    H = sim.history_columns()
    H = {k: np.asarray(v, dtype=float) for k, v in H.items()}
    rows = dsum["rows"]
    n = min(len(r) for r in rows)
    D = {k: np.array([[r[i][k] for i in range(n)] for r in rows], dtype=float) for k in rows[0][0]}
    R = len(rows)

    def mean_err(k):
        a = D[k]
        return a.mean(axis=0), (a.std(axis=0, ddof=1) / math.sqrt(R) if R > 1 else np.full(a.shape[1], np.nan))

    lam_th = linear_rate(scene)
    table = {"quantity": [], "linear_theory": [], "hydro": [], "dsmc": [], "dsmc_stderr": []}
    lines = []
    has_mode = "mode_real" in D
    mode_err = "no mode"
    if has_mode:
        lam_h = hydro_rate(H["scaled_time"], H["mode_amplitude"])
        try:
            fit = fit_mode_rate(D["scaled_time"][0], D["mode_real"], dsum["particles"], D["theta_mean"])
            lam_d, lam_de = fit.rate, fit.stderr
            mode_err = ("jackknife over replicas" if fit.error_kind == "jackknife" else
                        f"the fit's own error ({R} replica{'s' if R > 1 else ''}: no jackknife)")
        except ValueError as exc:
            lam_d = lam_de = float("nan")
            mode_err = "no fit (see the printed reason)"
            lines.append(f"dsmc: no rate ({exc})")
        table["quantity"].append("mode_rate_per_nu_H")
        table["linear_theory"].append(lam_th)
        table["hydro"].append(lam_h)
        table["dsmc"].append(lam_d)
        table["dsmc_stderr"].append(lam_de)
        lines.append(f"seeded mode rate (1/nu_H): linear theory {lam_th:.5g}; hydro {lam_h:.5g}; "
                     f"dsmc {lam_d:.5g} +- {lam_de:.2g} ({R} replicas x {dsum['particles']} particles)")
    # cooling: d ln T / ds of the mean temperature
    def slope(s, T):
        ok = np.isfinite(T) & (T > 0)
        return float(np.polyfit(s[ok], np.log(T[ok]), 1)[0]) if np.count_nonzero(ok) > 2 else float("nan")

    if K is not None:  # the kinetic-model level: the same rates from its run
        table["kinetic"] = ([hydro_rate(K["scaled_time"], K["mode_amplitude"])] if has_mode else []) + \
            [slope(K["scaled_time"], K["mean_T"])]
        lines.append(f"kinetic model: mode rate {table['kinetic'][0]:.5g}; d ln T/ds {table['kinetic'][-1]:.5g}"
                     if has_mode else f"kinetic model: d ln T/ds {table['kinetic'][-1]:.5g}")
    zs = -float(sim.hcs.zeta_star)
    Td = D["mean_T"]
    per = [slope(D["scaled_time"][0], Td[r]) for r in range(R)]
    table["quantity"].append("dlnT_ds")
    table["linear_theory"].append(zs)
    table["hydro"].append(slope(H["scaled_time"], H["mean_T"]))
    table["dsmc"].append(float(np.mean(per)))
    table["dsmc_stderr"].append(float(np.std(per, ddof=1) / math.sqrt(R)) if R > 1 else float("nan"))
    err = table["dsmc_stderr"][-1]
    err_txt = f"+- {err:.2g}" if math.isfinite(err) else "(no error bar from 1 replica: use --replicas >= 3)"
    lines.append(f"cooling d ln T/ds: Haff {zs:.5g}; hydro {table['hydro'][-1]:.5g}; dsmc {table['dsmc'][-1]:.5g} {err_txt}")
    from ..output import run_metadata

    meta = run_metadata(sim.alpha, scene.material.phi, sim.closure, T0=sim.T_ref, transport=sim.transport, replicas=R,
                        particles=dsum["particles"], scheme=dsum["scheme"],
                        rates=f"per unit scaled time s (1/nu_H); dsmc_stderr: mode rate: {mode_err}; d ln T/ds: "
                              f"standard error over replicas (nan from 1 replica)")
    write_csv(out / "compare.csv", table, meta)
    _plots(out, scene, sim, H, D, mean_err, lam_th, dsum, has_mode, K=K)
    print(f"granhydro compare: hydro {hsum['steps']} steps ({hsum['wall_time_s']:.1f} s), dsmc {dsum['steps']} steps x "
          f"{R} replicas ({dsum['wall_time_s']:.1f} s); outputs in {out}")
    for line in lines:
        print(line)
    return 0


def _run_clusters(args, scene, out, progress) -> int:
    """The cluster comparison (granhydro.compare_cluster): checks first (exit 2, nothing written), then both runs."""
    import sys

    from dsmc.scene_run import DSMCError

    from .. import compare_cluster
    from ..cliutil import EXIT_RUN_FAILED, UsageError
    from ..solver import SimulationError

    settings = compare_cluster.ClusterCompareSettings(coarse_block=args.coarse_block)
    try:
        if getattr(args, "kinetic", False):
            raise compare_cluster.ClusterCompareInputError("--kinetic: the kinetic-model level has no 2D scenes; "
                                                           "valid: the cluster compare without --kinetic")
        compare_cluster.check(scene, settings)
    except compare_cluster.ClusterCompareInputError as exc:
        raise UsageError(str(exc)) from None
    try:
        res = compare_cluster.run_cluster_compare(scene, out, settings, progress=progress)
    except (SimulationError, DSMCError) as exc:
        print(f"granhydro compare: error: {exc}", file=sys.stderr)
        return EXIT_RUN_FAILED
    from ..compare_cluster.report import table_lines

    hs, ds = res["hydro_summaries"], res["dsmc_summary"]
    print(f"granhydro compare: {len(hs)} hydro twins ({sum(h['wall_time_s'] for h in hs):.1f} s), dsmc {ds['steps']} "
          f"steps x {res['replicas']} replicas ({ds['wall_time_s']:.1f} s); outputs in {out}")
    for line in table_lines(res):
        print(line)
    return 0


def _plots(out, scene, sim, H, D, mean_err, lam_th, dsum, has_mode, K=None):
    import math

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from ..output import atomic_path

    title = f"alpha = {scene.material.alpha}, phi = {scene.material.phi}, {scene.material.closure}"
    if has_mode:
        fig, ax = plt.subplots(figsize=(6, 4))
        C_h = H["collisions_per_particle"]
        ax.semilogy(C_h, H["mode_amplitude"], "-", label="hydro (granhydro run)")
        if K is not None:
            ax.semilogy(K["collisions_per_particle"], K["mode_amplitude"], "-.", label="kinetic model (model.level=kinetic)")
        m, e = mean_err("mode_real")
        C_d = D["collisions_per_particle"].mean(axis=0)
        ax.errorbar(C_d, np.abs(m), yerr=e, fmt=".", ms=3, label=f"DSMC ({D['mode_real'].shape[0]} replicas)")
        s = H["scaled_time"]
        A0 = H["mode_amplitude"][0]
        ax.semilogy(C_h, A0 * np.exp(lam_th * s), "k--", lw=1, label=f"linear theory, lambda = {lam_th:.4g}")
        ax.set_xlabel("collisions per particle")
        ax.set_ylabel("seeded mode amplitude (scaled)")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=8)
        with atomic_path(out / "compare_mode.png") as p:
            fig.savefig(p, dpi=120, bbox_inches="tight", format="png")
        plt.close(fig)
    m, e = mean_err("mean_T")
    fig = temperature_figure(H["time"], H["mean_T"], D["time"][0], m, e, sim.hcs, title)
    with atomic_path(out / "compare_T.png") as p:
        fig.savefig(p, dpi=120, bbox_inches="tight", format="png")
    plt.close(fig)
    final = dsum.get("final")
    if final is None:
        return
    fig = fields_figure(sim.snapshot(), final, title)
    with atomic_path(out / "compare_fields.png") as p:
        fig.savefig(p, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)


#: Axis labels with units (code units m = sigma = k_B = 1; T in the energy unit eps).
FIELD_LABELS = {"n": r"n  [$\sigma^{-3}$]", "T": r"T  [$\varepsilon$]", "theta": r"$\theta = T/T_H$",
                "U": r"U  [$\sqrt{\varepsilon/m}$]", "phi": r"$\phi$"}


def temperature_figure(t_h, T_h, t_d, T_d, T_d_err, hcs, title):
    """compare_T.png: mean T of both codes and Haff's law against 1 + t/t0, log-log (slope -2)."""
    import math

    import matplotlib.pyplot as plt
    import numpy as np

    t0 = float(hcs.t0)
    scale = t0 if math.isfinite(t0) and t0 > 0 else 1.0
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.loglog(1.0 + np.asarray(t_h) / scale, T_h, "-", label="hydro")
    ax.errorbar(1.0 + np.asarray(t_d) / scale, T_d, yerr=T_d_err, fmt=".", ms=3, label="DSMC")
    ax.loglog(1.0 + np.asarray(t_d) / scale, hcs.temperature(t_d), "k--", lw=1, label=r"Haff: $T_0(1 + t/t_0)^{-2}$")
    unit = r"$\sigma\sqrt{m/\varepsilon}$"
    ax.set_xlabel(f"1 + t/t$_0$   (t$_0$ = {t0:.4g} {unit})" if scale == t0 else f"1 + t  [{unit}]")
    ax.set_ylabel(r"mean temperature T  [$\varepsilon$]")
    from matplotlib.ticker import FormatStrFormatter

    x = 1.0 + np.asarray(t_h, float) / scale
    y = np.asarray(T_h, float)
    for axis, v in ((ax.xaxis, x), (ax.yaxis, y)):  # plain numbers where the data span less than a decade
        v = v[np.isfinite(v) & (v > 0)]
        if v.size and v.max() / v.min() < 10.0:
            axis.set_major_formatter(FormatStrFormatter("%g"))
            axis.set_minor_formatter(FormatStrFormatter("%g"))
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    return fig


def fields_figure(hs, final, title):
    """compare_fields.png: the final hydro and DSMC fields (1D: profiles; 2D/3D: z = 0 maps), labelled with units."""
    import matplotlib.pyplot as plt
    import numpy as np

    d = final.dimension
    if d == 1:
        fig, axes = plt.subplots(1, 3, figsize=(14, 4), constrained_layout=True)
        xh = (np.arange(hs.shape[0]) + 0.5) * hs.lengths[0] / hs.shape[0]
        xd = (np.arange(final.shape[0]) + 0.5) * final.lengths[0] / final.shape[0]
        for ax, k in zip(axes, ["n", "T", "U"]):
            a_h, a_d, e_d = hs.cell_data[k], final.cell_data[k], final.cell_data[k + "_stderr"]
            label = FIELD_LABELS[k]
            if a_h.ndim == 2:  # a vector: the component with the largest variation
                j = int(np.argmax(np.ptp(a_h, axis=0)))
                a_h, a_d, e_d = a_h[:, j], a_d[:, j], e_d[:, j]
                label = label.replace("U", f"U$_{'xyz'[j]}$", 1)
            ax.plot(xh, a_h, "-", label="hydro")
            ax.errorbar(xd, a_d, yerr=e_d, fmt=".", label="DSMC (window mean)")
            ax.set_xlabel(r"x  [$\sigma$]")
            ax.set_ylabel(label)
        axes[0].legend(fontsize=8)
    else:
        fig, axes = plt.subplots(2, 3, figsize=(14, 8.5), constrained_layout=True)
        sl = (slice(None), slice(None)) + (0,) * (d - 2)
        for col, k in enumerate(["n", "T", "theta"]):
            for row, (snap, lab) in enumerate(((hs, "hydro"), (final, "DSMC"))):
                ax = axes[row, col]
                im = ax.imshow(np.asarray(snap.cell_data[k])[sl].T, origin="lower",
                               extent=(0, snap.lengths[0], 0, snap.lengths[1]))
                ax.set_title(f"{lab}: {FIELD_LABELS[k]}", fontsize=10)
                ax.set_xlabel(r"x  [$\sigma$]")
                ax.set_ylabel(r"y  [$\sigma$]")
                fig.colorbar(im, ax=ax, shrink=0.85, label=FIELD_LABELS[k])
    where = "" if d < 3 else ", slice z = 0"
    fig.suptitle(f"final fields at scaled time s = {final.scaled_time:.3g}{where}; {title}", fontsize=10)
    return fig
