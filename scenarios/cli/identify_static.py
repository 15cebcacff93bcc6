"""``pam-axis identify force|volume|valve BENCH.csv --out DIR``: the static characteristics from bench data.

Bench files are CSV, Parquet or MATLAB ``.mat`` (:mod:`pam_axis.tables`).

- ``force``: columns ``contraction_m`` (dl_M >= 0), ``pressure_pa`` (absolute), ``force_n``; least squares of
  eq. (7) with the paper's degrees (``--degrees 3,4``);
- ``volume``: columns ``contraction_m``, ``pressure_pa``, ``volume_m3``; eq. (5) with B(1 bar) = 1;
- ``valve``: columns ``voltage_v``, ``upstream_pa``, ``downstream_pa``, ``mass_flow_kg_s`` (positive into the
  muscle); the twin's ISO 6358 valve model.

The fits live in :mod:`pam_axis.twin.identification`; this module reads the options, validates everything
first (bad data: exit 2, one line, nothing written), fits and writes the result directory.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable
from typing import Any

from pam_axis.errors import input_context
from pam_axis.scenarios.cli.identify import OUTPUT_FILES, add_out_argument, today, write_outputs
from pam_axis.scenarios.cli.main import EXIT_OK

#: What a bench file may be (:mod:`pam_axis.tables`).
_TABLE = "CSV, Parquet or MATLAB .mat file with the columns"


def _degrees(text: str) -> tuple[int, int]:
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        return int(parts[0]), int(parts[1])
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give the two degrees as M,N (e.g. 3,4)") from None


def _muscle_length_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--muscle-length-m",
        type=float,
        default=None,
        metavar="L",
        help="uncontracted muscle length l_M the contractions are relative to, m (parameter set: 0.8)",
    )


def add_force_arguments(p: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``pam-axis identify force``."""
    p.add_argument("bench", metavar="BENCH.csv", help=f"{_TABLE}: contraction_m, pressure_pa, force_n")
    add_out_argument(p)
    p.add_argument(
        "--degrees",
        type=_degrees,
        default=(3, 4),
        metavar="M,N",
        help="degrees of the polynomials alpha_m (m <= M) and beta_n (n <= N) of eq. (7) (paper: 3,4)",
    )
    _muscle_length_argument(p)
    p.set_defaults(handler=run_force)


def add_volume_arguments(p: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``pam-axis identify volume``."""
    p.add_argument("bench", metavar="BENCH.csv", help=f"{_TABLE}: contraction_m, pressure_pa, volume_m3")
    add_out_argument(p)
    _muscle_length_argument(p)
    p.set_defaults(handler=run_volume)


def add_valve_arguments(p: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``pam-axis identify valve``."""
    p.add_argument(
        "bench",
        metavar="FLOW.csv",
        help=f"{_TABLE}: voltage_v, upstream_pa, downstream_pa, mass_flow_kg_s (positive into the muscle)",
    )
    add_out_argument(p)
    p.add_argument(
        "--supply-pa",
        type=float,
        default=None,
        metavar="P",
        help="supply-port pressure while venting rows were measured, Pa absolute (parameter set: 7e5)",
    )
    p.add_argument(
        "--exhaust-pa",
        type=float,
        default=None,
        metavar="P",
        help="exhaust-port pressure while filling rows were measured, Pa absolute (parameter set: 1e5)",
    )
    p.set_defaults(handler=run_valve)


def _muscle(args: argparse.Namespace) -> Any:
    from pam_axis.twin.params import Muscle

    muscle = Muscle()
    if args.muscle_length_m is not None:
        with input_context("--muscle-length-m"):
            muscle = dataclasses.replace(muscle, length=args.muscle_length_m)
    return muscle


def _figures() -> Any:
    """Return the figure module (matplotlib), imported once the data are fitted, not for a refusal."""
    from pam_axis.scenarios.outputs.identification import figures

    return figures


def _identify(
    args: argparse.Namespace, read: Callable[[], Any], fit: Callable[[Any], Any], figure: Any
) -> int:
    """Validate (data and --out), fit, write, print the summary."""
    from pam_axis.scenarios.outputs.results import reserve_out_dir

    # --out is checked, and held against other writers, before the data are read
    with reserve_out_dir(args.out, overwrite=args.overwrite, files=OUTPUT_FILES) as reservation:
        data = read()
        result = fit(data)

        from pam_axis.scenarios.outputs.identification.figures import save_figure
        from pam_axis.scenarios.outputs.identification.report import format_report
        from pam_axis.scenarios.outputs.identification.toml_out import identified_toml

        date = today()
        out = write_outputs(
            reservation,
            toml_text=identified_toml(result, date),
            report_text=format_report(result, date),
            draw_figure=lambda path: save_figure(figure(data, result), path),
        )
    print(f"{result.title}: {len(data)} points from {data.path}")
    for e in result.fitted:
        print(f"  {e.name:<28} {e.value:>14.6g} +- {e.std_error:<10.3g} {e.unit}")
    unit = result.residual_unit
    print(f"  residual rms {result.residual_rms:.4g} {unit}, max {result.residual_max:.4g} {unit}")
    for w in result.warnings:
        print(f"  warning: {w}")
    print(f"wrote {out}/ (identified.toml, report.md, figure.png)")
    return EXIT_OK


def run_force(args: argparse.Namespace) -> int:
    """``identify force``."""
    from pam_axis.twin.identification import force

    muscle = _muscle(args)
    return _identify(
        args,
        read=lambda: force.read_force_bench(args.bench, muscle, args.degrees),
        fit=lambda data: force.fit_force(data, muscle, args.degrees),
        figure=lambda data, result: _figures().force_figure(data, result, muscle),
    )


def run_volume(args: argparse.Namespace) -> int:
    """``identify volume``."""
    from pam_axis.twin.identification import volume

    muscle = _muscle(args)
    return _identify(
        args,
        read=lambda: volume.read_volume_bench(args.bench, muscle),
        fit=lambda data: volume.fit_volume(data, muscle),
        figure=lambda data, result: _figures().volume_figure(data, result, muscle),
    )


def run_valve(args: argparse.Namespace) -> int:
    """``identify valve``."""
    from pam_axis.twin.identification import valve
    from pam_axis.twin.params import Supply, Valve

    with input_context("--supply-pa/--exhaust-pa"):
        supply = Supply(
            **{
                k: v
                for k, v in (("supply_pressure", args.supply_pa), ("exhaust_pressure", args.exhaust_pa))
                if v is not None
            }
        )
    ports = valve.PortPressures.nominal(supply)
    start = Valve()
    return _identify(
        args,
        read=lambda: valve.read_valve_bench(args.bench, start),
        fit=lambda data: valve.fit_valve(data, start, ports),
        figure=lambda data, result: _figures().valve_figure(data, result, start, ports),
    )
