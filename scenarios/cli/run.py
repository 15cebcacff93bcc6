"""``pam-axis run SCENARIO|FILE.toml``: run one scenario headless, write its result files, print its metrics.

Writes ``metrics.json``, ``timeseries.csv``, ``scenario.toml`` (resolved) and ``figure.png`` into ``--out``
(default ``runs/<name>-<UTC timestamp>/``), all or nothing; ``--recording FILE.csv`` also writes what the
rig's logger would have (commanded voltages and sensor readings, :mod:`pam_axis.twin.recording`).
``--plant FILE.toml`` runs the twin on a plant parameter file, ``--controller-model FILE.toml`` gives the
controller's nominal model from one (each replaces the scenario's ``[plant] parameters`` / ``[controller]
model``). Rerun is used only when one of its flags is given:
``--save RUN.rrd`` (a file), ``--spawn`` (a new viewer), ``--serve`` (a web viewer), ``--connect [--url URL]``
(a running viewer). Exit codes: 0 ok, 2 bad input (nothing written), 1 the run failed (diverged; the files are
written for the diagnosis and the message names the sim time).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any, TextIO

from pam_axis.errors import InputError, input_context
from pam_axis.input_files import check_input_file
from pam_axis.scenarios.cli.main import EXIT_FAILED, EXIT_OK
from pam_axis.scenarios.cli.options import (
    add_controller_options,
    add_plant_options,
    add_recording_option,
    apply_overrides,
    check_recording_path,
    reserve_recording,
    write_recording,
)
from pam_axis.scenarios.cli.progress import ProgressBar
from pam_axis.scenarios.outputs.figure_process import FigureProcess
from pam_axis.scenarios.outputs.results import (
    FIGURE_FILE,
    default_figure,
    default_out_dir,
    reserve_out_dir,
    write_run,
)
from pam_axis.scenarios.schema.scenario import ParameterFiles, Scenario, dump_scenario, resolve_source
from pam_axis.toml_files import MAX_TOML_BYTES


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``pam-axis run``."""
    p.description = __doc__.split("\n\n")[1].replace("``", "") if __doc__ else None
    p.add_argument(
        "scenario", metavar="SCENARIO|FILE.toml", help="a built-in name (see 'pam-axis list') or a file"
    )
    p.add_argument("--out", metavar="DIR", help="result directory (default runs/<name>-<timestamp>/)")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a previous result in --out (and the --save file); the old one stays until the new one "
        "is complete",
    )
    add_plant_options(p)
    add_controller_options(p)
    add_recording_option(p)
    # The Rerun sinks, declared here (not by rerun.script_add_args) so that a run without one never imports
    # Rerun; the names are those of rerun.script_add_args, which pam_axis.scenarios.rerun.sink reads.
    p.add_argument("--spawn", action="store_true", help="stream the run to a newly spawned Rerun viewer")
    p.add_argument("--save", metavar="RUN.rrd", help="save the run's Rerun recording to this file")
    p.add_argument(
        "--connect",
        nargs="?",
        const=True,
        default=False,
        metavar="URL",
        help="stream the run to a running Rerun viewer (its default address, or URL; --url URL also works)",
    )
    p.add_argument("--url", metavar="URL", help="the viewer address of --connect")
    p.add_argument(
        "--serve", action="store_true", help="serve the recording to a web viewer (gRPC and web server)"
    )
    p.add_argument(
        "--stdout", action="store_true", help="write the recording to stdout, to be piped into a viewer"
    )
    p.add_argument("--headless", action="store_true", help="no viewer (the default; kept for Rerun's flags)")
    p.set_defaults(handler=run)


def _rerun_modes(args: argparse.Namespace) -> list[str]:
    modes = [("--save", args.save), ("--spawn", args.spawn), ("--serve", args.serve),
             ("--connect", args.connect), ("--stdout", args.stdout)]  # fmt: skip
    return [flag for flag, on in modes if on]


def _mm(x: Any) -> str:
    return f"{'n/a':>8}" if x is None or x != x else f"{1e3 * x:8.3f} mm"


def _bar(x: Any) -> str:
    return f"{'n/a':>8}" if x is None or x != x else f"{x:8.3f} bar"


def _ms(x: Any) -> str:
    return "n/a" if x is None or x != x else f"{1e3 * x:.3f}"


def metrics_table(metrics: dict[str, Any]) -> str:
    """Format the short metrics table printed after a run."""
    m = metrics
    rows = [
        f"scenario {m['scenario']}: {m['sim_time_s']:.3f} s simulated in {m['wall_time_s']:.2f} s "
        f"({m['real_time_factor']:.2f}x real time)",
        f"  max position error              {_mm(m['max_position_error_m'])}",
        f"    while moving                  {_mm(m['max_position_error_moving_m'])}",
        f"    steady (at rest >= 0.5 s)     {_mm(m['max_position_error_steady_m'])}",
        f"  rms position error              {_mm(m['rms_position_error_m'])}",
        f"  max mean-pressure error moving  {_bar(m['max_mean_pressure_error_moving_bar'])}",
        f"  max mean-pressure error steady  {_bar(m['max_mean_pressure_error_steady_bar'])}",
        f"  NMPC step median / p99 / max    {_ms(m['nmpc_step_time_median_s'])} / "
        f"{_ms(m['nmpc_step_time_p99_s'])} / {_ms(m['nmpc_step_time_max_s'])} ms",
    ]
    return "\n".join(rows)


def _serve_until_interrupted(url: str | None, out: TextIO) -> None:
    print(f"serving the recording{f' at {url}' if url else ''}; press Ctrl-C to stop", file=out)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        print("stopped", file=out)


def run(args: argparse.Namespace) -> int:
    """Run the scenario; returns the exit code.

    Every option is checked before the simulation's modules (MuJoCo, numba, the controller) or Rerun are
    imported, so that a bad command line is refused at once.
    """
    out_stream = sys.stderr if args.stdout else sys.stdout
    for flag, value in (("--plant", args.plant), ("--controller-model", args.controller_model)):
        if value is not None:
            with input_context(flag):
                check_input_file(value, "parameter file", MAX_TOML_BYTES)
    files = ParameterFiles(plant=args.plant, controller_model=args.controller_model)
    scenario = resolve_source(args.scenario, files)
    recording_path = check_recording_path(args.recording, args.overwrite, args.out)
    scenario = apply_overrides(scenario, args)
    modes = _rerun_modes(args)
    if len(modes) > 1:
        raise InputError(f"{' and '.join(modes)}: choose one Rerun sink")
    out = args.out if args.out is not None else default_out_dir(scenario.name)
    # the outputs are checked and held before the plant is built: a refused --out costs no simulation import
    with (
        reserve_out_dir(out, overwrite=args.overwrite) as reservation,
        reserve_recording(recording_path, args.overwrite, reservation.path) as recording_path,
        FigureProcess() as figures,  # imports matplotlib on another CPU while the run computes
    ):
        from pam_axis.scenarios.closed_loop.runner import prepare

        with input_context(scenario.name):
            prepared = prepare(scenario)
        scenario = prepared.scenario
        recording = None
        if modes:
            from pam_axis.scenarios.rerun import sink as rerun_sink

            recording = rerun_sink.open_recording(args, name=scenario.name)  # InputError for a bad --save
        try:
            return _run(args, prepared, scenario, reservation, recording, out_stream, recording_path, figures)
        except BaseException:  # also Ctrl-C / SIGTERM before _run's 'with recording:': no partial file left
            if recording is not None:
                recording.close(commit=False)  # a no-op once _run closed it
            raise


def _run(
    args: argparse.Namespace,
    prepared: Any,
    scenario: Scenario,
    out: Any,
    recording: Any,
    out_stream: TextIO,
    recording_path: Path | None = None,
    figures: FigureProcess | None = None,
) -> int:
    """Simulate, log, write into the reserved ``out`` (and the logger's recording); returns the exit code.

    ``figures`` draws ``figure.png`` (:class:`~pam_axis.scenarios.outputs.figure_process.FigureProcess`);
    None: drawn in this process.
    """
    from pam_axis.scenarios.closed_loop.runner import run_prepared

    if recording is not None:
        from pam_axis.scenarios.rerun import log as rerun_log

    def run_and_write() -> tuple[Any, Path]:
        assert scenario.duration_s is not None
        # A live viewer (--spawn, --serve, --connect, --stdout) gets the run in chunks while it is computed;
        # a --save file gets it whole at the end (send_columns, one chunk per entity).
        live = None
        if recording is not None and recording.save_path is None:
            live = rerun_log.LiveLogger(recording.rec, prepared.plant, scenario.to_dict(), chunk_samples=250)
        with ProgressBar(scenario.duration_s, label=scenario.name) as bar, input_context(scenario.name):
            result = run_prepared(
                prepared,
                progress=lambda frac: bar(frac * scenario.duration_s),
                on_rows=live.send_new if live is not None else None,
            )
        if live is not None:
            live.close()
            rerun_log.log_events(recording.rec, result.events)
        elif recording is not None:
            rerun_log.log_run(
                recording.rec,
                result.series,
                prepared.plant,
                scenario_properties=scenario.to_dict(),
                events=result.events,
            )
        written = write_run(
            out,
            series=result.series,
            metrics=result.metrics,
            scenario_toml=dump_scenario(scenario),
            figure=lambda series, path: (figures.draw if figures is not None else default_figure)(
                series,
                path,
                title=f"{scenario.name}: m_C = {prepared.plant.mechanics.carriage_mass:g} kg at start",
                events=result.events,
            ),
        )
        if recording_path is not None:
            write_recording(recording_path, result.series, args.overwrite)
        return result, written

    def report(result: Any, written: Path) -> None:
        print(metrics_table(result.metrics), file=out_stream)
        figure = written / FIGURE_FILE
        drawn = f" (figure: {figure})" if figure.is_file() else " (no figure: too few samples)"
        print(f"results: {written}/{drawn}", file=out_stream)
        if recording_path is not None:
            print(f"recording: {recording_path}", file=out_stream)

    if recording is None:
        result, written = run_and_write()
        report(result, written)
    else:
        with recording:
            result, written = run_and_write()
            report(result, written)
            if args.serve:
                _serve_until_interrupted(recording.url, out_stream)
        if recording.save_path is not None:
            print(
                f"recording: {recording.save_path} (open it with: rerun {recording.save_path})",
                file=out_stream,
            )
    if result.diverged:
        print(f"pam-axis: run failed: {result.error}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK
