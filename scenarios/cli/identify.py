"""``pam-axis identify WHAT DATA --out DIR``: fit characteristics of the plant to measurements of a rig.

One subcommand per characteristic (:data:`SUBCOMMANDS`). Each writes into ``--out DIR`` (absent or empty; with
``--overwrite`` a previous result of these three files is replaced):
``identified.toml`` (a partial plant parameter file holding what was fitted, each value with its unit and
source ``identified from <files>, <date>, +-<standard error>``), ``report.md`` (parameters with start value,
identified value and standard error; residuals; correlation matrix; warnings) and ``figure.png``. The data
are validated before any fitting; bad data or a used ``--out`` give a one-line error, exit code 2 and nothing
written. The directory appears complete or not at all.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pam_axis.atomic import Reservation


@dataclass(frozen=True)
class Subcommand:
    """A subcommand of ``identify``.

    The module and the function in it that adds its arguments (and sets ``handler``), and its one-line help.
    """

    module: str
    help: str
    add_arguments: str = "add_arguments"


#: The subcommands, in the order ``pam-axis identify --help`` lists them. Their modules are imported only
#: when ``identify`` runs and must keep heavy imports (scipy, matplotlib, numba) inside the handlers.
SUBCOMMANDS: dict[str, Subcommand] = {
    "force": Subcommand(
        "pam_axis.scenarios.cli.identify_static",
        "force characteristic, eq. (7), from tensile-bench data",
        "add_force_arguments",
    ),
    "volume": Subcommand(
        "pam_axis.scenarios.cli.identify_static",
        "volume characteristic, eq. (5), from volume-bench data",
        "add_volume_arguments",
    ),
    "valve": Subcommand(
        "pam_axis.scenarios.cli.identify_static",
        "valve characteristic (ISO 6358: C_max, b, overlap, leakage) from flow-bench data",
        "add_valve_arguments",
    ),
    "dynamics": Subcommand(
        "pam_axis.scenarios.cli.identify_dynamics",
        "plant parameters from rig recordings (prediction error over short windows)",
        "add_dynamics_arguments",
    ),
}

TOML_FILE = "identified.toml"
REPORT_FILE = "report.md"
FIGURE_FILE = "figure.png"
OUTPUT_FILES = (TOML_FILE, REPORT_FILE, FIGURE_FILE)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Declare the subcommands of ``pam-axis identify``."""
    p.description = (
        "Fit characteristics of the plant to measurements; each subcommand writes identified.toml (a partial "
        "plant parameter file), report.md and figure.png into --out DIR (absent or empty). Bad data: exit 2, "
        "one line, nothing written."
    )
    sub = p.add_subparsers(dest="what", metavar="WHAT", required=True)
    for name, command in SUBCOMMANDS.items():
        q = sub.add_parser(name, help=command.help, description=command.help)
        getattr(importlib.import_module(command.module), command.add_arguments)(q)


def add_out_argument(p: argparse.ArgumentParser) -> None:
    """``--out DIR``, the same for every subcommand."""
    p.add_argument(
        "--out",
        metavar="DIR",
        required=True,
        help=f"result directory, absent or empty: {', '.join(OUTPUT_FILES)}",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a previous result in --out (only a folder holding these files); the old one stays "
        "until the new one is complete",
    )


def today() -> str:
    """Return the UTC date, as the sources in ``identified.toml`` give it."""
    return _dt.datetime.now(_dt.UTC).date().isoformat()


def write_outputs(
    reservation: Reservation,
    *,
    toml_text: str,
    report_text: str,
    draw_figure: Callable[[Path], None],
) -> Path:
    """Write ``identified.toml``, ``report.md`` and the figure (``draw_figure(path)``) into ``--out``.

    All or nothing: a hidden temporary directory next to it, renamed into place once every file is complete.
    The command holds ``--out`` reserved (:func:`pam_axis.scenarios.outputs.results.reserve_out_dir`) from
    before it reads its data until the files are in place.
    """
    from pam_axis.atomic import write_file

    with reservation.directory() as tmp:
        write_file(tmp / TOML_FILE, toml_text)
        write_file(tmp / REPORT_FILE, report_text)
        draw_figure(tmp / FIGURE_FILE)
    return reservation.path
