"""``pam-axis control SCENARIO --rig HOST:PORT``: the scenario's controller on a rig, over UDP.

The scenario gives the trajectory and the controller (``--method``, ``--mass-estimation``,
``--controller-model`` as for ``run``); the rig - the machine, or ``pam-axis serve`` - gives the readings.
Everything is compiled and allocated before the first datagram. A safety envelope (stale readings, the encoder
outside the guideway, a pressure outside exhaust .. supply, the rig's safe state, Ctrl-C / SIGTERM) sends hold
commands and stops. ``--out`` gets ``timeseries.csv`` (the controller's side), ``metrics.json`` (tracking as
the sensors read it, deadline figures), ``figure.png``; ``--recording FILE`` what ``identify dynamics`` reads.
Exit codes: 0 the rig finished the run, 2 bad input (nothing written), 1 a safe stop (the files are written,
one line names the cause and the time), 130 / 143 Ctrl-C / SIGTERM (likewise).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from pam_axis.errors import InputError, input_context
from pam_axis.scenarios.cli.main import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_TERMINATED,
    Terminated,
)
from pam_axis.scenarios.cli.options import (
    add_controller_options,
    add_realtime_options,
    add_recording_option,
    apply_overrides,
    check_recording_path,
    reserve_recording,
    write_recording,
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``pam-axis control``."""
    p.description = __doc__.split("\n\n")[1].replace("``", "") if __doc__ else None
    p.add_argument(
        "scenario", metavar="SCENARIO|FILE.toml", help="a built-in name (see 'pam-axis list') or a file"
    )
    p.add_argument("--rig", required=True, metavar="HOST:PORT", help="the rig's address")
    p.add_argument(
        "--bind", default=None, metavar="HOST:PORT", help="local address (default: any, a free port)"
    )
    p.add_argument("--out", metavar="DIR", help="result directory (default runs/<name>-control-<timestamp>/)")
    p.add_argument("--overwrite", action="store_true", help="replace a previous result in --out")
    add_controller_options(p)
    add_recording_option(p)
    p.add_argument(
        "--stale-ms",
        type=float,
        default=50.0,
        metavar="T",
        help="safe stop after this long without valid readings (default 50 ms)",
    )
    p.add_argument(
        "--connect-timeout-s",
        type=float,
        default=10.0,
        metavar="T",
        help="wait this long for the rig's first readings (default 10 s)",
    )
    p.add_argument(
        "--z-limit-m",
        type=float,
        metavar="Z",
        help="safe stop when the encoder reads beyond +-Z (default: 20 mm inside the model's end stops)",
    )
    p.add_argument("--save", metavar="RUN.rrd", help="save the Rerun recording of the session to this file")
    p.add_argument("--spawn", action="store_true", help="show the session in a newly spawned Rerun viewer")
    add_realtime_options(p)
    p.set_defaults(handler=control)


def _positive(flag: str, value: float | None) -> None:
    if value is not None and not (value == value and 0.0 < value < 1e6):
        raise InputError(f"{flag} {value!r}: must be > 0 and finite")


def control(args: argparse.Namespace) -> int:
    """Run the controller against the rig; returns the exit code."""
    from pam_axis.bridge.link import parse_address

    for flag, value in (("--stale-ms", args.stale_ms), ("--connect-timeout-s", args.connect_timeout_s),
                        ("--z-limit-m", args.z_limit_m)):  # fmt: skip
        _positive(flag, value)
    if args.controller_model is not None and not Path(args.controller_model).is_file():
        raise InputError(f"--controller-model {args.controller_model}: no such parameter file")
    rig = parse_address(args.rig, "--rig")
    if rig[1] == 0:
        raise InputError(f"--rig {args.rig}: port 0 names no rig")
    bind = parse_address(args.bind, "--bind") if args.bind else ("::" if ":" in rig[0] else "0.0.0.0", 0)
    if args.save and args.spawn:
        raise InputError("--save and --spawn: choose one Rerun sink")

    from pam_axis.scenarios.closed_loop.runner import prepare
    from pam_axis.scenarios.outputs.results import default_out_dir, reserve_out_dir
    from pam_axis.scenarios.schema.scenario import ParameterFiles, resolve_source

    scenario = resolve_source(args.scenario, ParameterFiles(controller_model=args.controller_model))
    scenario = apply_overrides(scenario, args)
    with input_context(scenario.name):
        prepared = prepare(scenario)
    scenario = prepared.scenario
    recording_path = check_recording_path(args.recording, args.overwrite, args.out)
    out = args.out if args.out is not None else default_out_dir(f"{scenario.name}-control")
    with (
        reserve_out_dir(out, overwrite=args.overwrite) as reservation,
        reserve_recording(recording_path, args.overwrite, reservation.path) as recording_path,
    ):
        recording = _open_rerun(args, scenario.name)
        try:
            return _control(args, prepared, rig, bind, reservation, recording_path, recording)
        except BaseException:
            if recording is not None:
                recording.close(commit=False)
            raise


def _open_rerun(args: argparse.Namespace, name: str) -> Any:
    if not (args.save or args.spawn):
        return None
    from pam_axis.scenarios.rerun import sink as rerun_sink

    args.serve = args.connect = args.stdout = False
    args.url = None
    return rerun_sink.open_recording(args, name=f"{name} (control)")


def _control(
    args: argparse.Namespace,
    prepared: Any,
    rig: tuple[str, int],
    bind: tuple[str, int],
    reservation: Any,
    recording_path: Path | None,
    recording: Any,
) -> int:
    import math

    from pam_axis.bridge.client import ControlSession, Envelope
    from pam_axis.bridge.link import Endpoint
    from pam_axis.bridge.pacing import realtime_process
    from pam_axis.control.methods import make_controller

    scenario = prepared.scenario
    model = prepared.model
    controller = make_controller(prepared.config, prepared.reference, model)  # compiled here, not in the loop
    envelope = Envelope.for_model(
        model.params, stale_s=args.stale_ms * 1e-3, connect_s=args.connect_timeout_s
    )
    if args.z_limit_m is not None:
        envelope = Envelope(
            args.z_limit_m, envelope.p_min_pa, envelope.p_max_pa, envelope.stale_s, envelope.connect_s
        )
    period = prepared.config.sample_time
    samples = round(scenario.duration_s / period)
    with Endpoint(bind, rig, "--bind") as endpoint:
        session = ControlSession(
            controller, endpoint, envelope, samples, model.params.valve.closed_voltage, period
        )
        print(f"controller ready ({prepared.config.method}); rig {rig[0]}:{rig[1]}", flush=True)
        with realtime_process(args.cpu, args.sched_fifo) as got:
            result = session.run()
    result.link["process"] = got
    written = _write(prepared, result, reservation, recording_path, recording, args.overwrite)
    _report(result, written, recording_path)
    if recording is not None and recording.save_path is not None:
        print(f"rerun recording: {recording.save_path} (open it with: rerun {recording.save_path})")
    if result.stop is None:
        return EXIT_OK
    when = (
        f"t = {result.stop_t_s:.4f} s"
        if result.stop_t_s is not None and math.isfinite(result.stop_t_s)
        else "t = n/a"
    )
    print(f"pam-axis: control: safe stop at {when}: {result.stop}", file=sys.stderr)
    if result.interrupted is not None:
        return EXIT_TERMINATED if isinstance(result.interrupted, Terminated) else EXIT_INTERRUPTED
    return EXIT_FAILED


def control_metrics(prepared: Any, result: Any) -> dict[str, Any]:
    """``metrics.json`` of a control session: tracking from the readings, the link's figures, the stop."""
    from pam_axis.bridge.client import measured_series
    from pam_axis.provenance import versions
    from pam_axis.scenarios.outputs.metrics import compute_metrics

    metrics: dict[str, Any] = {"scenario": prepared.scenario.name, "versions": versions()}
    series = result.series
    if len(series["t_s"]) >= 1:
        metrics.update(compute_metrics(measured_series(series)))
    metrics["tracking_from"] = "sensors"
    metrics["method"] = prepared.config.method
    metrics["stop"] = result.stop
    metrics["stop_t_s"] = result.stop_t_s
    metrics["link"] = result.link
    return metrics


def _write(
    prepared: Any,
    result: Any,
    reservation: Any,
    recording_path: Path | None,
    recording: Any,
    overwrite: bool = False,
) -> Path:
    from pam_axis.bridge.client import measured_series
    from pam_axis.scenarios.outputs.results import default_figure, write_run
    from pam_axis.scenarios.schema.scenario import dump_scenario

    scenario = prepared.scenario
    written = write_run(
        reservation,
        series=result.series,
        metrics=control_metrics(prepared, result),
        scenario_toml=dump_scenario(scenario),
        figure=lambda series, path: default_figure(
            measured_series(series),
            path,
            title=f"{scenario.name} on a rig ({prepared.config.method}), as the sensors read it",
        ),
    )
    if recording_path is not None:
        write_recording(recording_path, result.series, overwrite)
    if recording is not None:
        from pam_axis.scenarios.rerun.log import log_controller_side

        with recording:
            log_controller_side(recording.rec, result.series, prepared.model.params, scenario.to_dict())
    return written


def _report(result: Any, written: Path, recording_path: Path | None) -> None:
    from pam_axis.scenarios.cli.run import _bar, _mm
    from pam_axis.scenarios.cli.serve import link_table

    if len(result.series["t_s"]):
        from pam_axis.bridge.client import measured_series
        from pam_axis.scenarios.outputs.metrics import compute_metrics

        m = compute_metrics(measured_series(result.series))
        print(
            f"tracking from the sensors: max {_mm(m['max_position_error_m']).strip()}, moving "
            f"{_mm(m['max_position_error_moving_m']).strip()}, "
            f"steady {_mm(m['max_position_error_steady_m']).strip()}, "
            f"mean pressure moving {_bar(m['max_mean_pressure_error_moving_bar']).strip()}"
        )
    print(link_table(result.link))
    print(f"results: {written}/")
    if recording_path is not None:
        print(f"recording: {recording_path}")
