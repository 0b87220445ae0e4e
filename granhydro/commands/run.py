"""``granhydro run``: run a scene (case file) with the FiPy-grid hydrodynamic solver."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports Ctrl-C (SIGTERM: 143)


def add_parser(sub):
    p = sub.add_parser(
        "run",
        help="run a scene (TOML case file) with the hydrodynamic solver",
        description=(
            "Run a granhydro scene.  Without CASE, the packaged default 2D cluster scene.  "
            "Overrides: section.key=value (TOML values), e.g. domain.cells=64 stop.scaled_time=50.  "
            "Writes the resolved case, diagnostics.csv, VTK snapshots and checkpoints (every "
            "output.checkpoint_wall seconds and at every stop) to --out.  Ctrl-C or SIGTERM: an interrupt "
            "checkpoint at the end of the current step, exit 130 (SIGINT) or 143 (SIGTERM); continue with "
            "--restart DIR."
        ),
    )
    p.add_argument("items", nargs=argparse.REMAINDER, metavar="[CASE.toml] [key=value ...]",
                   help="case file (or a packaged case name, e.g. cluster_2d.toml), then overrides section.key=value")
    _options(p)
    p.set_defaults(func=run)
    return p


def _options(p):
    from ..cliutil import add_restart_option

    p.add_argument("--out", default=None, help="output folder (default: the case's output.dir; + '-kinetic' for "
                   "model.level = kinetic)")
    p.add_argument("--force", action="store_true",
                   help="write into a folder that holds a previous run (its outputs are removed) or other files (kept)")
    add_restart_option(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar (also: output.progress = false)")


def run(args) -> int:
    from ..cliutil import EXIT_RUN_FAILED, UsageError, load_case, reparse_case_items, restart_dir, split_case_items
    from ..output import CheckpointError, OutdirInUse, load_restart
    from ..run.preflight import cost_text, resolution_warnings
    from ..run.signals import exit_status, signal_name
    from ..solver import RunInterrupted, Simulation, SimulationError
    from ..solver.simulation import resolved_toml

    items = reparse_case_items(args, "granhydro run", _options)
    restart = restart_dir(args, items, default_out="") if args.restart is not None else None  # "": output.dir
    case, overrides = split_case_items(items)
    if restart is not None and args.force:
        raise UsageError("--restart continues a run and --force overwrites one: give only one of them")
    if restart and case is None and (Path(restart) / "case.toml").is_file():
        case = str(Path(restart) / "case.toml")  # --restart DIR: the run's own resolved case
    scene = load_case(case, overrides, cost=lambda sc: cost_text(Simulation(sc)))
    from ..integrators import integrator_class
    from ..scene import Level, SceneError, model_settings

    kinetic = model_settings(scene).level is Level.KINETIC
    # the kinetic level's default folder has its own suffix (as dsmc run's '-dsmc'): the levels of one case, run one
    # after the other with their defaults, do not claim each other's folder
    default_out = scene.output.dir + ("-kinetic" if kinetic else "")
    if restart == "":
        restart = default_out
        if kinetic and not Path(default_out).exists() and _holds_kinetic_run(Path(scene.output.dir)):
            restart = scene.output.dir  # a kinetic run written before the '-kinetic' default
    out = restart or args.out or default_out
    Integrator = integrator_class(scene)  # noqa: N806 - the scene's level and kind: same writers, same run loop
    try:
        meta = None
        if not kinetic and not str(getattr(scene.numerics.time_scheme, "value", scene.numerics.time_scheme)).startswith("fipy"):
            from ..solver.kernels import compile_note

            note = compile_note(scene.numerics.kernel) if sys.stderr.isatty() and not args.no_progress else None
            if note:
                print(f"granhydro run: {note}", file=sys.stderr)
        if restart is not None:
            arrays, meta, _p = load_restart(out, code="granhydro", case_text=resolved_toml(scene))
            sim = Integrator.from_state(scene, arrays)
        else:
            sim = Integrator(scene)
        for line in ([] if kinetic else resolution_warnings(sim)):
            print(f"granhydro run: warning: {line}", file=sys.stderr)
        summary = sim.run(out=out, progress=False if args.no_progress else None, force=args.force,
                          restart=restart is not None, restart_meta=meta)
    except (OutdirInUse, CheckpointError, SceneError) as exc:
        raise UsageError(str(exc)) from None
    except SimulationError as exc:
        print(f"granhydro run: error: {exc} (last good state written to {out})", file=sys.stderr)
        _print_clusters(getattr(exc, "clusters", None))
        return EXIT_RUN_FAILED
    except RunInterrupted as exc:
        sig = exc.summary.get("signum")
        by = "" if sig is None or signal_name(sig) == "SIGINT" else f" by {signal_name(sig)}"
        print(f"granhydro run: interrupted{by} at s = {exc.summary['scaled_time']:.6g}, checkpoint written; "
              f"continue with: granhydro run --restart {out}", file=sys.stderr)
        return exit_status(sig)
    except KeyboardInterrupt:  # a second signal inside a step, or one before the loop started
        print(f"granhydro run: interrupted inside a step or before the first, no stop checkpoint; a restart "
              f"(granhydro run --restart {out}) continues from the last scheduled checkpoint, if any", file=sys.stderr)
        return EXIT_INTERRUPTED  # the dispatcher makes it 143 for a SIGTERM
    print(
        f"granhydro run: {summary['cells']} cells, {summary['steps']} steps, {summary['wall_time_s']:.2f} s wall, "
        f"{summary['cell_steps_per_s']:.3g} cell-steps/s; stopped on {summary['reason']} at s = {summary['scaled_time']:.4g} "
        f"({summary['collisions_per_particle']:.4g} collisions/particle); output in {out}"
    )
    _print_clusters(summary.get("clusters"))
    return 0


def _print_clusters(summary) -> None:
    """The in-run cluster statistics against linear theory (docs/clusters.md), when the run wrote them."""
    if summary:
        from ..analysis.clusters import summary_text

        for line in summary_text(summary):
            print(f"granhydro run: {line}")


def _holds_kinetic_run(folder: Path) -> bool:
    """Whether ``folder`` holds a granhydro run whose resolved case is at the kinetic level."""
    import tomllib

    try:
        case = tomllib.loads((folder / "case.toml").read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError):
        return False
    return (folder / "run.json").exists() and case.get("model", {}).get("level") == "kinetic"
