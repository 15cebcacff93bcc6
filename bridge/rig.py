"""The twin as a rig (``pam-axis serve``): the scenario's plant, closed by a controller over UDP.

:class:`RigLink` stands where the scenario's own controller stands in
:func:`pam_axis.scenarios.closed_loop.loop.simulate`: per sample it sends the readings and returns the valve
voltages that the remote controller answered. Everything else - the twin, its events and faults, the series
and the metrics - is the offline loop's, so that a lockstep run reproduces ``pam-axis run`` exactly.

Paces (``docs/rig.md``):

- ``lockstep``: the twin steps only once the command that answers the last readings has arrived; the readings
  are sent again every ``RigSettings.resend_s`` while it waits (a lost datagram costs time, not the run),
  and a controller silent for ``RigSettings.timeout_s`` ends the run;
- ``realtime``: the readings go out at every tick of the wall clock; the command for them is waited for until
  ``RigSettings.window`` of the period has passed, then the twin steps with the newest valid command it
  has (a command that comes later is applied from the next period on, and counted as late). A watchdog
  holds both valves at their closed voltage once no valid command has come for
  ``RigSettings.watchdog_s``, and the hold latches until the run ends.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any

from pam_axis.bridge import protocol
from pam_axis.bridge.link import Address, Endpoint
from pam_axis.bridge.pacing import Pacer
from pam_axis.bridge.timing import SampleLog, figures
from pam_axis.control.controller import StepInfo
from pam_axis.errors import InputError
from pam_axis.scenarios.closed_loop.loop import LoopStopped
from pam_axis.twin.readings import SensorReading

__all__ = ["PACES", "RigLink", "RigSettings"]

PACES = ("realtime", "lockstep")
#: The ring of send times holds the last 256 readings (a power of two: the index is a mask).
_RING_MASK = 255


@dataclass(frozen=True)
class RigSettings:
    """How the twin-as-rig runs its side of the link.

    Attributes
    ----------
    pace : str
        ``"realtime"`` or ``"lockstep"``.
    watchdog_s : float
        Realtime: wall time without a valid command after which the valves are held (latched), s.
    timeout_s : float
        Lockstep: wall time without any valid command after which the run ends, s.
    wait_s : float
        How long the controller's first command (its hello) is waited for, s (``inf``: until interrupted).
    resend_s : float
        Lockstep: the readings are sent again after this long without their command, s.
    window : float
        Realtime: the fraction of the period within which a command counts as in time (the rest is the
        twin's step).
    spin_s : float
        Realtime: the pacer's spin before each tick, s.
    peer : tuple[str, int], optional
        The controller's address; ``None``: the sender of the first hello.
    """

    pace: str = "realtime"
    watchdog_s: float = 0.02
    timeout_s: float = 10.0
    wait_s: float = math.inf
    resend_s: float = 0.02
    window: float = 0.75
    spin_s: float = 2e-4
    peer: Address | None = None

    def __post_init__(self) -> None:
        if self.pace not in PACES:
            raise InputError(f"pace {self.pace!r} must be one of {', '.join(PACES)}")
        for name in ("watchdog_s", "timeout_s", "resend_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InputError(f"{name} = {value!r} must be finite and > 0")
        if not self.wait_s > 0.0:
            raise InputError(f"wait_s = {self.wait_s!r} must be > 0")
        if not 0.0 < self.window <= 1.0:
            raise InputError(f"window = {self.window!r} must lie in (0, 1]")


class RigLink:
    """The remote controller, as :func:`~pam_axis.scenarios.closed_loop.loop.simulate` sees a controller.

    Parameters
    ----------
    endpoint : Endpoint
        The rig's bound socket.
    settings : RigSettings
        Pace, watchdog and timeouts.
    reference : object
        The scenario's reference (the series' reference columns; the remote controller has its own).
    period_s : float
        Control period, s.
    hold_voltage : float
        The valves' closed voltage, V (the safe state).
    max_voltage : float
        Largest valid valve voltage, V; a command outside 0..max is malformed.
    samples : int
        Samples of the run (sizes the timing logs).
    """

    def __init__(
        self,
        endpoint: Endpoint,
        settings: RigSettings,
        reference: Any,
        period_s: float,
        hold_voltage: float,
        max_voltage: float,
        samples: int,
    ) -> None:
        self.endpoint = endpoint
        self.settings = settings
        self.reference = reference
        self.period_s = float(period_s)
        self.hold = (float(hold_voltage), float(hold_voltage))
        self.max_voltage = float(max_voltage)
        self.samples = int(samples)
        self.counters = endpoint.counters
        #: What the rig knows of the controller's sample: nothing (the series' controller columns stay NaN).
        self.last = StepInfo(*([math.nan] * len(dataclasses.fields(StepInfo))))
        self.seq = 0  # readings sent so far (the sequence number of the last)
        self.applied_seq = 0  # sequence number of the newest command taken
        self.voltages = self.hold
        self.safe_state: str | None = None  # why the valves are held, once they are
        self.safe_state_t: float | None = None
        self.finished_by_controller = False
        #: The finished readings have been sent (:meth:`finish`).
        self.finished = False
        self.missed = 0
        self.round_trip = SampleLog(samples)
        self.jitter = SampleLog(samples)
        self._pacer = Pacer(self.period_s, settings.spin_s)
        self._sent_at = 0.0
        #: Send times of recent readings, by sequence number modulo its length (a late command's round trip).
        self._sent_ring = [0.0] * (_RING_MASK + 1)
        #: The readings datagram, packed in place for every send.
        self._readings = bytearray(protocol.READINGS_SIZE)
        self._send_datagram = endpoint.send
        self._receive = endpoint.receive
        self._buffer = endpoint.buffer
        self._last_valid = 0.0
        self._t = math.nan
        self._realtime = settings.pace == "realtime"
        self._window_s = settings.window * self.period_s

    # ------------------------------------------------------------------ start
    def wait_for_hello(self) -> Address:
        """Wait for the controller's first command (a hello, sequence 0); returns its address.

        Raises
        ------
        LoopStopped
            Nothing valid came within ``settings.wait_s``.
        """
        deadline = time.perf_counter() + self.settings.wait_s
        while True:
            n = self.endpoint.receive(min(deadline - time.perf_counter(), 1.0))
            if n < 0:
                if time.perf_counter() < deadline:
                    continue
                raise LoopStopped(
                    f"no controller: no valid command reached {self.endpoint.address[0]}:"
                    f"{self.endpoint.address[1]} within {self.settings.wait_s:g} s"
                )
            command = protocol.decode_command(self.endpoint.buffer, n)
            if command is None or command.seq != 0:
                self.counters.malformed += 1
                continue
            if self.endpoint.peer is None:
                assert self.endpoint.sender is not None  # set by the receive while there is no peer
                self.endpoint.set_peer(self.endpoint.sender)
            self.counters.received += 1
            self._last_valid = time.perf_counter()
            assert self.endpoint.peer is not None
            return self.endpoint.peer

    # ------------------------------------------------------------------ the controller interface
    @property
    def stats(self) -> dict[str, Any]:
        """Nothing: the controller is remote. The link's figures go to ``metrics.json`` under ``link``."""
        return {}

    def reset(self, reading: SensorReading) -> None:
        """Start of the run (the twin is built and at rest): wait for the hello, then start the clock."""
        if self.endpoint.peer is None or self.counters.received == 0:
            self.wait_for_hello()
        self._last_valid = time.perf_counter()
        if self._realtime:
            self._pacer.start()

    def _status(self) -> int:
        return protocol.RIG_SAFE_STATE if self.safe_state is not None else 0

    def _send(self, reading: SensorReading, status: int) -> None:
        seq, datagram = self.seq, self._readings
        protocol.pack_readings_into(
            datagram, seq, reading.t, reading.z, reading.p_left, reading.p_right, status
        )
        self._sent_ring[seq & _RING_MASK] = time.perf_counter()
        self._send_datagram(datagram)

    def _take(self, size: int, now: float) -> bool:
        """Handle the datagram in the receive buffer; True if it is the command for the current readings."""
        command = protocol.decode_command(self._buffer, size)
        counters = self.counters
        if command is None:
            counters.malformed += 1
            return False
        seq, v_left, v_right, status = command
        current, applied, vmax = self.seq, self.applied_seq, self.max_voltage
        if seq > current or not (0.0 <= v_left <= vmax and 0.0 <= v_right <= vmax):
            counters.malformed += 1
            return False
        if status & protocol.CMD_SAFE_STOP:  # honoured whatever readings it answers
            counters.received += 1
            self._trip("the controller asked for a safe stop")
            return seq == current
        if seq == applied or seq == 0:
            counters.duplicated += 1
            return False
        if seq < applied:
            counters.out_of_order += 1
            return False
        counters.received += 1
        counters.lost += seq - applied - 1
        self.applied_seq = seq
        self._last_valid = now
        if status & protocol.CMD_FINISHED:
            self.finished_by_controller = True
        self.voltages = (v_left, v_right)
        if seq == current:
            self.round_trip.add(now - self._sent_at)
            return True
        counters.late += 1
        if current - seq <= _RING_MASK:
            self.round_trip.add(now - self._sent_ring[seq & _RING_MASK])
        return False

    def _trip(self, why: str) -> None:
        if self.safe_state is None:
            self.safe_state = why
            self.safe_state_t = self._t
        self.voltages = self.hold

    def step(self, reading: SensorReading) -> tuple[float, float]:
        """Send the readings of this sample and return the voltages to apply over the period.

        Raises
        ------
        LoopStopped
            Lockstep: no command for ``settings.timeout_s``, the controller asked for a safe stop or said
            it is finished.
        """
        self.seq += 1
        self._t = reading.t
        voltages = self._step_realtime(reading) if self._realtime else self._step_lockstep(reading)
        if self.seq == self.samples:  # the last command is taken: the run is over for the controller
            self.finish(SensorReading(reading.t + self.period_s, reading.z, reading.p_left, reading.p_right))
        return voltages

    def _step_lockstep(self, reading: SensorReading) -> tuple[float, float]:
        settings, endpoint = self.settings, self.endpoint
        self._sent_at = time.perf_counter()
        self._send(reading, self._status())
        resend_at = self._sent_at + settings.resend_s
        while True:
            now = time.perf_counter()
            n = endpoint.receive(resend_at - now)
            now = time.perf_counter()
            if n >= 0:
                if self._take(n, now):
                    break
                if self.safe_state is not None:
                    break
                continue
            if now - self._last_valid > settings.timeout_s:
                self._trip(f"no command for {settings.timeout_s:g} s")
                break
            self._send(reading, self._status())
            self.counters.resent += 1
            resend_at = now + settings.resend_s
        if self.safe_state is not None:
            raise LoopStopped(f"t = {reading.t:.4f} s: safe stop: {self.safe_state}")
        if self.finished_by_controller:
            raise LoopStopped(f"t = {reading.t:.4f} s: the controller finished before the run's end")
        return self.voltages

    def _step_realtime(self, reading: SensorReading) -> tuple[float, float]:
        pacer, receive, clock = self._pacer, self._receive, time.perf_counter
        k = self.seq - 1
        self.jitter.add(pacer.wait(k))
        self._sent_at = clock()
        self._send(reading, self._status())
        deadline = pacer.tick(k) + self._window_s
        fresh = False
        while True:
            n = receive(deadline - clock())
            if n < 0:
                break
            if self._take(n, clock()):
                fresh = True
                break
        now = clock()
        settings = self.settings
        if not fresh and self.safe_state is None:
            self.missed += 1
        if self.safe_state is None and now - self._last_valid > settings.watchdog_s:
            self._trip(f"watchdog: no valid command for {1e3 * settings.watchdog_s:g} ms")
        if self.safe_state is not None:
            return self.hold
        return self.voltages

    # ------------------------------------------------------------------ end
    def finish(self, reading: SensorReading, linger_s: float = 0.2) -> None:
        """Send the last readings (status finished) until the controller answers, at most ``linger_s``.

        Called once the last command is taken (before the twin's last step, so that the controller never
        waits for readings while the run's results are computed), or after a run that ended early. A safe
        stop that comes meanwhile is recorded.
        """
        if self.finished:
            return
        self.finished = True
        self.seq += 1
        status = self._status() | protocol.RIG_FINISHED
        deadline = time.perf_counter() + linger_s
        while time.perf_counter() < deadline:
            self._send(reading, status)
            n = self.endpoint.receive(min(self.settings.resend_s, deadline - time.perf_counter()))
            if n < 0:
                continue
            command = protocol.decode_command(self.endpoint.buffer, n)
            if command is None:
                self.counters.malformed += 1
            elif command.status & protocol.CMD_SAFE_STOP:
                self._trip("the controller asked for a safe stop")
            elif command.status & protocol.CMD_FINISHED:
                return

    def figures(self) -> dict[str, Any]:
        """Counters, deadline figures and the safe state (if any) of the rig's side."""
        out: dict[str, Any] = {"pace": self.settings.pace, "samples": self.seq}
        out.update(self.counters.as_dict())
        out["missed_period"] = self.missed
        out.update(figures(self.round_trip, "round_trip"))
        if self._realtime:
            out.update(figures(self.jitter, "period_jitter"))
        out["safe_state"] = self.safe_state
        out["safe_state_t_s"] = self.safe_state_t
        return out


def serve(
    prepared: Any,
    endpoint: Endpoint,
    settings: RigSettings,
    *,
    progress: Any = None,
    physics: str | None = None,
    cpu: int | None = None,
    fifo: bool = False,
) -> tuple[Any, RigLink]:
    """Run a prepared scenario's plant as a rig on ``endpoint`` until its end (or a stop).

    Parameters
    ----------
    prepared : pam_axis.scenarios.closed_loop.runner.Prepared
        The scenario, its plant and reference (its controller settings are not used: the controller is
        remote).
    endpoint : Endpoint
        The bound socket (its ``peer`` set if the controller's address is configured).
    settings : RigSettings
        Pace, watchdog and timeouts.
    progress : Callable[[float], None], optional
        Called with the completed fraction now and then.
    physics : str, optional
        The twin's callbacks (default native).
    cpu : int, optional
        Pin the process to this CPU during the run.
    fifo : bool
        Ask for ``SCHED_FIFO`` during the run.

    Returns
    -------
    tuple[RunResult, RigLink]
        The run (true series, metrics with the link figures under ``link``) and the link.
    """
    from pam_axis.bridge.pacing import realtime_process
    from pam_axis.scenarios.closed_loop.runner import run_with
    from pam_axis.twin.actuators.callbacks import DEFAULT_PHYSICS

    plant = prepared.plant
    period = plant.simulation.control_period
    samples = round(prepared.scenario.duration_s / period)
    link = RigLink(
        endpoint, settings, prepared.reference, period, plant.valve.closed_voltage, plant.valve.max_voltage,
        samples,
    )  # fmt: skip
    with realtime_process(cpu, fifo) as got:
        result = run_with(prepared, link, progress=progress, physics=physics or DEFAULT_PHYSICS)
    if link.counters.received and not link.finished:  # the run ended early
        s = result.series
        n = len(s["t_s"])
        last = SensorReading(
            n * period, float(s["z_sensor_m"][-1]), float(s["p_left_sensor_pa"][-1]),
            float(s["p_right_sensor_pa"][-1]),
        ) if n else SensorReading(0.0, 0.0, 0.0, 0.0)  # fmt: skip
        link.finish(last)
    link_figures = link.figures()
    link_figures["process"] = got
    result.metrics["link"] = link_figures
    return result, link
