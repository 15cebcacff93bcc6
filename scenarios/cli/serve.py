"""``pam-axis serve SCENARIO --listen HOST:PORT``: the twin as a rig, for a controller over UDP.

The scenario gives the plant (its ``[plant]``, ``--plant FILE.toml``, its events and faults) and the duration;
a controller elsewhere (``pam-axis control``, or your own: ``docs/protocol.md``) closes the loop. It prints
the address it listens on (port 0 picks a free one), waits for the controller's first command, then runs at
``--pace realtime`` (a period of wall time per sample, a watchdog that holds the valves) or
``--pace lockstep`` (a step per answered readings, deterministic). ``--out`` gets what ``run`` writes for
the plant (true series, figure, metrics) with the link's counters and deadline figures. Exit codes: 0 ok,
2 bad input (an address that cannot be resolved or bound, a scenario the twin cannot run; nothing written),
1 the run failed or was stopped (watchdog, controller silent, safe stop, diverged; the files are written).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from pam_axis.errors import InputError, input_context
from pam_axis.scenarios.cli.main import EXIT_FAILED, EXIT_OK
from pam_axis.scenarios.cli.options import add_plant_options, add_realtime_options, apply_overrides


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``pam-axis serve``."""
    p.description = __doc__.split("\n\n")[1].replace("``", "") if __doc__ else None
    p.add_argument(
        "scenario", metavar="SCENARIO|FILE.toml", help="a built-in name (see 'pam-axis list') or a file"
    )
    p.add_argument(
        "--listen", required=True, metavar="HOST:PORT", help="address to listen on (port 0: a free port)"
    )
    p.add_argument("--pace", choices=("realtime", "lockstep"), default="realtime", help="default realtime")
    p.add_argument(
        "--peer",
        metavar="HOST:PORT",
        help="the only address commands are taken from (default: the sender of the first command)",
    )
    p.add_argument(
        "--watchdog-ms",
        type=float,
        default=20.0,
        metavar="T",
        help="realtime: hold the valves after this long without a valid command (default 20 ms)",
    )
    p.add_argument(
        "--timeout-s",
        type=float,
        default=10.0,
        metavar="T",
        help="lockstep: end the run after this long without a command (default 10 s)",
    )
    p.add_argument(
        "--wait-s",
        type=float,
        metavar="T",
        help="wait at most this long for the controller's first command (default: until Ctrl-C)",
    )
    p.add_argument("--out", metavar="DIR", help="result directory (default runs/<name>-serve-<timestamp>/)")
    p.add_argument("--overwrite", action="store_true", help="replace a previous result in --out")
    add_plant_options(p)
    add_realtime_options(p)
    p.set_defaults(handler=serve)


def _settings(args: argparse.Namespace) -> Any:
    from pam_axis.bridge.link import parse_address
    from pam_axis.bridge.rig import RigSettings

    for flag, value in (("--watchdog-ms", args.watchdog_ms), ("--timeout-s", args.timeout_s),
                        ("--wait-s", args.wait_s)):  # fmt: skip
        if value is not None and not (value == value and 0.0 < value < 1e6):
            raise InputError(f"{flag} {value!r}: must be > 0 and finite")
    peer = parse_address(args.peer, "--peer") if args.peer is not None else None
    return RigSettings(
        pace=args.pace,
        watchdog_s=args.watchdog_ms * 1e-3,
        timeout_s=args.timeout_s,
        wait_s=math.inf if args.wait_s is None else args.wait_s,
        peer=peer,
    )


def serve(args: argparse.Namespace) -> int:
    """Serve the scenario's twin as a rig; returns the exit code."""
    from pam_axis.bridge.link import Endpoint, parse_address

    # the options first, before the heavy imports: a bad address is refused at once
    if args.plant is not None and not Path(args.plant).is_file():
        raise InputError(f"--plant {args.plant}: no such parameter file")
    listen = parse_address(args.listen, "--listen")
    from pam_axis.scenarios.schema.scenario import ParameterFiles, resolve_source

    scenario = resolve_source(args.scenario, ParameterFiles(plant=args.plant))
    scenario = apply_overrides(scenario, args)
    settings = _settings(args)

    from pam_axis.bridge.rig import serve as serve_twin
    from pam_axis.scenarios.cli.progress import ProgressBar
    from pam_axis.scenarios.closed_loop.runner import prepare
    from pam_axis.scenarios.outputs.results import default_out_dir, reserve_out_dir

    with input_context(scenario.name):
        prepared = prepare(scenario)
    scenario = prepared.scenario
    out = args.out if args.out is not None else default_out_dir(f"{scenario.name}-serve")
    with reserve_out_dir(out, overwrite=args.overwrite) as reservation:
        with Endpoint(listen, settings.peer, "--listen") as endpoint:
            host, port = endpoint.address
            print(f"listening on {host}:{port} (pace {settings.pace})", flush=True)
            assert scenario.duration_s is not None
            with ProgressBar(scenario.duration_s, label=f"{scenario.name} (serve)") as bar:
                result, link = serve_twin(
                    prepared,
                    endpoint,
                    settings,
                    progress=lambda f: bar(f * scenario.duration_s),
                    cpu=args.cpu,
                    fifo=args.sched_fifo,
                )
        return _write_and_report(result, link, prepared, reservation)


def link_table(figures: dict[str, Any]) -> str:
    """Format the link's counters and deadline figures (both ends share the keys they have)."""

    def ms(key: str) -> str:
        prefix = key
        values = [figures.get(f"{prefix}_{q}_s") for q in ("median", "p99", "max")]
        return " / ".join("n/a" if v is None or v != v else f"{1e3 * v:.3f}" for v in values) + " ms"

    rows = [f"link ({figures.get('pace', 'controller side')}): {figures['samples']} samples"]
    for key, label in (
        ("round_trip", "round trip median / p99 / max   "),
        ("period_jitter", "period jitter median / p99 / max"),
        ("compute_time", "compute median / p99 / max      "),
        ("readings_interval", "readings interval med / p99 / max"),
    ):
        if f"{key}_median_s" in figures:
            rows.append(f"  {label} {ms(key)}")
    counts = ("missed_period", "lost", "late", "duplicated", "out_of_order", "malformed", "foreign", "resent")
    rows.append("  " + ", ".join(f"{k.replace('_', ' ')} {figures[k]}" for k in counts if k in figures))
    return "\n".join(rows)


def _write_and_report(result: Any, link: Any, prepared: Any, reservation: Any) -> int:
    from pam_axis.scenarios.cli.run import metrics_table
    from pam_axis.scenarios.outputs.results import FIGURE_FILE, default_figure, write_run
    from pam_axis.scenarios.schema.scenario import dump_scenario

    scenario = prepared.scenario
    written = write_run(
        reservation,
        series=result.series,
        metrics=result.metrics,
        scenario_toml=dump_scenario(scenario),
        figure=lambda series, path: default_figure(
            series,
            path,
            title=f"{scenario.name} (twin as a rig, {link.settings.pace}): m_C = "
            f"{prepared.plant.mechanics.carriage_mass:g} kg at start",
            events=result.events,
        ),
    )
    if len(result.series["t_s"]):
        print(metrics_table(result.metrics))
    print(link_table(result.metrics["link"]))
    print(f"results: {written}/ (figure: {written / FIGURE_FILE})")
    figures = result.metrics["link"]
    if result.error is not None or figures["safe_state"] is not None:
        cause = result.error
        if cause is None:
            cause = f"t = {figures['safe_state_t_s']:.4f} s: safe state: {figures['safe_state']}"
        print(f"pam-axis: serve: {cause}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK
