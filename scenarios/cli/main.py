"""The ``pam-axis`` command line.

Each subcommand lives in its own module that exposes ``register(subparsers)``; the handler it sets with
``set_defaults(handler=...)`` returns the process exit code: 0 ok, 2 bad input, 1 the run failed.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Command:
    """A subcommand: the module that implements it and its one-line help."""

    module: str
    help: str
    #: ``"resolve"`` where the command replaces options that a library adds (``run``: Rerun's ``--save``).
    conflict_handler: str = "error"


#: The subcommands, in the order ``--help`` lists them. A command's module (``add_arguments(parser)`` and the
#: handler it sets with ``set_defaults(handler=...)``) is imported only when that command is run, so that
#: ``pam-axis --help`` and ``pam-axis list`` do not load MuJoCo, numba or Rerun.
COMMANDS: dict[str, Command] = {
    "params": Command(
        "pam_axis.scenarios.cli.params", "print the plant parameter set (SI, with units and sources)"
    ),
    "list": Command("pam_axis.scenarios.cli.listing", "list the built-in scenarios"),
    "run": Command(
        "pam_axis.scenarios.cli.run",
        "run a scenario headless and write its result files",
        conflict_handler="resolve",
    ),
    "sweep": Command(
        "pam_axis.scenarios.cli.sweep",
        "run a scenario over a grid / Monte Carlo sample of plant and controller variations",
    ),
    "replay": Command(
        "pam_axis.scenarios.cli.replay",
        "drive the twin open loop with recorded valve voltages (CSV) and write its time series",
    ),
    "identify": Command(
        "pam_axis.scenarios.cli.identify",
        "fit the plant's characteristics to bench data: identified.toml, report.md, figure.png",
    ),
}

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2


class BadInput(Exception):
    """A user error: reported as one line on stderr with exit code 2, no traceback."""


def _chosen_command(argv: Sequence[str]) -> str | None:
    """The subcommand named on the command line (the first word that is not an option), if any."""
    for word in argv:
        if not word.startswith("-"):
            return word if word in COMMANDS else None
    return None


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The argument parser; the full arguments of the command named in ``argv`` (all commands if ``None``)."""
    parser = argparse.ArgumentParser(
        prog="pam-axis",
        description="Digital twin of a pneumatic-muscle linear axis with its NMPC.",
    )
    if argv is None or "--version" in argv:
        from pam_axis.provenance import version_line

        parser.add_argument("--version", action="version", version=version_line())
    else:
        parser.add_argument(
            "--version", action="store_true", help="print the versions of pam-axis and its libraries"
        )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    chosen = None if argv is None else _chosen_command(argv)
    for name, command in COMMANDS.items():
        p = sub.add_parser(name, help=command.help, conflict_handler=command.conflict_handler)
        if argv is None or name == chosen:
            importlib.import_module(command.module).add_arguments(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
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
