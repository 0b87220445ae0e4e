"""Command-line plumbing shared by the ``granhydro`` and ``dsmc`` commands.

Each sub-command lives in its own module exposing ``add_parser(subparsers)``
(which registers its arguments and sets ``func``) and keeps heavy imports inside
the function it runs, so ``--help`` and bad-argument errors stay instant.

Bad input gives exit status 2 and a single line on stderr; nothing is written.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

EXIT_BAD_INPUT = 2
EXIT_RUN_FAILED = 1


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
    parser = build_parser(prog, description, modules)
    args = parser.parse_args(argv)
    try:
        rc = args.func(args)
    except (UsageError, ValueError, TypeError, FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__
        print(f"{prog} {args.command}: error: {msg}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return int(rc or 0)
