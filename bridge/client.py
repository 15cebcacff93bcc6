"""The controller on a rig (``pam-axis control``): per readings datagram one sample and its command.

:class:`ControlSession` owns a built controller (kernels compiled, arrays allocated) and one
:class:`~pam_axis.bridge.link.Endpoint` that talks to the rig. It sends a hello (a command with sequence 0 at
the hold voltage) until the first readings arrive, then answers each new readings datagram with the command
the controller computes for it; a repeated readings datagram (the rig resends when an answer was lost) is
answered with the command already sent, never computed twice.

The safety envelope ends the session with a safe stop - hold commands with :data:`~.protocol.CMD_SAFE_STOP`
sent to the rig, the rows so far kept - when:

- no valid readings came for ``Envelope.stale_s`` (the rig or the link died);
- the encoder reads outside +-``Envelope.z_limit_m``;
- a pressure reads outside ``Envelope.p_min_pa`` .. ``Envelope.p_max_pa``;
- the rig reports its safe state;
- Ctrl-C or SIGTERM (re-raised after the stop, so the command exits 130 / 143).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pam_axis.bridge import protocol
from pam_axis.bridge.link import Endpoint
from pam_axis.bridge.timing import SampleLog, figures
from pam_axis.errors import InputError
from pam_axis.scenarios.outputs import columns as c
from pam_axis.twin.readings import SensorReading

__all__ = ["ControlResult", "ControlSession", "Envelope", "measured_series"]

BAR = 1e5


@dataclass(frozen=True)
class Envelope:
    """The limits beyond which the controller stops the rig (SI).

    Attributes
    ----------
    z_limit_m : float
        Largest encoder reading ``|z|`` accepted, m.
    p_min_pa, p_max_pa : float
        Range of accepted pressure readings, Pa.
    stale_s : float
        Longest wall time without valid readings once the run has started, s.
    connect_s : float
        Longest wait for the first readings, s.
    """

    z_limit_m: float
    p_min_pa: float
    p_max_pa: float
    stale_s: float = 0.05
    connect_s: float = 10.0

    def __post_init__(self) -> None:
        for name in ("z_limit_m", "stale_s", "connect_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InputError(f"{name} = {value!r} must be finite and > 0")
        if not (
            math.isfinite(self.p_min_pa) and math.isfinite(self.p_max_pa) and self.p_min_pa < self.p_max_pa
        ):
            raise InputError(f"pressure range {self.p_min_pa!r} .. {self.p_max_pa!r} Pa is empty")

    @classmethod
    def for_model(cls, params: Any, margin_pa: float = 0.2 * BAR, **kwargs: Any) -> Envelope:
        """Return the default envelope of a model: 20 mm inside the end stops, exhaust .. supply +- margin."""
        supply = params.supply
        return cls(
            z_limit_m=params.mechanics.end_stop - 0.02,
            p_min_pa=supply.exhaust_pressure - margin_pa,
            p_max_pa=supply.supply_pressure + margin_pa,
            **kwargs,
        )

    def violation(self, r: protocol.Readings) -> str | None:
        """Return what of the readings lies outside the envelope, or None."""
        lo, hi = self.p_min_pa, self.p_max_pa
        if abs(r.z_m) <= self.z_limit_m and lo <= r.p_left_pa <= hi and lo <= r.p_right_pa <= hi:
            return None  # the answer of (nearly) every sample, in four comparisons
        if abs(r.z_m) > self.z_limit_m:
            return f"encoder reads z = {1e3 * r.z_m:.1f} mm, outside +-{1e3 * self.z_limit_m:.1f} mm"
        for side, p in (("left", r.p_left_pa), ("right", r.p_right_pa)):
            if not self.p_min_pa <= p <= self.p_max_pa:
                return (
                    f"{side} pressure reads {p / BAR:.3f} bar, outside {self.p_min_pa / BAR:.3f} .. "
                    f"{self.p_max_pa / BAR:.3f} bar"
                )
        return None


@dataclass
class ControlResult:
    """What a control session did.

    Attributes
    ----------
    series : dict[str, numpy.ndarray]
        :data:`~pam_axis.scenarios.outputs.columns.CONTROLLER_SIDE`, one row per answered readings.
    stop : str | None
        Why the session stopped early (``None``: the rig finished the run).
    stop_t_s : float | None
        The rig time of the stop, s.
    interrupted : BaseException | None
        The Ctrl-C / SIGTERM that stopped it (re-raised by the caller once the files are written).
    link : dict
        Counters and deadline figures.
    """

    series: dict[str, np.ndarray]
    stop: str | None
    stop_t_s: float | None
    interrupted: BaseException | None = None
    link: dict[str, Any] = field(default_factory=dict)


class ControlSession:
    """One controller closing the loop over the link.

    Parameters
    ----------
    controller : pam_axis.control.controller.Controller
        Built (its kernels compiled) and not yet reset.
    endpoint : Endpoint
        The socket, its peer set to the rig.
    envelope : Envelope
        The safety limits.
    samples : int
        Most samples the session answers (the trajectory's); readings after that are answered with
        :data:`~.protocol.CMD_FINISHED` and end the session.
    hold_voltage : float
        The valves' closed voltage, V (the hello's and the safe stop's command).
    period_s : float
        The sample time, s (a compute time above it counts as a missed deadline).
    hello_s : float
        Time between hellos until the first readings, s.
    """

    def __init__(
        self,
        controller: Any,
        endpoint: Endpoint,
        envelope: Envelope,
        samples: int,
        hold_voltage: float,
        period_s: float,
        hello_s: float = 0.05,
    ) -> None:
        self.controller = controller
        self.endpoint = endpoint
        self.envelope = envelope
        self.samples = int(samples)
        self.hold = float(hold_voltage)
        self.period_s = float(period_s)
        self.hello_s = float(hello_s)
        self.counters = endpoint.counters
        n = self.samples
        self._table = np.full((n, len(c.CONTROLLER_SIDE)), math.nan, order="F")
        self.compute = SampleLog(n)
        self.arrival = SampleLog(n)
        self.rows = 0
        self.missed = 0
        self._last_seq = 0
        #: The last command sent (packed in place every sample; resent as it is for a repeated readings).
        self._command = bytearray(protocol.COMMAND_SIZE)
        self._answered = False
        self._last_t = 0.0
        self._last_arrival = time.perf_counter()
        #: Wall time from the last valid readings to the safe stop, s (None: no stop).
        self.silent_at_stop_s: float | None = None

    def _send_hold(self, seq: int, status: int, times: int = 3) -> None:
        data = protocol.encode_command(seq, self.hold, self.hold, status)
        for _ in range(times):
            self.endpoint.send(data)

    def _connect(self) -> protocol.Readings | None:
        """Send hellos until the first valid readings; None after ``envelope.connect_s``."""
        hello = protocol.encode_command(0, self.hold, self.hold, 0)
        deadline = time.perf_counter() + self.envelope.connect_s
        while time.perf_counter() < deadline:
            self.endpoint.send(hello)
            until = min(deadline, time.perf_counter() + self.hello_s)
            while (left := until - time.perf_counter()) > 0.0:
                n = self.endpoint.receive(left)
                if n < 0:
                    break
                r = protocol.decode_readings(self.endpoint.buffer, n)
                if r is None:
                    self.counters.malformed += 1
                    continue
                return r
        return None

    def run(self) -> ControlResult:
        """Close the loop until the rig finishes, the envelope is left, or a signal comes."""
        stop: str | None = None
        interrupted: BaseException | None = None
        try:
            first = self._connect()
            if first is None:
                stop = f"no readings from the rig within {self.envelope.connect_s:g} s"
            else:
                stop = self._loop(first)
        except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM as main() raises it
            interrupted = exc
            stop = "terminated (SIGTERM)" if type(exc).__name__ == "Terminated" else "interrupted (Ctrl-C)"
        if stop is not None and self.endpoint.peer is not None:
            self._send_hold(self._last_seq, protocol.CMD_SAFE_STOP)
        self.silent_at_stop_s = time.perf_counter() - self._last_arrival if stop is not None else None
        return ControlResult(
            series=self.series(),
            stop=stop,
            stop_t_s=self._last_t if stop is not None else None,
            interrupted=interrupted,
            link=self.figures(),
        )

    def _loop(self, r: protocol.Readings | None) -> str | None:
        # Everything the loop touches per sample is looked up once here; per sample it allocates only the
        # decoded readings, the controller's reading and its record (no buffers, no dicts).
        controller, envelope, endpoint, counters = (
            self.controller,
            self.envelope,
            self.endpoint,
            self.counters,
        )
        receive, send, buffer = endpoint.receive, endpoint.send, endpoint.buffer
        decode, violation, clock = protocol.decode_readings, envelope.violation, time.perf_counter
        step, pack, command = controller.step, protocol.pack_command_into, self._command
        add_compute, add_arrival = self.compute.add, self.arrival.add
        stale_s, period, samples = envelope.stale_s, self.period_s, self.samples
        finished, safe_state = protocol.RIG_FINISHED, protocol.RIG_SAFE_STATE
        table = self._table
        self._last_arrival = clock()
        arrived = self._last_arrival
        while True:
            if r is None:
                n = receive(stale_s - (clock() - self._last_arrival))
                if n < 0:
                    if clock() - self._last_arrival >= stale_s:
                        return f"readings stale for {1e3 * stale_s:g} ms"
                    continue
                arrived = clock()
                r = decode(buffer, n)
                if r is None:
                    counters.malformed += 1
                    continue
            seq = r.seq
            last_seq = self._last_seq
            if seq < last_seq:
                counters.out_of_order += 1
                r = None
                continue
            if seq == last_seq:  # a resend: the answer was lost (or the readings doubled)
                counters.duplicated += 1
                self._last_arrival = arrived
                if self._answered:
                    send(command)
                r = None
                continue
            counters.received += 1
            counters.lost += seq - last_seq - 1 if last_seq else seq - 1
            if last_seq:
                add_arrival(arrived - self._last_arrival)
            self._last_arrival = arrived
            self._last_seq = seq
            self._last_t = t = r.t_s
            if r.status:
                if r.status & finished:
                    self._send_hold(seq, protocol.CMD_FINISHED)
                    return None
                if r.status & safe_state:
                    return "the rig reports its safe state (its watchdog tripped)"
            why = violation(r)
            if why is not None:
                return why
            row = self.rows
            if row >= samples:
                self._send_hold(seq, protocol.CMD_FINISHED)
                return None
            z, p_left, p_right = r.z_m, r.p_left_pa, r.p_right_pa
            reading = SensorReading(t, z, p_left, p_right)
            if row == 0:
                controller.reset(reading)
            v_left, v_right = step(reading)
            pack(command, seq, v_left, v_right, 0)
            send(command)
            done = clock()
            self._answered = True
            compute = done - arrived
            add_compute(compute)
            if compute > period:
                self.missed += 1
            last = controller.last
            table[row] = (  # in the order of CONTROLLER_SIDE (the reference columns filled at the end)
                t, math.nan, math.nan, v_left, v_right, z, p_left, p_right, last.tau_u_hat,
                last.carriage_mass, last.nmpc_time_s,
            )  # fmt: skip
            self.rows = row + 1
            r = None

    def series(self) -> dict[str, np.ndarray]:
        """Return the rows answered so far, one array per column, reference columns filled."""
        n = self.rows
        out = {name: self._table[:n, i].copy() for i, name in enumerate(c.CONTROLLER_SIDE)}
        if n:
            sampled = self.controller.reference.sample(out[c.T])
            out[c.Z_REF] = np.asarray(sampled["z"], float)
            out[c.P_MEAN_REF] = np.asarray(sampled["p_mean"], float)
        return out

    def figures(self) -> dict[str, Any]:
        """Counters and deadline figures of the controller's side."""
        out: dict[str, Any] = {"samples": self.rows}
        out.update(self.counters.as_dict())
        out["missed_period"] = self.missed
        out["silent_at_stop_s"] = self.silent_at_stop_s
        out.update(figures(self.compute, "compute_time"))
        out.update(figures(self.arrival, "readings_interval"))
        return out


def measured_series(series: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Return the controller's series with the readings in the place of the true plant values.

    On a rig nothing but the sensors is known: ``z_m`` is the encoder reading and ``p_mean_pa`` the mean
    of the two pressure readings, so that :func:`~pam_axis.scenarios.outputs.metrics.compute_metrics`
    and the run figure report the tracking as the sensors saw it.
    """
    out = dict(series)
    out[c.Z] = series[c.Z_SENSOR]
    out[c.P_MEAN] = 0.5 * (series[c.P_LEFT_SENSOR] + series[c.P_RIGHT_SENSOR])
    return out
