"""Command-line plumbing shared by the ``granhydro`` and ``dsmc`` commands.

Each sub-command lives in its own module exposing ``add_parser(subparsers)``
(which registers its arguments and sets ``func``) and keeps heavy imports inside
the function it runs, so ``--help`` and bad-argument errors stay instant.

Bad input gives exit status 2 and a single line on stderr; nothing is written.

Signals: every command runs inside :func:`granhydro.run.signals.signals_as_interrupt`, so SIGTERM
(timeout, scancel, batch systems) and a SIGINT that was ignored at start (a background job of a
script) reach the command as Ctrl-C does; a run loop takes them at the end of a step (an
``interrupt`` checkpoint).  An interrupted command exits 128 + signal: 130 (SIGINT), 143 (SIGTERM).

Restart: ``--restart DIR`` (:func:`add_restart_option`, :func:`restart_dir`) is the documented
form for every command that continues a run; ``--restart --out DIR`` is accepted as well.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

EXIT_BAD_INPUT = 2
EXIT_RUN_FAILED = 1
#: The exit status of a command stopped by Ctrl-C (128 + SIGINT); SIGTERM gives 143 (see dispatch).
EXIT_INTERRUPTED = 130


class UsageError(Exception):
    """Bad input found after parsing (a case file, a value): exit 2, one line."""


class OneLineParser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line (``prog: error: ...``), exit 2."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def build_parser(prog: str, description: str, modules: Sequence[str]) -> argparse.ArgumentParser:
    parser = OneLineParser(prog=prog, description=description)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    sub.required = True
    for name in modules:
        importlib.import_module(name).add_parser(sub)
    return parser


def dispatch(prog: str, description: str, modules: Sequence[str], argv: Sequence[str] | None = None) -> int:
    from .run.signals import exit_status, last_signal, reset_last_signal, signal_name, signals_as_interrupt

    parser = build_parser(prog, description, modules)
    args = parser.parse_args(argv)
    reset_last_signal()
    try:
        with signals_as_interrupt():
            rc = args.func(args)
    except (UsageError, ValueError, TypeError, FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__
        print(f"{prog} {args.command}: error: {msg}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # stdout closed early (``granhydro dispersion ... | head``): not an error of the command
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # the interpreter's final flush goes nowhere instead of raising
        return 0
    except KeyboardInterrupt:  # a command without its own interrupt path
        print(f"{prog} {args.command}: interrupted ({signal_name(last_signal())})", file=sys.stderr)
        return exit_status(last_signal())
    rc = int(rc or 0)
    if rc == EXIT_INTERRUPTED and last_signal() is not None:
        rc = exit_status(last_signal())  # 143 when the interrupt was a SIGTERM
    return rc


def add_restart_option(p, what: str = "the run") -> None:
    """``--restart [DIR]``: continue ``what`` in DIR from its latest checkpoint (see :func:`restart_dir`)."""
    p.add_argument("--restart", nargs="?", const=True, default=None, metavar="DIR",
                   help=f"continue {what} in DIR from its latest checkpoint(s); the case is DIR/case.toml (a case "
                   "file or overrides given as well must resolve to the same case; stop.* may change, to run further). "
                   "'--restart --out DIR' works too")


def restart_dir(args: argparse.Namespace, items: list[str] | None = None, default_out: str | None = None) -> str | None:
    """The folder ``--restart`` continues (``None``: not a restart); call after parsing.

    Accepts ``--restart DIR`` (documented) and ``--restart --out DIR``; both together must name
    the same folder; a bare ``--restart`` without ``--out`` continues ``default_out`` (the
    case's ``output.dir`` for ``granhydro run``; ``None``: refused).  A ``--restart`` value that is
    a case file (``*.toml``, an existing file) or an override (``a.b=c``) was not the folder: it is
    put back at the front of ``items`` (when given).
    """
    from pathlib import Path

    r = getattr(args, "restart", None)
    if r is None or r is False:
        return None
    out = getattr(args, "out", None)
    if isinstance(r, str) and (r.endswith(".toml") or "=" in r or Path(r).is_file()):
        if items is not None:
            items.insert(0, r)
        r = True
    if r is True:
        if out is None and default_out is None:
            raise UsageError("--restart needs the run folder: --restart DIR (or --restart --out DIR)")
        return str(out if out is not None else default_out)
    if out is not None and Path(out) != Path(r):
        raise UsageError(f"--out {out} differs from --restart {r}: a restart writes into its own folder")
    return str(r)


def reparse_case_items(args: argparse.Namespace, prog: str, add_options) -> list[str]:
    """Options may follow the case file: parse ``args.items`` (an argparse REMAINDER) again.

    ``add_options(parser)`` registers the command's options on a fresh parser; every option
    found in the remainder overrides ``args``.  Returns the positional items left over
    (the case file, then ``section.key=value`` overrides).
    """
    rest = OneLineParser(prog=prog)
    add_options(rest)
    for action in rest._actions:  # only the options given in the remainder reach the namespace (a given 0 too)
        if action.dest != "help":
            action.default = argparse.SUPPRESS
    rest.add_argument("items", nargs="*")
    more = rest.parse_intermixed_args(args.items)
    for k, v in vars(more).items():
        if k == "items":
            continue
        before = getattr(args, k, None)
        setattr(args, k, before + v if isinstance(v, list) and isinstance(before, list) else v)  # append options add up
    return list(more.items)


def split_case_items(items: list[str], default_case: str | None = None) -> tuple[str | None, list[str]]:
    """``(case, overrides)`` from positional items: an optional case file, then ``section.key=value``."""
    items = list(items)
    case = items.pop(0) if items and "=" not in items[0] else default_case
    bad = [x for x in items if "=" not in x]
    if bad:
        raise UsageError(f"{bad[0]!r} is not an override section.key=value (only one case file may be given)")
    return case, items


def case_source(case: str | None) -> tuple[str, str]:
    """``(TOML text, name)`` of a case: a file path or a packaged case name (``None``: the default case).

    The same lookup as :func:`granhydro.scene.load_scene`, for commands that read the text
    themselves (``sweep``).  A missing case raises ``FileNotFoundError`` naming it.
    """
    from pathlib import Path

    from .scene import DEFAULT_CASE, packaged_case

    if case is None:
        return packaged_case(DEFAULT_CASE), Path(DEFAULT_CASE).stem
    p = Path(case)
    if p.is_file():
        return p.read_text(encoding="utf-8"), p.stem
    try:
        return packaged_case(p.name), p.stem
    except (FileNotFoundError, OSError):
        raise FileNotFoundError(f"case file {str(case)!r} does not exist (nor is it a packaged case)") from None


def load_case(case: str | None, overrides=(), cost=None):
    """The scene of a command's CASE and overrides, with the checks every command shares.

    Bad keys or values: :class:`UsageError` (exit 2) naming them (with the closest valid key).
    A box unit changed without its length (``domain.length_unit=sigma`` keeping ``length = 3``):
    refused, with the reason and, when ``cost(scene) -> str`` is given, the cost estimate.
    """
    import tomllib

    from .run.preflight import length_unit_problem
    from .scene import SceneError, load_scene

    try:
        scene = load_scene(case, overrides)
    except SceneError as exc:
        raise UsageError(str(exc)) from None
    text, _ = case_source(case)
    problem = length_unit_problem(tomllib.loads(text), overrides)
    if problem:
        if cost is not None:
            try:
                problem += f" (as given: {cost(scene)})"
            except Exception:  # noqa: BLE001 - the estimate is a courtesy
                pass
        raise UsageError(problem)
    return scene
