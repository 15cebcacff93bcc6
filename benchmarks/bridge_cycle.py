"""What one sample of the rig link costs each end in CPU time, replayed in-process (no wall-clock pacing).

The real-time figures of ``benchmarks/bridge.py`` depend on the machine's load; this script measures what the
two ends themselves do per sample, in a way the load hardly moves (minimum and median of thousands of
samples). A scenario is run offline once; then

- the controller's side: a :class:`~pam_axis.bridge.client.ControlSession` answers the offline run's readings,
  datagram by datagram, through an :class:`~pam_axis.bridge.link.Endpoint` whose socket is replaced by a
  replay (its receive returns the next readings at once, its send goes to a real UDP socket);
- the rig's side: ``pam-axis serve``'s loop (:func:`~pam_axis.bridge.rig.serve`, lockstep pace) runs the twin
  with a replayed controller that answers each readings datagram at once with the offline run's command.

The *cycle* is the wall time from one receive's return to the next receive's call: everything an end does
for one sample except waiting. ``paced`` cycles sleep one sample time inside each receive (not counted), so
that every sample starts with the caches as cold as in a real 2 ms loop; ``hot`` cycles run back to back.
The *parts* split a sample of each end into its pieces (the same calls, timed one by one). Both replays
must reproduce the offline run (checked: the controller's voltages, the twin's positions).

    python -m benchmarks.bridge_cycle            # nominal and mass_change, hot x3 and paced x1
    python -m benchmarks.bridge_cycle --quick    # 0.5 s of nominal
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import socket
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from benchmarks.common import add_output_args, machine_info, markdown_table, report
from pam_axis.bridge import protocol
from pam_axis.bridge.client import ControlSession, Envelope
from pam_axis.bridge.link import Endpoint
from pam_axis.bridge.pacing import realtime_process
from pam_axis.bridge.rig import RigLink, RigSettings
from pam_axis.control.methods import make_controller
from pam_axis.scenarios.closed_loop.runner import Prepared, prepare, run_prepared, run_with
from pam_axis.scenarios.schema.scenario import load_builtin
from pam_axis.twin.readings import SensorReading

PEER = ("127.0.0.1", 9)


class _Replay:
    """A socket stand-in: ``recvfrom_into`` hands out queued datagrams, ``sendto`` reaches a real socket.

    Parameters
    ----------
    answer : Callable[[bytes], bytes | None]
        Given a datagram the end sent, the datagram its peer answers with (None: none).
    first : bytes, optional
        The datagram the peer sends first, unasked (None: it only answers).
    pause_s : float
        Sleep inside each receive (not counted in the cycle), s.
    capacity : int
        Most cycles logged.
    """

    def __init__(
        self, answer: Callable[[bytes], bytes | None], first: bytes | None, pause_s: float, capacity: int
    ) -> None:
        self._answer = answer
        self._queue: list[bytes] = [] if first is None else [first]
        self._pause_s = pause_s
        self._sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sink.bind(("127.0.0.1", 0))
        self._sink_address = self._sink.getsockname()
        self._out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._out.setblocking(False)
        self.cycles = np.full(capacity, math.nan)
        self._n = 0
        self._returned = 0

    def recvfrom_into(self, buffer: bytearray) -> tuple[int, tuple[str, int]]:
        called = time.perf_counter_ns()
        if not self._queue:
            raise BlockingIOError
        if self._returned and self._n < self.cycles.size:
            self.cycles[self._n] = called - self._returned
            self._n += 1
        data = self._queue.pop(0)
        if self._pause_s:
            time.sleep(self._pause_s)
        buffer[: len(data)] = data
        self._returned = time.perf_counter_ns()
        return len(data), PEER

    def sendto(self, data: bytes, address: Any) -> int:
        try:
            self._out.sendto(data, self._sink_address)  # the real system call, into a sink nobody reads
        except BlockingIOError:
            pass
        reply = self._answer(bytes(data))
        if reply is not None:
            self._queue.append(reply)
        return len(data)

    def fileno(self) -> int:
        return self._sink.fileno()

    def getsockname(self) -> tuple[str, int]:
        return ("127.0.0.1", 0)

    def setblocking(self, flag: bool) -> None:
        pass

    def close(self) -> None:
        self._sink.close()
        self._out.close()

    @property
    def values(self) -> np.ndarray:
        return self.cycles[: self._n]


def _endpoint(replay: _Replay) -> Endpoint:
    endpoint = Endpoint(("127.0.0.1", 0), PEER)
    endpoint.attach(replay)
    return endpoint


def _offline(prepared: Prepared) -> dict[str, np.ndarray]:
    return run_prepared(prepared).series


def controller_cycles(prepared: Prepared, series: dict[str, np.ndarray], pause_s: float) -> np.ndarray:
    """Cycles of a control session that answers the offline run's readings (ns); checks the voltages."""
    n = len(series["t_s"])
    t, z = series["t_s"], series["z_sensor_m"]
    pl, pr = series["p_left_sensor_pa"], series["p_right_sensor_pa"]
    readings = [
        protocol.encode_readings(k + 1, float(t[k]), float(z[k]), float(pl[k]), float(pr[k]))
        for k in range(n)
    ]
    readings.append(protocol.encode_readings(n + 1, n * prepared.config.sample_time, 0.0, 3e5, 3e5, 2))

    def answer(command: bytes) -> bytes | None:
        seq = protocol.COMMAND.unpack(command)[3]  # the hello (0) is answered with readings 1, and so on
        return readings[seq] if seq < len(readings) else None

    replay = _Replay(answer, None, pause_s, n + 4)  # the hello is answered with readings 1
    controller = make_controller(prepared.config, prepared.reference, prepared.model)
    with _endpoint(replay) as endpoint:
        envelope = Envelope.for_model(prepared.model.params)
        session = ControlSession(
            controller, endpoint, envelope, n, prepared.model.params.valve.closed_voltage,
            prepared.config.sample_time,
        )  # fmt: skip
        with realtime_process():
            result = session.run()
    if result.stop is not None:
        raise RuntimeError(f"the replayed session stopped: {result.stop}")
    for side in ("valve_left_v", "valve_right_v"):
        if not np.array_equal(result.series[side], series[side]):
            raise RuntimeError(f"the replayed session's {side} differs from the offline run's")
    return replay.values


def rig_cycles(prepared: Prepared, series: dict[str, np.ndarray], pause_s: float) -> np.ndarray:
    """Cycles of the twin served to a replayed controller (ns, lockstep pace); checks the positions."""
    n = len(series["t_s"])
    vl, vr = series["valve_left_v"], series["valve_right_v"]
    commands = [protocol.encode_command(k + 1, float(vl[k]), float(vr[k])) for k in range(n)]
    hold = prepared.plant.valve.closed_voltage

    def answer(readings: bytes) -> bytes | None:
        fields = protocol.READINGS.unpack(readings)
        seq, status = fields[3], fields[8]
        if status & protocol.RIG_FINISHED:
            return protocol.encode_command(seq, hold, hold, protocol.CMD_FINISHED)
        return commands[seq - 1]

    replay = _Replay(answer, protocol.encode_command(0, hold, hold), pause_s, n + 4)
    settings = RigSettings(pace="lockstep", peer=PEER)
    period = prepared.plant.simulation.control_period
    with _endpoint(replay) as endpoint:
        link = RigLink(
            endpoint, settings, prepared.reference, period, hold, prepared.plant.valve.max_voltage, n
        )
        with realtime_process():
            result = run_with(prepared, link)
    if not np.array_equal(result.series["z_m"], series["z_m"]):
        raise RuntimeError("the replayed rig's positions differ from the offline run's")
    return replay.values


class _Parts:
    """Per-sample durations of named parts (ns), pre-allocated."""

    def __init__(self, names: tuple[str, ...], capacity: int) -> None:
        self.names = names
        self.values = np.full((len(names), capacity), math.nan)

    def stats(self) -> dict[str, dict[str, float]]:
        return {
            name: _stats(self.values[i][np.isfinite(self.values[i])]) for i, name in enumerate(self.names)
        }


CONTROLLER_PARTS = (
    "receive (a datagram waiting)",
    "decode readings",
    "envelope check, reading",
    "controller.step: NMPC kernel",
    "controller.step: estimator, observer, valve inverse, record",
    "pack + send command",
    "session record",
)
RIG_PARTS = (
    "plant events, sensors, sensor faults",
    "true observables",
    "pack + send readings",
    "receive (a datagram waiting)",
    "decode + check command",
    "series record",
    "twin.step (MuJoCo, callbacks, checks)",
)


def controller_parts(prepared: Prepared, series: dict[str, np.ndarray], pause_s: float) -> _Parts:
    """Time the controller's side of each sample part by part (the session's calls, one by one)."""
    n = len(series["t_s"])
    t, z = series["t_s"], series["z_sensor_m"]
    pl, pr = series["p_left_sensor_pa"], series["p_right_sensor_pa"]
    parts = _Parts(CONTROLLER_PARTS, n)
    v = parts.values
    controller = make_controller(prepared.config, prepared.reference, prepared.model)
    envelope = Envelope.for_model(prepared.model.params)
    rig = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rig.bind(("127.0.0.1", 0))
    rig.setblocking(False)
    table = np.full((n, 11), math.nan, order="F")
    command = bytearray(protocol.COMMAND_SIZE)
    clock = time.perf_counter_ns
    with Endpoint(("127.0.0.1", 0), rig.getsockname()) as endpoint, realtime_process():
        address = endpoint.address
        for k in range(n):
            if pause_s:
                time.sleep(pause_s)
            rig.sendto(protocol.encode_readings(k + 1, t[k], z[k], pl[k], pr[k]), address)
            with contextlib.suppress(BlockingIOError):
                rig.recv(64)  # the last command: the rig's socket is drained, not measured
            c0 = clock()
            size = endpoint.receive(0.01)
            c1 = clock()
            r = protocol.decode_readings(endpoint.buffer, size)
            c2 = clock()
            assert r is not None and envelope.violation(r) is None
            reading = SensorReading(r.t_s, r.z_m, r.p_left_pa, r.p_right_pa)
            c3 = clock()
            if k == 0:
                controller.reset(reading)
            v_left, v_right = controller.step(reading)
            c4 = clock()
            protocol.pack_command_into(command, r.seq, v_left, v_right, 0)
            endpoint.send(command)
            c5 = clock()
            last = controller.last
            table[k] = (
                r.t_s, math.nan, math.nan, v_left, v_right, r.z_m, r.p_left_pa, r.p_right_pa, last.tau_u_hat,
                last.carriage_mass, last.nmpc_time_s,
            )  # fmt: skip
            c6 = clock()
            v[0, k], v[1, k], v[2, k], v[5, k], v[6, k] = c1 - c0, c2 - c1, c3 - c2, c5 - c4, c6 - c5
            v[3, k] = 1e9 * last.nmpc_time_s
            v[4, k] = (c4 - c3) - v[3, k]
    rig.close()
    if not np.array_equal(table[:, 3], series["valve_left_v"]):
        raise RuntimeError("the controller's parts did not reproduce the offline run")
    return parts


def rig_parts(prepared: Prepared, series: dict[str, np.ndarray], pause_s: float) -> _Parts:
    """Time the rig's side of each sample part by part (the closed loop's and the link's calls)."""
    from pam_axis.scenarios.closed_loop.events import EventSchedule
    from pam_axis.twin.plant import Twin

    scenario = prepared.scenario
    n = len(series["t_s"])
    vl, vr = series["valve_left_v"], series["valve_right_v"]
    parts = _Parts(RIG_PARTS, n)
    v = parts.values
    controller = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    controller.bind(("127.0.0.1", 0))
    controller.setblocking(False)
    period = prepared.plant.simulation.control_period
    hold = prepared.plant.valve.closed_voltage
    settings = RigSettings(pace="lockstep")
    table = np.full((n, 19), math.nan, order="F")
    schedule = EventSchedule(scenario.events, prepared.plant)
    twin = Twin(prepared.plant, seed=scenario.plant.seed)
    start = prepared.reference.at(0.0)
    clock = time.perf_counter_ns
    nan = math.nan
    with Endpoint(("127.0.0.1", 0), controller.getsockname()) as endpoint, twin, realtime_process():
        link = RigLink(endpoint, settings, None, period, hold, prepared.plant.valve.max_voltage, n)
        address = endpoint.address
        twin.reset(z=start.z, p_left=twin.equilibrium_pressures(start.z, start.p_mean)[0],
                   p_right=twin.equilibrium_pressures(start.z, start.p_mean)[1])  # fmt: skip
        for k in range(n):
            if pause_s:
                time.sleep(pause_s)
            c0 = clock()
            tk = twin.time
            schedule.before_step(tk, twin)
            reading = schedule.reading(tk, twin.sensors())
            c1 = clock()
            z, phi, phi_dot, p_left, p_right, f_left, f_right = twin.observables()
            c2 = clock()
            link.seq = k + 1
            link._sent_at = time.perf_counter()
            link._send(reading, 0)
            c3 = clock()
            with contextlib.suppress(BlockingIOError):
                controller.recv(64)  # drained, not measured
            controller.sendto(protocol.encode_command(k + 1, float(vl[k]), float(vr[k])), address)
            c4 = clock()
            size = endpoint.receive(0.01)
            c5 = clock()
            if not link._take(size, time.perf_counter()):
                raise RuntimeError(f"sample {k}: the rig refused the offline run's command")
            volts = schedule.voltages(tk, link.voltages)
            c6 = clock()
            table[k] = (
                tk, z, nan, phi, phi_dot, p_left, p_right, nan, nan, volts[0], volts[1], f_left, f_right,
                reading.z, reading.p_left, reading.p_right, nan, nan, nan,
            )  # fmt: skip
            c7 = clock()
            twin.step(volts)
            c8 = clock()
            v[0, k], v[1, k], v[2, k], v[3, k] = c1 - c0, c2 - c1, c3 - c2, c5 - c4
            v[4, k], v[5, k], v[6, k] = c6 - c5, c7 - c6, c8 - c7
    controller.close()
    if not np.array_equal(table[:, 1], series["z_m"]):
        raise RuntimeError("the rig's parts did not reproduce the offline run")
    return parts


def _stats(v: np.ndarray) -> dict[str, float]:
    us = np.asarray(v, float) * 1e-3
    return {
        "min_us": float(us.min()),
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "max_us": float(us.max()),
        "samples": int(us.size),
    }


def main(argv: list[str] | None = None) -> int:
    """Measure the cycles (and parts) of both ends and print / write the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="0.5 s of nominal, once each way")
    parser.add_argument("--repeats", type=int, default=3, help="hot replays per end and scenario")
    parser.add_argument("--scenarios", nargs="+", default=["nominal", "mass_change"])
    add_output_args(parser, "bridge_cycle")
    args = parser.parse_args(argv)
    info = machine_info()
    scenarios = ["nominal"] if args.quick else args.scenarios
    repeats = 1 if args.quick else args.repeats
    rows, results, part_rows, part_results = [], [], [], []
    for name in scenarios:
        scenario = load_builtin(name)
        if args.quick:
            scenario = scenario.with_overrides(duration_s=0.5)
        prepared = prepare(scenario)
        series = _offline(prepared)
        period = prepared.config.sample_time
        for end, measure in (("controller", controller_cycles), ("rig", rig_cycles)):
            for mode, pause, times in (("hot", 0.0, repeats), ("paced", period, 1)):
                cycles = np.concatenate([measure(prepared, series, pause) for _ in range(times)])
                s = _stats(cycles)
                s.update(scenario=name, end=end, mode=mode, load_1min=os.getloadavg()[0])
                results.append(s)
                rows.append([
                    name, end, mode, f"{s['min_us']:.1f}", f"{s['median_us']:.1f}", f"{s['p99_us']:.1f}",
                    f"{s['max_us']:.0f}", str(s["samples"]), f"{s['load_1min']:.2f}",
                ])  # fmt: skip
        for end, split in (("controller", controller_parts), ("rig", rig_parts)):
            hot = split(prepared, series, 0.0).stats()
            paced = split(prepared, series, period).stats() if not args.quick else None
            for part, h in hot.items():
                p = paced[part] if paced is not None else None
                part_results.append({"scenario": name, "end": end, "part": part, "hot": h, "paced": p})
                part_rows.append([
                    name, end, part, f"{h['min_us']:.1f}", f"{h['median_us']:.1f}",
                    "-" if p is None else f"{p['median_us']:.1f}", "-" if p is None else f"{p['p99_us']:.1f}",
                ])  # fmt: skip
    headers = ["scenario", "end", "mode", "min us", "median us", "p99 us", "max us", "samples", "load"]
    part_headers = [
        "scenario",
        "end",
        "part",
        "hot min us",
        "hot median us",
        "paced median us",
        "paced p99 us",
    ]
    note = (
        "Cycle: from one receive's return to the next receive's call (all of an end's work for a sample, no "
        "waiting). hot: back to back; paced: a sample time of sleep before each sample (cold caches, as in "
        f"a real-time loop).\n\nThe parts of a sample:\n\n{markdown_table(part_headers, part_rows)}"
    )
    report(args, info, headers, rows, note, {"cycles": results, "parts": part_results})
    return 0


if __name__ == "__main__":
    sys.exit(main())
