"""``dsmc hcs``: DSMC of the homogeneous cooling state with verified statistics."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser(
        "hcs",
        help="homogeneous cooling state of inelastic hard spheres",
        description="Homogeneous cooling state (no grid): T(t) against Haff's law, a2, the tail ratio and the scaled "
        "speed distribution, with block-averaged errors over the scaling regime. Code units m = sigma = k_B = 1.",
    )
    p.add_argument("case", nargs="?", default=None, metavar="CASE.toml",
                   help="optional homogeneous case file or packaged case name (e.g. hcs.toml, domain.dimension = 0): "
                   "alpha, phi, closure from [material], particles and seed from [dsmc] when given there; the options "
                   "below override it")
    p.add_argument("--alpha", type=float, default=None, help="restitution coefficient, 0 < alpha <= 1 (required without a case)")
    p.add_argument("--phi", type=float, default=None, help="solid fraction (sets chi and the time unit), default 0.01")
    p.add_argument("--closure", default=None, help="contact-value closure, default carnahan_starling")
    p.add_argument("--particles", type=int, default=None, help="number of particles N, default 1e5")
    p.add_argument("--collisions-per-particle", type=float, default=None, dest="collisions",
                   help="run length in collisions per particle, default 200")
    p.add_argument("--step", type=float, default=None,
                   help="time step in nominal collisions per particle per step, 0 < step <= 1 (dsmc.step; default "
                   "dsmc.hcs.DEFAULT_STEP = 0.1)")
    p.add_argument("--transient", type=float, default=None,
                   help="collisions per particle to discard before statistics (default: detected, MSER-5, >= 10)")
    p.add_argument("--init", choices=["maxwellian", "equal_speeds"], default=None,
                   help="initial distribution, default maxwellian")
    p.add_argument("--kernel", choices=["auto", "numpy", "numba"], default=None,
                   help="collision-stage implementation (dsmc.kernel): numba (compiled) or numpy (the reference); "
                   "statistically the same gas; default auto = numba if importable")
    p.add_argument("--seed", type=int, default=None, help="seed of numpy's Generator (PCG64), default 0")
    p.add_argument("--out", type=Path, default=None, help="output folder, default ./dsmc_hcs")
    p.add_argument("--force", action="store_true", help="overwrite the outputs of an earlier dsmc hcs run in --out")
    from granhydro.cliutil import add_restart_option

    add_restart_option(p, "the dsmc hcs run")
    p.add_argument("--max-steps", type=int, default=None,
                   help="stop this invocation after this many steps (checkpoint written; continue with --restart)")
    p.add_argument("--wall-time", type=float, default=None,
                   help="stop this invocation after this many wall-clock seconds (checkpoint written; continue with "
                   "--restart)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    from granhydro.sweep.replicas import add_distributed_options

    add_distributed_options(p)  # --replicas R [--scheduler ADDRESS | --workers N]
    p.set_defaults(func=run)


#: The options of a fresh run and their defaults (a case file's values come between the two).
DEFAULTS = {"phi": 0.01, "closure": "carnahan_starling", "particles": 100_000, "seed": 0, "collisions": 200.0,
            "step": None, "init": "maxwellian", "kernel": "auto"}
#: The options that make a run what it is (a restart must not change them).
RUN_OPTIONS = ("alpha", "phi", "closure", "particles", "seed", "collisions", "step", "init", "kernel", "transient")


def _from_case(args: argparse.Namespace) -> None:
    """Fill the options not given from the case (``args.case``) and the defaults; ValueError (exit 2)."""
    from ..hcs import DEFAULT_STEP

    defaults = dict(DEFAULTS, step=DEFAULT_STEP)
    if args.case is not None:
        from granhydro.scene import SceneError, load_scene

        try:
            scene = load_scene(args.case)
        except (SceneError, FileNotFoundError) as exc:
            raise ValueError(str(exc)) from None
        if scene.domain.dimension != 0:
            raise ValueError(f"case {args.case!r} has domain.dimension = {scene.domain.dimension}: dsmc hcs needs a "
                             "homogeneous case (dimension 0); run it with dsmc run")
        m = scene.material
        defaults.update(alpha=float(m.alpha), phi=float(m.phi), closure=m.closure_obj.name)
        raw = scene.extensions.get("dsmc", {})
        for key in ("particles", "seed"):
            if key in raw:
                defaults[key] = int(raw[key])
    elif args.alpha is None:
        raise ValueError("alpha is required: give --alpha (0 < alpha <= 1) or a homogeneous case file (e.g. hcs.toml)")
    for key, val in defaults.items():
        if getattr(args, key) is None:
            setattr(args, key, val)


def _config(args: argparse.Namespace):
    """The run's :class:`dsmc.hcs.HCSConfig` from the filled options, and the run-length checks."""
    from ..analysis import MIN_TRANSIENT, minimum_run
    from ..hcs import HCSConfig
    from ..stats import MIN_SAMPLES

    cfg = HCSConfig(alpha=args.alpha, phi=args.phi, closure=args.closure, particles=args.particles, step=args.step,
                    seed=args.seed, init=args.init, kernel=args.kernel)
    if not (0.0 < args.collisions <= 1e6):
        raise ValueError(f"collisions-per-particle = {args.collisions!r} is outside the valid range (0, 1e6]")
    if args.transient is not None and not (0.0 <= args.transient < args.collisions):
        raise ValueError(f"transient = {args.transient!r} is outside the valid range "
                         f"0 <= transient < collisions-per-particle = {args.collisions!r}")
    spacing = max(cfg.sample_every, cfg.step)  # a sample closes a step
    need = minimum_run(args.transient, spacing)
    if args.collisions < need:
        what = (f"transient {args.transient:g}" if args.transient is not None
                else f"the smallest detected transient {MIN_TRANSIENT:g}")
        raise ValueError(f"collisions-per-particle = {args.collisions!r} is too short: need >= {need:g} = {what} + "
                         f"{MIN_SAMPLES} samples x {spacing:g} collisions per particle for the statistics")
    for name, v in (("max-steps", args.max_steps), ("wall-time", args.wall_time)):
        if v is not None and not v > 0:
            raise ValueError(f"{name} = {v!r} is outside the valid range > 0")
    return cfg


def claim(out: Path, cfg, collisions: float, transient) -> None:
    """Write the run folder's ``case.toml`` (the 0D scene) and ``run.json`` (code, version, case hash and the
    run's options): what ``dsmc hcs --restart`` and the checkpoints check against."""
    import json

    from granhydro import __version__
    from granhydro.output import atomic_write_text, case_hash
    from granhydro.output.checkpoint import CHECKPOINT_FORMAT_VERSION

    from ..hcs import CODE

    text = cfg.case_text()
    info = {"code": CODE, "version": __version__, "case_sha256": case_hash(text),
            "checkpoint_format_version": CHECKPOINT_FORMAT_VERSION,
            "hcs": {"config": cfg.as_meta(), "collisions": float(collisions),
                    "transient": None if transient is None else float(transient)}}
    atomic_write_text(Path(out) / "case.toml", text)
    atomic_write_text(Path(out) / "run.json", json.dumps(info, indent=2, sort_keys=True) + "\n")


def _restart(args: argparse.Namespace, out: Path) -> int:
    """``--restart DIR``: the run's options from DIR/run.json (options given as well must agree), its state
    from the latest checkpoint; then on as an uninterrupted run."""
    from granhydro.cliutil import UsageError
    from granhydro.output import CheckpointError, load_restart
    from granhydro.output.checkpoint import read_run_info

    from ..hcs import CODE, HCSConfig, HCSRun

    info = read_run_info(out) if out.is_dir() else None
    if info is None or info.get("code") != CODE or "hcs" not in info:
        raise UsageError(f"--restart {out}: not a dsmc hcs run folder (no run.json of a {CODE!r} run there)")
    stored_cfg = HCSConfig.from_meta(info["hcs"]["config"])
    stored = {**stored_cfg.as_meta(), "collisions": info["hcs"]["collisions"], "transient": info["hcs"]["transient"]}
    given = argparse.Namespace(**vars(args))
    if args.case is not None:
        _from_case(given)  # the case's values, for the comparison
    for key in RUN_OPTIONS:
        v = getattr(given, key)
        if v is None:
            continue
        ref = stored[key]
        same = (float(v) == float(ref)) if isinstance(ref, (int, float)) and not isinstance(v, str) else (str(v) == str(ref))
        if not same:
            opt = "collisions-per-particle" if key == "collisions" else key
            raise UsageError(f"--restart {out}: {opt} = {v!r} differs from the run's {ref!r} (a restart continues "
                             "the same run; start a new one in another folder)")
    for key in RUN_OPTIONS:
        setattr(args, key, stored[key])
    _config(args)  # the run-length checks of the stored run (and max-steps, wall-time)
    try:
        arrays, meta, _ = load_restart(out, code=CODE, case_text=stored_cfg.case_text())
        sim = HCSRun(stored_cfg, (arrays, meta))
    except CheckpointError as exc:
        raise UsageError(str(exc)) from None
    args.out = out
    return _run(sim, args, restart_meta=meta)


def run(args: argparse.Namespace) -> int:
    from granhydro.cliutil import UsageError, restart_dir

    from ..hcs import HCSRun

    restart = restart_dir(args)
    replicas = getattr(args, "replicas", 1) > 1
    if restart is not None:
        if args.force:
            raise UsageError("--restart continues a run and --force overwrites one: give only one of them")
        if replicas:
            raise UsageError("--restart continues one run folder: restart a replica with --restart OUT/replica_SEED")
        return _restart(args, Path(restart))
    if args.out is None:
        args.out = Path("dsmc_hcs")
    _from_case(args)
    cfg = _config(args)
    from ..compiled import compile_note

    note = compile_note(args.kernel or "auto") if sys.stderr.isatty() and not args.no_progress else None
    if note:
        print(f"dsmc hcs: {note}", file=sys.stderr)
    # the engine (numba import, kernels loaded from the cache) before the folder is claimed
    sim = None if replicas else HCSRun(cfg)
    prepare_outdir(args.out, force=args.force)
    if replicas:
        return run_ensemble(args, cfg)
    claim(args.out, cfg, args.collisions, args.transient)
    return _run(sim, args, restart_meta=None)


def _run(sim, args: argparse.Namespace, restart_meta: dict | None) -> int:
    """Run ``sim`` (fresh or restored) to ``args.collisions`` and write the outputs into ``args.out``."""
    import math
    import time

    from tqdm import tqdm

    from ..output import FILES, write_all, write_partial

    out = Path(args.out)
    bar = tqdm(total=args.collisions, initial=min(sim.collisions_per_particle, args.collisions),
               unit="coll/particle", disable=args.no_progress, dynamic_ncols=True,
               bar_format="{l_bar}{bar}| {n:.1f}/{total:.0f} coll/particle [{elapsed}<{remaining}{postfix}]")
    last = {"C": min(sim.collisions_per_particle, args.collisions), "write": time.monotonic()}

    def progress(s):
        C = s.collisions_per_particle
        smp = s.samples[-1]
        bar.update(min(C, args.collisions) - last["C"])
        last["C"] = min(C, args.collisions)
        bar.set_postfix_str(f"T={math.exp(smp.log_T):.3e} a2={smp.a2:+.4f}", refresh=False)
        if time.monotonic() - last["write"] > 60.0:  # keep what we have if the run dies later
            write_partial(s, out, args.transient)
            last["write"] = time.monotonic()

    collisions0 = sim.collisions  # a restart counts only its own collisions and wall time
    t0 = time.perf_counter()
    try:
        res = sim.run(args.collisions, progress=progress, out=out, restart_meta=restart_meta,
                      max_steps=args.max_steps, wall_time=args.wall_time, checkpoint_wall=60.0)
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    if res.reason in ("interrupt", "max_steps", "wall_time"):
        what = write_partial(sim, out, args.transient)
        head = ("interrupted" if res.reason == "interrupt" else f"stopped on {res.reason.replace('_', '-')}")
        print(f"{head} at {sim.collisions_per_particle:.1f} collisions per particle; {what} and a checkpoint in "
              f"{out}/; continue with: dsmc hcs --restart {out}", flush=True)
        return 130 if res.reason == "interrupt" else 0
    stats = write_all(sim, out, args.transient, plots=not args.no_plots)
    for line in stats.summary_lines():
        print(line)
    n = sim.collisions - collisions0
    print(f"{n} collisions {'since the restart ' if restart_meta is not None else ''}in {wall:.1f} s "
          f"({n / wall if wall > 0 else float('nan'):.3g} per second, {sim.kernel.value} kernel); "
          f"outputs in {out}/ ({', '.join(v for k, v in FILES.items() if not (args.no_plots and k.endswith('plot')))})")
    return 0


#: Estimates combined over replicas (keys of HCSStatistics.as_dict()).
ENSEMBLE_KEYS = ("a2", "tail_ratio_3v0", "cooling_rate_per_collision", "collision_frequency_ratio")


def one_replica(cfg, collisions: float, transient, out: str, plots: bool) -> dict:
    """Run one replica (a module-level function, so it can go to Dask workers) and write its folder
    (a run folder of its own: ``dsmc hcs --restart OUT/replica_SEED`` continues it)."""
    from ..hcs import HCSRun
    from ..output import write_all

    sim = HCSRun(cfg)
    Path(out).mkdir(parents=True, exist_ok=True)
    claim(Path(out), cfg, collisions, transient)
    res = sim.run(collisions, out=Path(out), checkpoint_wall=60.0)
    if res.reason == "interrupt":
        raise KeyboardInterrupt(f"replica {cfg.seed} interrupted (checkpoint written)")
    stats = write_all(sim, Path(out), transient, plots=plots).as_dict()
    return {"seed": cfg.seed, "collisions": sim.collisions, **{k: stats[k] for k in ENSEMBLE_KEYS},
            "theory": {k: stats[k + "_theory"] if k + "_theory" in stats else stats.get(k + "_first_sonine")
                       for k in ENSEMBLE_KEYS}}


#: What a ``dsmc hcs`` run writes into its output folder (besides ``replica_SEED/`` folders).
RUN_FILES = ("hcs_timeseries.csv", "hcs_distribution.csv", "hcs_summary.json", "hcs_temperature.png",
             "hcs_distribution.png", "case.toml", "run.json", "checkpoints", "error.txt", "replicas.csv",
             "ensemble.json", "hcs_state.npz")  # hcs_state.npz: the last state of runs before the one engine


def _run_outputs(out: Path) -> list[Path]:
    found = [out / f for f in RUN_FILES if (out / f).exists()]
    for d in sorted(out.glob("replica_*")):
        if d.is_dir() and d.name[len("replica_"):].isdigit() and any((d / f).exists() for f in RUN_FILES):
            found.append(d)
    return found


def prepare_outdir(out: Path, force: bool) -> None:
    """Create ``out`` now (before any work); refuse one holding another run unless ``force`` (then remove its outputs).

    The rule of :func:`granhydro.output.prepare_outdir` for the files ``dsmc hcs`` writes; ValueError (exit 2).
    """
    import shutil

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"out = '{out}' exists and is not a folder")
    if out.is_dir():
        found = _run_outputs(out)
        if found and not force:
            raise ValueError(f"out = '{out}' already holds a dsmc hcs run ({found[0].name}); use --force to overwrite it")
        for f in found:
            shutil.rmtree(f) if f.is_dir() else f.unlink()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ValueError(f"out = '{out}' cannot be created as a folder ({e.strerror or e})") from None


def run_ensemble(args: argparse.Namespace, cfg) -> int:
    """``--replicas R``: replicas with seeds SEED..SEED+R-1, each in OUT/replica_SEED, combined."""
    import dataclasses
    import functools
    import json

    from granhydro.output import atomic_write_text, run_metadata, write_csv
    from granhydro.sweep.replicas import client_from_args, combine_replicas, replica_seeds, run_replicas

    seeds = replica_seeds(args.seed, args.replicas)
    out = Path(args.out)
    tasks = [dataclasses.replace(cfg, seed=s) for s in seeds]
    try:
        with client_from_args(args, tasks=len(seeds)) as client:
            results = run_replicas(
                functools.partial(_replica_task, tasks=dict(zip(seeds, tasks)), collisions=args.collisions,
                                  transient=args.transient, out=str(out), plots=not args.no_plots),
                seeds, client, progress=not args.no_progress)
    except KeyboardInterrupt:
        print(f"interrupted; the replicas that finished are in {out}/replica_SEED/ (no ensemble written)", flush=True)
        return 130
    ens = combine_replicas([{k: r[k]["mean"] for k in ENSEMBLE_KEYS} for r in results])
    cols = {"seed": [r["seed"] for r in results]}
    for k in ENSEMBLE_KEYS:
        cols[k] = [r[k]["mean"] for r in results]
        cols[k + "_stderr_blocks"] = [r[k]["stderr"] for r in results]
    meta = run_metadata(cfg.alpha, cfg.phi, cfg.closure, code_part="dsmc hcs", replicas=len(seeds), seeds=seeds,
                        errors="ensemble standard error = std over replicas (ddof=1) / sqrt(R)")
    for k in ENSEMBLE_KEYS:
        meta[f"{k}_mean"], meta[f"{k}_stderr"] = ens.mean[k], ens.stderr[k]
    write_csv(out / "replicas.csv", cols, meta)
    atomic_write_text(out / "ensemble.json", json.dumps(
        {"replicas": results, "mean": ens.mean, "stderr": ens.stderr, "n": ens.n}, indent=2, default=float) + "\n")
    theory = results[0]["theory"]
    for k in ENSEMBLE_KEYS:
        print(f"{k} = {ens.mean[k]:.6f} +- {ens.stderr[k]:.6f} over {ens.n} replicas (theory {theory[k]:.6f})")
    print(f"outputs in {out}/ (replica_SEED/ per replica, replicas.csv, ensemble.json)")
    return 0


def _replica_task(seed: int, tasks: dict, collisions: float, transient, out: str, plots: bool) -> dict:
    return one_replica(tasks[seed], collisions, transient, str(Path(out) / f"replica_{seed}"), plots)
