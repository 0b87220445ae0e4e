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


def reparse_case_items(args: argparse.Namespace, prog: str, add_options) -> list[str]:
    """Options may follow the case file: parse ``args.items`` (an argparse REMAINDER) again.

    ``add_options(parser)`` registers the command's options on a fresh parser; every option
    found in the remainder overrides ``args``.  Returns the positional items left over
    (the case file, then ``section.key=value`` overrides).
    """
    rest = OneLineParser(prog=prog)
    add_options(rest)
    rest.add_argument("items", nargs="*")
    more = rest.parse_intermixed_args(args.items)
    for k, v in vars(more).items():
        if k != "items" and v not in (None, False):
            setattr(args, k, v)
    return list(more.items)


def split_case_items(items: list[str], default_case: str | None = None) -> tuple[str | None, list[str]]:
    """``(case, overrides)`` from positional items: an optional case file, then ``section.key=value``."""
    items = list(items)
    case = items.pop(0) if items and "=" not in items[0] else default_case
    bad = [x for x in items if "=" not in x]
    if bad:
        raise UsageError(f"{bad[0]!r} is not an override section.key=value (only one case file may be given)")
    return case, items
