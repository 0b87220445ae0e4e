"""``dsmc run``: the inhomogeneous Enskog DSMC of a granhydro scene (case file)."""
from __future__ import annotations

import argparse


def add_parser(sub):
    p = sub.add_parser(
        "run",
        help="run a scene (TOML case file) with the inhomogeneous Enskog DSMC",
        description=(
            "Run a granhydro scene with the DSMC (section 4 of Brey, Dufty & Santos 1997): the same case keys as "
            "granhydro run plus the [dsmc] section (particles, replicas, subcells, step, window, blocks, chi_relax, "
            "chi_width, scheme, seed).  Overrides: section.key=value (TOML values), e.g. dsmc.particles=50000.  Writes the "
            "resolved case, diagnostics.csv (replica means and <col>_stderr when --replicas > 1), window-averaged "
            "VTK fields with <name>_stderr, and checkpoints per replica (output.checkpoint_every steps and at every "
            "stop, Ctrl-C included: exit 130).  --restart OUTDIR continues a run from its checkpoints (the same "
            "random stream: the same final state as an uninterrupted run).  Replicas run in-process, or one Dask "
            "task each with --workers N (local cluster) or --scheduler ADDRESS.  Code units m = sigma = k_B = 1."
        ),
    )
    p.add_argument("items", nargs=argparse.REMAINDER, metavar="[CASE.toml] [key=value ...]",
                   help="case file (or a packaged case name, e.g. shear_mode_1d.toml), then overrides section.key=value")
    _options(p)
    p.set_defaults(func=run)
    return p


def _options(p):
    """The options of ``dsmc run``."""
    p.add_argument("--particles", type=int, default=None, help="simulated particles per replica (overrides dsmc.particles)")
    p.add_argument("--replicas", type=int, default=None, help="independent replicas (overrides dsmc.replicas)")
    p.add_argument("--out", default=None, help="output folder (default: the case's output.dir + '-dsmc')")
    p.add_argument("--force", action="store_true", help="overwrite an output folder that holds a previous run")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--restart", default=None, metavar="OUTDIR",
                   help="continue the run in OUTDIR from its latest checkpoint(s); the case is OUTDIR/case.toml "
                   "(a case file or overrides given as well must resolve to the same case; stop.* may change, to run further)")
    from granhydro.sweep import add_distributed_options

    add_distributed_options(p, replicas=False)


def parse_items(args, prog: str, add_options=None):
    """(case, overrides) from the intermixed remainder; options after the case file are honoured.

    ``add_options``: the command's own option builder (the one its parser was built with);
    default: those of ``dsmc run``.
    """
    from pathlib import Path

    from granhydro.cliutil import UsageError, reparse_case_items, split_case_items

    run_only = hasattr(args, "restart")  # dsmc run; granhydro compare has no --restart
    items = reparse_case_items(args, prog, add_options or _options)
    if not run_only:
        args.restart = None
    elif args.scheduler is not None and args.workers is not None:
        raise UsageError("give either --scheduler (a running cluster) or --workers (a local one), not both")
    if not items or "=" in items[0]:
        if args.restart is None:
            raise UsageError("a case file is required (e.g. shear_mode_1d.toml), then overrides section.key=value")
        case = Path(args.restart) / "case.toml"
        if not case.is_file():
            raise UsageError(f"--restart {args.restart}: no case.toml there (not a dsmc run folder)")
        items.insert(0, str(case))
    case, overrides = split_case_items(items)
    if args.particles is not None:
        overrides.append(f"dsmc.particles={args.particles}")
    if args.replicas is not None:
        overrides.append(f"dsmc.replicas={args.replicas}")
    return case, overrides


def run(args) -> int:
    import sys

    from granhydro.cliutil import EXIT_RUN_FAILED, UsageError
    from granhydro.output import CheckpointError, OutdirInUse
    from granhydro.scene import SceneError, load_scene
    from granhydro.sweep import client_from_args

    from ..scene_run import DSMCError, run_scene

    case, overrides = parse_items(args, "dsmc run")
    if args.restart is not None and args.force:
        raise UsageError("--restart continues a run and --force overwrites one: give only one of them")
    try:
        scene = load_scene(case, overrides)
        scene.dsmc  # validated
    except (SceneError, FileNotFoundError) as exc:
        raise UsageError(str(exc)) from None
    if "drive" in scene.extensions:  # a driven scene is not a freely cooling one: never run it as such
        raise UsageError(f"{case} is a driven scene ([drive] kind = {scene.extensions['drive'].get('kind', 'uniform_shear')!r}): "
                         f"run it with dsmc usf {case}")
    if scene.walls is not None and scene.dsmc.kernel.value == "numpy":  # walls: dsmc/walls.py on the compiled kernel
        raise UsageError(f"dsmc.kernel = 'numpy': a scene with [walls] runs on the compiled kernel only (valid: auto, numba)")
    if args.restart is not None:
        if args.out is not None and args.out != args.restart:
            raise UsageError(f"--out {args.out} differs from --restart {args.restart}: a restart writes into its own folder")
        out = args.restart
    else:
        out = args.out or (scene.output.dir + "-dsmc")
    if args.scheduler is None and args.workers is None:
        args.workers = 0  # in-process unless a cluster is asked for
    progress = not args.no_progress and scene.output.progress
    from ..compiled import compile_note

    note = compile_note(scene.dsmc.kernel.value) if sys.stderr.isatty() and progress else None
    if note:
        print(f"dsmc run: {note}", file=sys.stderr)
    try:
        with client_from_args(args, tasks=scene.dsmc.replicas) as client, _warnings_as_lines("dsmc run"):
            summary = run_scene(scene, out, force=args.force, progress=progress, restart=args.restart is not None,
                                client=client)
    except (OutdirInUse, CheckpointError) as exc:
        raise UsageError(str(exc)) from None
    except DSMCError as exc:
        print(f"dsmc run: error: {exc} (last good state checkpointed in {out})", file=sys.stderr)
        return EXIT_RUN_FAILED
    except KeyboardInterrupt:
        print(f"dsmc run: interrupted; checkpoints written in {out}; continue with: dsmc run --restart {out}",
              file=sys.stderr)
        return 130
    print(
        f"dsmc run: {summary['replicas']} replica(s) x {summary['particles']} particles ({summary['scheme']}), "
        f"{summary['kernel']} kernel, "
        + (f"{summary['steps_run']} steps ({summary['steps']} in all), {summary['collisions']} collisions since the "
           f"restart " if args.restart is not None else f"{summary['steps']} steps, {summary['collisions']} collisions ")
        + f"in {summary['elapsed_s']:.1f} s "
        f"({summary['collisions_per_s']:.3g}/s per replica, {summary['violations']} majorant violations); stopped on "
        f"{summary['reason']} at s = {summary['scaled_time']:.4g} ({summary['collisions_per_particle']:.4g} "
        f"collisions/particle); output in {out}"
    )
    line = mode_rate_line(scene, summary)
    if line:
        print(line)
    if int(summary["replicas"]) == 1:
        print("dsmc run: note: with 1 replica the fields' *_stderr are block errors over one window, a lower bound "
              "(0.24-0.5x the true error at the defaults, docs/accuracy.md); --replicas >= 3 gives error bars")
    return 0


class _warnings_as_lines:
    """Show the run's warnings (e.g. :class:`dsmc.cellsize.CellSizeWarning`) as one line each,
    ``<prog>: warning: ...`` on stderr, instead of Python's file:line form."""

    def __init__(self, prog: str):
        self.prog = prog

    def __enter__(self):
        import warnings

        self._old = warnings.showwarning
        prog = self.prog

        def show(message, category, filename, lineno, file=None, line=None):
            import sys

            print(f"{prog}: warning: {message}", file=sys.stderr, flush=True)

        warnings.showwarning = show
        return self

    def __exit__(self, *exc):
        import warnings

        warnings.showwarning = self._old
        return False


def mode_rate_line(scene, summary) -> str | None:
    """'seeded mode: lambda = ... +- ... (linear theory ...)' or None without a seeded mode."""
    import numpy as np

    from ..rates import fit_mode_rate
    from ..rates import linear_rate

    rows = summary["rows"]
    if "mode_real" not in rows[0][0]:
        return None
    n = min(len(r) for r in rows)
    s = np.array([rows[0][i]["scaled_time"] for i in range(n)])
    A = np.array([[r[i]["mode_real"] for i in range(n)] for r in rows])
    th = np.array([[r[i]["theta_mean"] for i in range(n)] for r in rows])
    try:
        fit = fit_mode_rate(s, A, summary["particles"], th)
    except ValueError as exc:
        return f"seeded mode: no rate ({exc})"
    lam = linear_rate(scene)
    return (f"seeded mode: lambda = {fit.rate:.5g} +- {fit.stderr:.2g} ({fit.error_kind}, {fit.replicas} replicas, "
            f"s in [{fit.s_from:.3g}, {fit.s_to:.3g}]) per 1/nu_H; linear theory {lam:.5g} "
            f"({fit.sigmas(lam):.1f} standard errors, {100 * (fit.rate / lam - 1):+.1f} %)")
