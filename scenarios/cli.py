"""The ``pam-axis`` command line.

Each subcommand lives in its own module that exposes ``register(subparsers)``; the handler it sets with
``set_defaults(handler=...)`` returns the process exit code: 0 ok, 2 bad input, 1 the run failed.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

#: Modules that contribute subcommands, in the order ``--help`` lists them.
SUBCOMMAND_MODULES = (
    "scenarios.cmd_params",
    "scenarios.cmd_list",
    "scenarios.cmd_run",
    "scenarios.cmd_sweep",
    "scenarios.cmd_replay",
)

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2


class BadInput(Exception):
    """A user error: reported as one line on stderr with exit code 2, no traceback."""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="pam-axis",
        description="Digital twin of a pneumatic-muscle linear axis with its NMPC.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args))
    except BadInput as exc:
        print(f"pam-axis: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("pam-axis: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
