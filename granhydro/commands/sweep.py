"""``granhydro sweep``: every combination of ``--vary`` parameters as its own case, on Dask."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _options(p) -> None:
    from ..sweep.replicas import add_distributed_options
    from ..sweep.runners import DEFAULT_RUNNER, RUNNERS

    p.add_argument(
        "--vary", action="append", default=[], metavar="NAME=SPEC",
        help="a varied parameter: NAME=START:STOP:N (N values, both ends included) or NAME=V1,V2,...; "
        "NAME may be dotted (material.alpha); repeat for a Cartesian product",
    )
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default: sweep_<case name>)")
    p.add_argument(
        "--runner", default=DEFAULT_RUNNER, choices=sorted(RUNNERS),
        help=f"what runs each case (default {DEFAULT_RUNNER}): " + ", ".join(sorted(RUNNERS)),
    )
    p.add_argument("--verify", action="store_true", help="on a rerun, check finished cases' files by sha256, not only size")
    p.add_argument("--dry-run", action="store_true", help="list the cases and their state, run nothing")
    p.add_argument("--no-plot", action="store_true", help="write summary.csv only")
    add_distributed_options(p, replicas=False)


def add_parser(sub):
    p = sub.add_parser(
        "sweep",
        help="run a case for every combination of --vary parameters (local or remote Dask cluster)",
        description=(
            "Run CASE.toml for every combination of the --vary parameters, each as its own case "
            "(folder OUT/<name>/ with its resolved case.toml; DONE.json written last), then write "
            "OUT/summary.csv and OUT/summary.png of the measured quantities beside the linear theory. "
            "A failed case is reported and the sweep goes on; a rerun skips complete cases and redoes "
            "failed or partial ones. See docs/sweeps.md."
        ),
    )
    p.add_argument("items", nargs=argparse.REMAINDER, metavar="CASE.toml [section.key=value ...]",
                   help="the base case file (or a packaged case name, e.g. cluster_2d.toml), then fixed overrides "
                   "applied to every case (options may come before or after them)")
    _options(p)
    p.set_defaults(func=run)
    return p


def _validator(runner: str):
    """The scene loader's check of a resolved case, where the runner has one."""
    from ..sweep.runners import case_parameters, linear_theory

    if runner == "linear":
        def check(text):
            prm = case_parameters(text)
            linear_theory(prm["alpha"], prm["phi"], prm["closure"], prm["L_sigma"], prm.get("transport"))
        return check
    if runner == "solver":
        def check(text):
            from ..scene import parse_scene
            from ..solver import build

            build(parse_scene(text))  # the scene and its initial state, no time step
        return check
    return None


def run(args) -> int:
    from ..cliutil import UsageError, case_source
    from ..sweep import run_sweep
    from ..sweep.engine import make_tasks
    from ..sweep.replicas import check_distributed_args, client_from_args
    from ..sweep.runners import get_runner
    from ..sweep.spec import parse_vary
    from ..sweep.tasks import case_status

    from ..cliutil import reparse_case_items, split_case_items

    case, overrides = split_case_items(reparse_case_items(args, "granhydro sweep", _options))
    if case is None:
        raise UsageError("granhydro sweep needs a case file (CASE.toml, or a packaged case name)")
    if not args.vary:
        raise UsageError("--vary NAME=SPEC is required (at least one varied parameter)")
    text, stem = case_source(case)
    if overrides:  # the fixed overrides, on the base case (each varied case then starts from it)
        import tomllib

        from ..sweep.spec import apply_overrides, dump_case, parse_value, resolve_key

        base = tomllib.loads(text)
        fixed = {}
        for item in overrides:
            key, _, value = item.partition("=")
            key = key.strip()
            if "." not in key:  # as granhydro run: a fixed override names its section
                raise UsageError(f"override {item!r} must look like section.key=value (e.g. stop.scaled_time=50)")
            try:  # a TOML value, or a bare word as a string: the --vary items' rule
                fixed[resolve_key(base, key)] = parse_value(value)
            except ValueError as exc:
                raise UsageError(f"override {item!r}: " + str(exc).replace("--vary name", "key")) from None
        text = dump_case(apply_overrides(base, fixed))
    specs = [parse_vary(s) for s in args.vary]
    out = Path(args.out) if args.out else Path(f"sweep_{stem}")
    get_runner(args.runner)
    check_distributed_args(args)
    validate = _validator(args.runner)
    tasks = make_tasks(text, specs, out, args.runner, validate=validate)  # every case checked before any work
    states = [case_status(t, verify=args.verify) for t in tasks]
    if args.dry_run:
        for t, st in zip(tasks, states):
            print(f"{st:9s} {t.outdir}")
        return 0
    todo = sum(st != "complete" for st in states)
    print(f"sweep: {len(tasks)} cases into {out}/ ({len(tasks) - todo} complete, {todo} to run), runner {args.runner}")
    try:
        with client_from_args(args, tasks=todo) as client:
            if client is not None:
                print(f"sweep: Dask {client.scheduler.address if client.scheduler else ''} with {len(client.scheduler_info()['workers'])} workers")
            result = run_sweep(text, specs, out, args.runner, client, verify=args.verify,
                               validate=None, plot=not args.no_plot)
    except OSError as exc:
        raise UsageError(str(exc)) from None
    c = result.counts
    print(
        f"sweep: {c.get('done', 0)} ran, {c.get('skipped', 0)} already complete, {c.get('failed', 0)} failed"
        + (f", {c.get('cancelled', 0)} not finished (interrupted)" if result.interrupted else "")
    )
    for o in result.failed:
        print(f"  FAILED {o.name}: {o.error}  (traceback in {out / o.name / 'FAILED.json'})", file=sys.stderr)
    print(f"sweep: summary in {out / 'summary.csv'}" + ("" if args.no_plot else f" and {out / 'summary.png'}"))
    if result.interrupted:
        print("sweep: interrupted; finished cases are intact, rerun the same command to complete the rest", file=sys.stderr)
        return 130
    return 1 if result.failed else 0
