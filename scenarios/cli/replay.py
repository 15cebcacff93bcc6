"""``pam-axis replay INPUT.csv --out DIR``: drive the twin open loop with recorded valve voltages.

Reads ``t_s, valve_left_v, valve_right_v`` (extra columns ignored) and writes ``DIR/timeseries.csv`` with the
twin's true state (and its sensor readings) after every 2 ms period. The twin starts at rest at ``--z0-m``,
with the pressures that hold it there at ``--p-mean0-bar`` (or the ones given). Exit codes: 0 ok, 2 bad input
(one-line error, nothing written), 1 the twin failed (the rows up to the failure are written, the message
names the sim time).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from pam_axis.atomic import Reservation, write_file
from pam_axis.errors import InputError
from pam_axis.scenarios.cli.main import EXIT_FAILED, EXIT_OK
from pam_axis.scenarios.outputs.results import (
    TIMESERIES_FILE,
    TIMESERIES_PARQUET_FILE,
    reserve_out_dir,
    timeseries_to_csv,
)
from pam_axis.scenarios.replay import read_input, replay
from pam_axis.tables import table_bytes
from pam_axis.twin.param_files import load_parameter_file
from pam_axis.twin.params import ATMOSPHERE_PA, BAR, PlantParameters

if TYPE_CHECKING:
    from pam_axis.twin.plant import Twin


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``pam-axis replay``."""
    p.description = __doc__.split("\n\n")[1] if __doc__ else None
    p.add_argument("input", metavar="INPUT.csv", help="columns t_s, valve_left_v, valve_right_v")
    p.add_argument("--out", metavar="DIR", required=True, help="result directory (absent or empty)")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a previous replay result in --out; the old one stays until the new one is complete",
    )
    p.add_argument("--z0-m", type=float, default=0.0, metavar="Z", help="initial carriage position, m (0)")
    p.add_argument(
        "--p-mean0-bar",
        type=float,
        default=4.0,
        metavar="P",
        help="initial mean muscle pressure, bar absolute (4); the split holds the carriage at rest",
    )
    p.add_argument("--p-left0-bar", type=float, metavar="P", help="initial left pressure, bar absolute")
    p.add_argument("--p-right0-bar", type=float, metavar="P", help="initial right pressure, bar absolute")
    p.add_argument("--plant", metavar="FILE.toml", help="plant parameter file of the twin (partial files ok)")
    p.add_argument("--mass-kg", type=float, metavar="M", help="carriage mass of the plant, kg (18)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the sensor noise (0)")
    p.set_defaults(handler=run)


def _check_options(args: argparse.Namespace, params: PlantParameters) -> None:
    """Refuse out-of-range options before anything is read or simulated."""
    if not 0 <= args.seed <= 2**32 - 1:
        raise InputError(f"--seed = {args.seed} is out of range: must be 0..{2**32 - 1}")
    lo, hi = ATMOSPHERE_PA / BAR, params.supply.supply_pressure / BAR
    for flag, value in (
        ("--p-mean0-bar", args.p_mean0_bar),
        ("--p-left0-bar", args.p_left0_bar),
        ("--p-right0-bar", args.p_right0_bar),
    ):
        if value is not None and not (math.isfinite(value) and lo <= value <= hi):
            raise InputError(f"{flag} = {value} is out of range: must be {lo:g}..{hi:g} bar absolute")
    if not math.isfinite(args.z0_m):
        raise InputError(f"--z0-m = {args.z0_m} is not finite")


def _plant(args: argparse.Namespace) -> PlantParameters:
    return PlantParameters() if args.plant is None else load_parameter_file(args.plant)


def _twin(args: argparse.Namespace, params: PlantParameters) -> Twin:
    # The parameters and the twin refuse bad values with an InputError, which main reports.
    from pam_axis.twin.plant import Twin  # MuJoCo and the compiled callbacks: only once the input is checked

    if args.mass_kg is not None:
        params = params.with_carriage_mass(args.mass_kg)
    twin = Twin(params, seed=args.seed)
    if (args.p_left0_bar is None) != (args.p_right0_bar is None):
        raise InputError("give both --p-left0-bar and --p-right0-bar, or neither")
    if args.p_left0_bar is not None:
        p_l, p_r = args.p_left0_bar * BAR, args.p_right0_bar * BAR
    else:
        p_l, p_r = twin.equilibrium_pressures(args.z0_m, args.p_mean0_bar * BAR)
    twin.reset(args.z0_m, p_l, p_r)
    return twin


#: What a replay writes: ``--overwrite`` replaces a directory holding only these.
REPLAY_FILES = (TIMESERIES_FILE, TIMESERIES_PARQUET_FILE)


def _write(out: Reservation, series: dict) -> None:
    """Write ``out/timeseries.csv`` and ``out/timeseries.parquet``, all or nothing.

    A hidden temporary directory is renamed into place.
    """
    with out.directory() as tmp:
        write_file(tmp / TIMESERIES_FILE, timeseries_to_csv(series))
        write_file(tmp / TIMESERIES_PARQUET_FILE, table_bytes(series, ".parquet"))


def run(args: argparse.Namespace) -> int:
    """Validate everything, replay, write."""
    params = _plant(args)
    _check_options(args, params)
    with reserve_out_dir(args.out, overwrite=args.overwrite, files=REPLAY_FILES) as reservation:
        inputs = read_input(args.input, params.valve.max_voltage)
        twin = _twin(args, params)
        with twin:
            result = replay(twin, inputs)
        _write(reservation, result.series)
    out = Path(args.out)
    n = len(result.series["t_s"])
    if result.error is not None:
        print(
            f"pam-axis: replay failed: {result.error}; {n} rows written to {out / TIMESERIES_FILE}",
            file=sys.stderr,
        )
        return EXIT_FAILED
    z = result.series["z_m"]
    t_end = result.series["t_s"][-1]
    print(f"replayed {n - 1} periods to t = {t_end:.3f} s; z {z.min():+.4f} .. {z.max():+.4f} m")
    print(f"wrote {out / TIMESERIES_FILE}")
    return EXIT_OK
