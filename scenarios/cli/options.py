"""Options that several commands share, declared once: the plant's, the controller's, the recording, the pace.

``run`` takes the plant and the controller options, ``serve`` (the twin as a rig) the plant options and
``control`` (the controller on a rig) the controller options; :func:`apply_overrides` puts whichever a
command has into its scenario.
"""

from __future__ import annotations

import argparse
import contextlib
import os
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from pam_axis.errors import InputError, input_context, shown
from pam_axis.scenarios.schema.scenario import Scenario

__all__ = [
    "add_controller_options",
    "add_plant_options",
    "add_realtime_options",
    "add_recording_option",
    "apply_overrides",
    "check_recording_path",
    "reserve_recording",
    "write_recording",
]


def add_plant_options(p: argparse.ArgumentParser) -> None:
    """Add ``--plant``, ``--mass-kg``, ``--duration-s`` and ``--seed``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser.
    """
    p.add_argument("--mass-kg", type=float, metavar="X", help="carriage mass of the plant, kg")
    p.add_argument(
        "--duration-s", type=float, metavar="T", help="simulated time, s (events after it are dropped)"
    )
    p.add_argument("--seed", type=int, metavar="N", help="seed of the sensor noise")
    p.add_argument("--plant", metavar="FILE.toml", help="plant parameter file of the twin (partial files ok)")


def add_controller_options(p: argparse.ArgumentParser) -> None:
    """Add ``--no-observer``, ``--controller-model``, ``--method`` and ``--mass-estimation``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser.
    """
    from pam_axis.control.config import METHODS

    p.add_argument("--no-observer", action="store_true", help="switch the disturbance observer off")
    p.add_argument(
        "--controller-model",
        metavar="FILE.toml",
        help="parameter file of the controller's nominal model (e.g. identified.toml)",
    )
    p.add_argument(
        "--method",
        choices=METHODS,
        help="NMPC method: paper (end-point Newton step, default) or rti (stage-cost real-time iteration)",
    )
    p.add_argument(
        "--mass-estimation",
        action="store_true",
        help="estimate the carriage mass online and feed it to the control model",
    )


def add_recording_option(p: argparse.ArgumentParser) -> None:
    """Add ``--recording FILE``: what the rig's logger writes, the format ``identify dynamics`` reads.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser.
    """
    p.add_argument(
        "--recording",
        metavar="FILE.csv",
        help="also write the rig logger's recording: t_s, valve voltages, encoder and pressure readings "
        "(.csv, .parquet or .mat)",
    )


def add_realtime_options(p: argparse.ArgumentParser) -> None:
    """Add ``--cpu N`` and ``--sched-fifo`` (what a paced loop may ask of the operating system).

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser.
    """
    p.add_argument("--cpu", type=int, metavar="N", help="pin the process to CPU N while it runs the loop")
    p.add_argument(
        "--sched-fifo",
        action="store_true",
        help="ask for SCHED_FIFO real-time priority (needs root or CAP_SYS_NICE; runs without it otherwise)",
    )


def apply_overrides(scenario: Scenario, args: argparse.Namespace) -> Scenario:
    """Return the scenario with the plant and controller options the command has (and the user gave).

    Parameters
    ----------
    scenario : Scenario
        The scenario as loaded.
    args : argparse.Namespace
        The parsed options; those the command does not have are skipped.

    Returns
    -------
    Scenario
        The scenario with the overrides; a bad value raises :class:`~pam_axis.errors.InputError` naming its
        option.
    """

    def given(name: str) -> object:
        return getattr(args, name, None)

    options = (
        ("--mass-kg", "carriage_mass_kg", given("mass_kg")),
        ("--duration-s", "duration_s", given("duration_s")),
        ("--seed", "seed", given("seed")),
        ("--no-observer", "observer", False if given("no_observer") else None),
        ("--method", "method", given("method")),
        ("--mass-estimation", "mass_estimation", True if given("mass_estimation") else None),
    )
    for flag, name, value in options:
        if value is None:
            continue
        with input_context(flag):
            scenario = scenario.with_overrides(**{name: value})
    return scenario


def _refuse_inside(recording: str | Path, out: str | Path) -> None:
    if Path(os.path.abspath(recording)).is_relative_to(Path(os.path.abspath(out))) or Path(
        recording
    ).resolve().is_relative_to(Path(out).resolve()):
        raise InputError(
            f"--recording {shown(str(recording))}: is inside --out {shown(str(out))}, which holds only the "
            "run's own files; name a file outside it"
        )


def check_recording_path(value: str | None, overwrite: bool, out: str | None = None) -> Path | None:
    """Check ``--recording FILE``: a recording format, a file that may be written (or replaced).

    Parameters
    ----------
    value : str | None
        The option's value (None: not given).
    overwrite : bool
        ``--overwrite``: an existing file may be replaced.
    out : str | None
        ``--out`` if given: a recording inside it is refused (it would replace the run's own files, or be
        deleted with them).

    Returns
    -------
    Path | None
        The file to write, or None.
    """
    if value is None:
        return None
    from pam_axis.atomic import check_output
    from pam_axis.twin.recording import SUFFIXES

    if Path(value).suffix.lower() not in SUFFIXES:
        raise InputError(f"--recording {shown(value)}: must name a {', '.join(SUFFIXES)} file")
    if out is not None:
        _refuse_inside(value, out)
    return check_output(
        value,
        flag="--recording",
        kind="file",
        existing="replace" if overwrite else "refuse",
        make_parents=False,  # written at the end of the run: its folder must be there from the start
    )


@contextlib.contextmanager
def reserve_recording(path: Path | None, overwrite: bool, out: Path) -> Iterator[Path | None]:
    """Hold the ``--recording`` file (:func:`check_recording_path`) against other writers for the run.

    A second process writing the same file is refused at once (and, should one get past the lock, the file
    is created exclusively without ``--overwrite``: :func:`write_recording`); a file inside the result
    directory ``out`` is refused, since it would replace the run's own files or be deleted with them.

    Parameters
    ----------
    path : Path | None
        The checked file (None: no recording).
    overwrite : bool
        ``--overwrite``.
    out : Path
        The run's result directory (as reserved).

    Yields
    ------
    Path | None
        The file to write.
    """
    if path is None:
        yield None
        return
    from pam_axis.atomic import reserve

    _refuse_inside(path, out)
    existing = "replace" if overwrite else "refuse"
    with reserve(path, flag="--recording", kind="file", existing=existing, make_parents=False) as held:
        yield held.path


def write_recording(path: Path, series: Mapping[str, Any], overwrite: bool) -> None:
    """Write the logger's recording of a run's ``series`` to ``path`` (its format by the suffix).

    Without ``overwrite`` the file is created exclusively: one that appeared meanwhile is not replaced.
    """
    from pam_axis.atomic import write_file
    from pam_axis.twin.recording import recording_bytes, recording_columns

    write_file(path, recording_bytes(recording_columns(series), path.suffix), replace=overwrite)
