"""The ``pam-axis`` command line.

Each subcommand lives in its own module (:data:`COMMANDS`) that exposes ``add_arguments(parser)``; the handler
it sets with ``set_defaults(handler=...)`` returns the process exit code (:data:`EXIT_CODES`). :func:`main` is
the one place that turns what escapes a handler into an exit code and one line on stderr.
A handler lets every :class:`pam_axis.errors.PamAxisError` propagate as it is raised (nothing re-wraps it):
:func:`main` catches that one base and reports an :class:`~pam_axis.errors.InputError` (exit 2) or a
:class:`~pam_axis.errors.RunError` (exit 1) as one line on stderr.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
import threading
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from pam_axis.errors import InputError, PamAxisError, RunError, one_line


@dataclass(frozen=True)
class Command:
    """A subcommand: the module that implements it and its one-line help."""

    module: str
    help: str


#: The subcommands, in the order ``--help`` lists them. A command's module (``add_arguments(parser)`` and the
#: handler it sets with ``set_defaults(handler=...)``) is imported only when that command is run, so that
#: ``pam-axis --help`` and ``pam-axis list`` do not load MuJoCo, numba or Rerun.
COMMANDS: dict[str, Command] = {
    "params": Command(
        "pam_axis.scenarios.cli.params", "print the plant parameter set (SI, with units and sources)"
    ),
    "list": Command("pam_axis.scenarios.cli.listing", "list the built-in scenarios"),
    "run": Command("pam_axis.scenarios.cli.run", "run a scenario headless and write its result files"),
    "sweep": Command(
        "pam_axis.scenarios.cli.sweep",
        "run a scenario over a grid / Monte Carlo sample of plant and controller variations",
    ),
    "compare": Command(
        "pam_axis.scenarios.cli.compare",
        "overlay several runs of one scenario in one figure with a table of their metrics",
    ),
    "replay": Command(
        "pam_axis.scenarios.cli.replay",
        "drive the twin open loop with recorded valve voltages (CSV) and write its time series",
    ),
    "serve": Command(
        "pam_axis.scenarios.cli.serve", "run a scenario's twin as a rig for a controller over UDP"
    ),
    "control": Command(
        "pam_axis.scenarios.cli.control", "run a scenario's controller against a rig (or 'serve') over UDP"
    ),
    "identify": Command(
        "pam_axis.scenarios.cli.identify",
        "fit the plant's characteristics to bench data or rig recordings (identified.toml, report.md, "
        "figure.png)",
    ),
}

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, as a shell reports a pipeline whose reader went away
EXIT_INTERRUPTED = 130  # 128 + SIGINT (Ctrl-C)
EXIT_TERMINATED = 143  # 128 + SIGTERM

#: Every exit code of ``pam-axis``, as ``--help`` and the README list them.
EXIT_CODES = {
    EXIT_OK: "success",
    EXIT_FAILED: "the run failed (e.g. diverged; the message names the sim time); its files are kept",
    EXIT_BAD_INPUT: "bad input (one-line message, nothing written)",
    EXIT_INTERNAL: "internal error (one line; --traceback or PAM_AXIS_TRACEBACK=1 shows the trace)",
    EXIT_INTERRUPTED: "interrupted by Ctrl-C (SIGINT); nothing half-written is left",
    EXIT_BROKEN_PIPE: "the reader of stdout went away (e.g. '| head'); quiet",
    EXIT_TERMINATED: "terminated by SIGTERM; handled like Ctrl-C",
}
#: Environment variable that makes an internal error print its full traceback.
TRACEBACK_ENV = "PAM_AXIS_TRACEBACK"


#: Delay before a signal that landed inside a native callback is sent again, s.
REDELIVER_S = 0.005


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that it unwinds (and cleans up) exactly like Ctrl-C."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated


def _redeliver_interrupts(unraisable: Any) -> None:
    """``sys.unraisablehook`` while a command runs: a Ctrl-C or SIGTERM is never lost.

    A signal whose handler runs inside a callback from native code (numba's compiler calls back into Python
    through ctypes) raises where Python can only report the exception and go on. The signal is sent again a
    moment later (from a timer thread: raised here, its handler would run inside this hook, still in the
    callback), so that its handler runs once the callback has returned and the command unwinds as it should.
    """
    exc = unraisable.exc_value
    if isinstance(exc, KeyboardInterrupt):
        signum = signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT
        timer = threading.Timer(REDELIVER_S, signal.raise_signal, (signum,))
        timer.daemon = True
        timer.start()
        return
    sys.__unraisablehook__(unraisable)


#: The error of a bad command-line option: :class:`pam_axis.errors.InputError` itself (an alias, kept for the
#: command modules that import it from here).
BadInput = InputError


def _chosen_command(argv: Sequence[str]) -> str | None:
    """Return the subcommand named on the command line (the first word that is not an option), if any."""
    for word in argv:
        if not word.startswith("-"):
            return word if word in COMMANDS else None
    return None


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """Build the argument parser: the full arguments of the command named in ``argv`` (all if ``None``)."""
    parser = argparse.ArgumentParser(
        prog="pam-axis",
        description="Digital twin of a pneumatic-muscle linear axis with its NMPC.",
        epilog="exit codes: " + "; ".join(f"{code} {text}" for code, text in EXIT_CODES.items()),
    )
    parser.add_argument(
        "--traceback",
        action="store_true",
        help=f"show the full trace of an internal error (or {TRACEBACK_ENV}=1)",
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
        p = sub.add_parser(name, help=command.help)
        if argv is None or name == chosen:
            importlib.import_module(command.module).add_arguments(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code (:data:`EXIT_CODES`).

    Parameters
    ----------
    argv : Sequence[str], optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    previous = _install_sigterm()
    try:
        return int(args.handler(args))
    except PamAxisError as exc:  # every error raised on purpose: bad input (exit 2) or a failed run (exit 1)
        if isinstance(exc, RunError):
            print(f"pam-axis: {one_line(str(exc))}", file=sys.stderr)
            return EXIT_FAILED
        print(f"pam-axis: error: {one_line(str(exc))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Terminated:
        print("pam-axis: terminated (SIGTERM)", file=sys.stderr)
        return EXIT_TERMINATED
    except KeyboardInterrupt:
        print("pam-axis: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        _silence_stdout()
        return EXIT_BROKEN_PIPE
    except Exception as exc:  # the one guard: any other escape is a bug, reported in one line
        if getattr(args, "traceback", False) or os.environ.get(TRACEBACK_ENV, "") not in ("", "0"):
            traceback.print_exc()
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        print(
            f"pam-axis: internal error: {type(exc).__name__}{': ' + first if first else ''} "
            f"(run with --traceback or {TRACEBACK_ENV}=1 for the full trace)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
    finally:
        _restore_sigterm(previous)
        _flush_stdout()


def _install_sigterm() -> object:
    """Handle SIGTERM like Ctrl-C while a command runs (main thread only); returns the previous handlers."""
    if threading.current_thread() is not threading.main_thread():
        return None
    previous = (signal.signal(signal.SIGTERM, _on_sigterm), sys.unraisablehook)
    sys.unraisablehook = _redeliver_interrupts
    return previous


def _restore_sigterm(previous: object) -> None:
    if previous is not None:
        handler, hook = previous  # type: ignore[misc]
        signal.signal(signal.SIGTERM, handler)
        sys.unraisablehook = hook


def _silence_stdout() -> None:
    """After a broken pipe: point stdout at /dev/null so that the interpreter's final flush stays quiet."""
    with contextlib.suppress(OSError, ValueError, AttributeError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


def _flush_stdout() -> None:
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        _silence_stdout()
    except (OSError, ValueError):
        pass


if __name__ == "__main__":
    sys.exit(main())
