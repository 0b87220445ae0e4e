"""``dsmc usf CASE``: DSMC of the uniform shear flow scene of a case file ([drive] kind = uniform_shear).

Reads ``material`` (alpha, phi, closure, T0), ``[drive]`` (shear_rate a* = a / nu(n, T0),
thermostat), ``stop.scaled_time`` (run length in s = nu(n, T0) t) and ``[dsmc]`` (particles, step,
seed) and runs :mod:`dsmc.usf` (closure ``boltzmann``: Boltzmann DSMC; otherwise Enskog, chi at the
mean density).  Writes into ``--out``: ``case.toml`` (resolved scene), ``usf_series.csv`` (one
row per step), ``usf_summary.json`` (steady estimates with block-averaged standard errors over
``s >= --s-start``, and the NS and kinetic-model steady values) and ``usf_dsmc.png``.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path


def _options(p) -> None:
    p.add_argument("--out", type=Path, default=None, help="output folder (default: the case's output.dir + '-dsmc')")
    p.add_argument("--s-start", type=float, default=None, dest="s_start",
                   help="start of the steady-state averages in s = nu(n, T0) t (default: a fifth of stop.scaled_time)")
    p.add_argument("--force", action="store_true", help="overwrite an earlier run in --out")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plot")


def add_parser(sub) -> None:
    p = sub.add_parser("usf", help="uniform shear flow (homogeneous, Lees-Edwards) of a [drive] case",
                       description="DSMC of the uniform shear flow: homogeneous in the sheared frame, velocity-space "
                       "shear between collisions, Boltzmann or Enskog collisions (docs/verification.md). "
                       "Code units m = sigma = k_B = 1.")
    p.add_argument("items", nargs=argparse.REMAINDER, help="CASE.toml [section.key=value ...]")
    _options(p)
    p.set_defaults(func=run)


#: the [dsmc] keys the uniform-shear DSMC reads (``replicas``: by ``granhydro compare``)
USF_DSMC_KEYS = ("particles", "step", "seed", "replicas")


def config_from_scene(scene):
    """The :class:`dsmc.usf.USFConfig` of a uniform-shear scene; a ``[dsmc]`` key the homogeneous USF engine does
    not read (cells, kernel, scheme, windows...) is refused, naming it, rather than ignored."""
    from granhydro.scene import SceneError, drive_settings

    from ..usf import USFConfig

    drive = drive_settings(scene)
    if drive is None:
        raise SceneError("the case has no [drive] section: dsmc usf runs drive.kind = 'uniform_shear' scenes")
    unused = sorted(set(scene.extensions.get("dsmc", {})) - set(USF_DSMC_KEYS))
    if unused:
        raise SceneError(f"dsmc.{unused[0]} is set, but the uniform-shear DSMC (homogeneous, Lees-Edwards) does not use it"
                         f"{' (nor ' + ', '.join('dsmc.' + k for k in unused[1:]) + ')' if unused[1:] else ''}; valid "
                         f"[dsmc] keys of a [drive] scene: {', '.join(USF_DSMC_KEYS)}")
    m = scene.material
    d = scene.dsmc
    if not (scene.stop.scaled_time < float("inf")):
        raise SceneError(f"stop.scaled_time = {scene.stop.scaled_time!r} must be finite for dsmc usf (run length in s)")
    return USFConfig(alpha=m.alpha, phi=m.phi, closure=m.closure, shear_rate=drive.shear_rate, T0=m.T0,
                     particles=d.particles, step=min(d.step, 1.0), s_end=scene.stop.scaled_time,
                     thermostat=drive.thermostat, seed=d.seed, transport=m.transport)


def run(args: argparse.Namespace) -> int:
    from granhydro.cliutil import reparse_case_items, split_case_items
    from granhydro.output import prepare_outdir, run_metadata, write_csv
    from granhydro.output.atomic import atomic_write_text
    from granhydro.scene import load_scene, scene_to_toml

    from ..usf import SERIES, USFRun, summarize

    items = reparse_case_items(args, "dsmc usf", _options)
    case, overrides = split_case_items(items)
    if case is None:
        raise ValueError("dsmc usf needs a case file (for example cases/usf_dilute.toml)")
    scene = load_scene(case, overrides)
    cfg = config_from_scene(scene)
    if scene.dsmc.replicas > 1:  # read by granhydro compare only: said, not silently dropped
        import sys

        print(f"dsmc usf: note: dsmc.replicas = {scene.dsmc.replicas} is read by granhydro compare; dsmc usf runs one "
              "replica (seed dsmc.seed)", file=sys.stderr)
    s_start = cfg.s_end / 5.0 if args.s_start is None else float(args.s_start)
    if not (0.0 <= s_start < cfg.s_end):
        raise ValueError(f"s-start = {s_start!r} is outside the valid range 0 <= s-start < stop.scaled_time = {cfg.s_end}")
    out = Path(args.out) if args.out is not None else Path(scene.output.dir + "-dsmc")  # as dsmc run's default
    case_text = scene_to_toml(scene, header="resolved scene of a dsmc usf run")
    prepare_outdir(out, code="dsmc-usf", case_text=case_text, force=args.force, restartable=False)
    atomic_write_text(out / "case.toml", case_text)
    sim = USFRun(cfg)
    try:
        sim.run()
    finally:  # keep what was run, also on Ctrl-C
        ser = sim.series()
        m = scene.material
        meta = run_metadata(m.alpha, m.phi, m.closure_obj, T0=m.T0, transport=m.transport_obj, hcs_cooling=False,
                            code_run="dsmc usf", scene="uniform_shear")
        meta.update(cfg.as_meta())  # the run's own settings and units (a*, P* reduced with its nu)
        meta["time_unit"] = "time: physical t (code units); scaled_time: s = nu(n, T0) t"
        write_csv(out / "usf_series.csv", {k: ser[k] for k in SERIES}, meta)  # the '# key = value' header of every CSV
    summary = summarize(sim, s_start)
    summary["theory"] = theory_rows(cfg)
    atomic_write_text(out / "usf_summary.json", json.dumps(summary, indent=1, default=float) + "\n")
    if not args.no_plots:
        plot(ser, summary, out / "usf_dsmc.png")
    e = summary
    print(f"dsmc usf: alpha = {cfg.alpha}, phi = {cfg.phi} ({cfg.as_meta()['scheme']}), "
          f"{cfg.particles} particles, s = {cfg.s_end:g}, averages over s >= {s_start:g} ({e['samples']} steps)")
    for k in ("a_star", "T_over_T0", "P_xx_star", "P_yy_star", "P_zz_star", "P_xy_star", "eta_star", "N1", "N2", "zeta_star"):
        print(f"  {k:10s} = {e[k]['mean']:.5f} +- {e[k]['stderr']:.5f}")
    for row in summary["theory"]:
        print(f"  theory {row['level']:14s}: a* = {row['a_star']:.5f}, eta* = {row['eta_star']:.5f}, N1* = {row['N1']:.5f}")
    print(f"  majorant violations: {e['violations']}; {e['collisions_per_particle']:.1f} collisions per particle in "
          f"{e['wall_s']:.1f} s; outputs in {out}/")
    return 0


def theory_rows(cfg) -> list[dict]:
    from granhydro.driven.usf_theory import kinetic_model_steady, navier_stokes_steady

    if cfg.alpha >= 1.0:
        return []
    rows = [f(cfg.alpha, cfg.phi, cfg.closure).as_row() for f in (navier_stokes_steady, kinetic_model_steady)]
    if cfg.transport != "kinetic_model":  # the theory is the kinetic model's: its coefficients, a* and zeta* in its nu
        from granhydro.closures import nu

        ratio = float(nu(cfg.n, cfg.T0, cfg.closure, cfg.transport) / nu(cfg.n, cfg.T0, cfg.closure))
        for r in rows:
            r["units"] = (f"kinetic-model coefficients; a*, zeta* in the kinetic model's nu, the run's in the "
                          f"{cfg.transport} set's nu = {ratio:.6g} x it (a*_run = a*_theory / {ratio:.6g})")
    return rows


def plot(ser, summary, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from granhydro.output.atomic import atomic_path

    fig, ax = plt.subplots(1, 2, figsize=(9, 3.5))
    ax[0].plot(ser["scaled_time"], ser["a_star"], lw=0.8, label="DSMC")
    ax[1].plot(ser["scaled_time"], ser["P_xx_star"] - ser["P_yy_star"], lw=0.5, label="N1* DSMC")
    ax[1].plot(ser["scaled_time"], -ser["P_xy_star"], lw=0.5, label="-P*_xy DSMC")
    for row, ls in zip(summary["theory"], (":", "--")):
        ax[0].axhline(row["a_star"], color="k", ls=ls, lw=0.8, label=f"{row['level']} steady")
        ax[1].axhline(row["N1"], color="C0", ls=ls, lw=0.8)
        ax[1].axhline(-row["P_xy"], color="C1", ls=ls, lw=0.8)
    ax[0].set_ylabel("a* = a / nu(T)")
    ax[1].set_ylabel("reduced stresses")
    for a in ax:
        a.set_xlabel("s = nu(n, T0) t")
        a.legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)
