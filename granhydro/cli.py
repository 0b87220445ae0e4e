"""The ``granhydro`` command: ``granhydro COMMAND --help`` for each command."""
from __future__ import annotations

import sys

from .cliutil import dispatch

#: Sub-command modules, in the order ``--help`` lists them.
COMMANDS = [
    "granhydro.commands.critical",
    "granhydro.commands.keys",
    "granhydro.commands.advise",
    "granhydro.commands.dispersion",
    "granhydro.commands.run",
    "granhydro.commands.plot",
    "granhydro.commands.render",
    "granhydro.commands.sweep",
    "granhydro.commands.compare",
]

DESCRIPTION = (
    "granhydro: granular hydrodynamics of inelastic hard spheres (Brey, Dufty & Santos 1997). "
    "Code units m = sigma = k_B = 1."
)


def main(argv=None) -> int:
    return dispatch("granhydro", DESCRIPTION, COMMANDS, argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
