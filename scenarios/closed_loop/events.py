"""Timed events and faults of a scenario, turned into the closed loop's hooks.

Three kinds, by where they act:

- plant events act on the twin before the control period that starts at their time: ``carriage_mass_kg``
  (a payload change), ``supply_pressure_bar`` (a supply drop, optionally for ``duration_s``) and
  ``pressure_sensor_offset_bar`` on both sensors (the twin's sensor model);
- sensor faults change the :class:`~pam_axis.twin.readings.SensorReading` the controller receives:
  ``pressure_sensor_offset_bar`` on one sensor, ``pressure_sensor_freeze`` (the reading holds its last value
  for ``duration_s``) and ``encoder_glitch_m`` (the encoder reading jumps once by the given amount, as after
  lost counts; back after ``duration_s`` if one is given);
- valve faults override the commanded voltage: ``valve_stuck_v`` holds a valve at a voltage for
  ``duration_s``.

An event is active on the samples ``time_s <= t < time_s + duration_s``. When a plant event with a duration
ends, the value it replaced is restored. The controller never sees the event list: it only sees the readings.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from typing import Any

from pam_axis.scenarios.closed_loop.loop import LoopHooks
from pam_axis.scenarios.schema.scenario import Event
from pam_axis.twin.params import BAR, PlantParameters
from pam_axis.twin.readings import SensorReading

#: Sample times are multiples of the control period computed in floating point: compare with this slack, s.
TIME_EPS = 1e-9

PLANT_ACTIONS = ("carriage_mass_kg", "supply_pressure_bar")
SENSOR_ACTIONS = ("pressure_sensor_freeze", "encoder_glitch_m")
VALVE_ACTIONS = ("valve_stuck_v",)


def is_plant_event(ev: Event) -> bool:
    """Tell whether the event acts on the twin itself (rather than on a reading or a command)."""
    if ev.action == "pressure_sensor_offset_bar":
        return ev.side == "both"
    return ev.action in PLANT_ACTIONS


def describe_event(ev: Event) -> str:
    """Describe the event in a short human-readable line, e.g. ``valve_stuck_v = 10 V (left) for 0.2 s``."""
    unit = {
        "carriage_mass_kg": " kg",
        "supply_pressure_bar": " bar",
        "pressure_sensor_offset_bar": " bar",
        "encoder_glitch_m": " m",
        "valve_stuck_v": " V",
    }.get(ev.action, "")
    text = ev.action if ev.action == "pressure_sensor_freeze" else f"{ev.action} = {ev.value:g}{unit}"
    if ev.side is not None:
        text += f" ({ev.side})"
    if ev.duration_s is not None:
        text += f" for {ev.duration_s:g} s"
    return text


@dataclasses.dataclass
class _PlantState:
    """An active plant event and the value it replaced (restored when it ends)."""

    event: Event
    replaced: float
    ended: bool = False


class EventSchedule(LoopHooks):
    """The events of one run as closed-loop hooks.

    Parameters
    ----------
    events : Iterable[Event]
        The scenario's events, in time order.
    plant : PlantParameters
        The twin's parameters at the start (for the values a plant event with a duration restores).

    Attributes
    ----------
    log : list[tuple[float, str]]
        List of ``(t_s, text)``: when each event started and, with a duration, ended.
    """

    def __init__(self, events: Iterable[Event], plant: PlantParameters) -> None:
        self.events = tuple(events)
        self.log: list[tuple[float, str]] = []
        self._current = {
            "carriage_mass_kg": plant.mechanics.carriage_mass,
            "supply_pressure_bar": plant.supply.supply_pressure / BAR,
            "pressure_sensor_offset_bar": plant.sensors.pressure_offset / BAR,
        }
        self._plant_pending = [ev for ev in self.events if is_plant_event(ev)]
        self._plant_active: list[_PlantState] = []
        self._reading_events = [
            ev for ev in self.events if not is_plant_event(ev) and ev.action != "valve_stuck_v"
        ]
        self._valve_events = [ev for ev in self.events if ev.action == "valve_stuck_v"]
        self._announced: set[int] = set()
        self._finished: set[int] = set()
        self._held: dict[int, SensorReading] = {}
        self._last_out: SensorReading | None = None

    # -- helpers ---------------------------------------------------------------------------------------------

    @staticmethod
    def _active(ev: Event, t: float) -> bool:
        return ev.time_s - TIME_EPS <= t < ev.end_s - TIME_EPS

    def _note(self, t: float, ev: Event) -> None:
        """Log the start and the end of a hook event once each."""
        ident = id(ev)
        if ident not in self._announced:
            self._announced.add(ident)
            self.log.append((t, f"start {describe_event(ev)}"))

    def _note_end(self, t: float, ev: Event) -> None:
        ident = id(ev)
        if ident in self._announced and ident not in self._finished and t >= ev.end_s - TIME_EPS:
            self._finished.add(ident)
            self.log.append((t, f"end {describe_event(ev)}"))

    @staticmethod
    def _apply(twin: Any, action: str, value: float) -> None:
        if action == "carriage_mass_kg":
            twin.set_carriage_mass(value)
        elif action == "supply_pressure_bar":
            twin.set_supply_pressure(value * BAR)
        elif action == "pressure_sensor_offset_bar":
            twin.set_pressure_sensor_offset(value * BAR)
        else:  # pragma: no cover - is_plant_event() guards this
            raise AssertionError(action)

    # -- the hooks -------------------------------------------------------------------------------------------

    def before_step(self, t: float, twin: Any) -> None:
        """Plant events: apply those that start at ``t`` (and restore those that end) before the step."""
        for state in self._plant_active:
            ev = state.event
            if not state.ended and t >= ev.end_s - TIME_EPS:
                state.ended = True
                self._apply(twin, ev.action, state.replaced)
                self._current[ev.action] = state.replaced
                self.log.append((t, f"end {describe_event(ev)}"))
        while self._plant_pending and t >= self._plant_pending[0].time_s - TIME_EPS:
            ev = self._plant_pending.pop(0)
            self._plant_active.append(_PlantState(ev, self._current[ev.action]))
            self._apply(twin, ev.action, float(ev.value))
            self._current[ev.action] = float(ev.value)
            self.log.append((t, f"start {describe_event(ev)}"))

    def reading(self, t: float, reading: SensorReading) -> SensorReading:
        """Sensor faults: the reading the controller gets at ``t``."""
        if not self._reading_events:
            return reading  # no sensor fault in this run
        z, p_left, p_right = reading.z, reading.p_left, reading.p_right
        freezes: list[Event] = []
        for ev in self._reading_events:
            self._note_end(t, ev)
            if not self._active(ev, t):
                continue
            self._note(t, ev)
            if ev.action == "encoder_glitch_m":
                z += float(ev.value)
            elif ev.action == "pressure_sensor_offset_bar":
                offset = float(ev.value) * BAR
                if ev.side == "left":
                    p_left += offset
                else:
                    p_right += offset
            elif ev.action == "pressure_sensor_freeze":
                freezes.append(ev)
        for ev in freezes:
            held = self._held.get(id(ev))
            if held is None:
                held = self._last_out or SensorReading(reading.t, z, p_left, p_right)
                self._held[id(ev)] = held
            if ev.side in ("left", "both"):
                p_left = held.p_left
            if ev.side in ("right", "both"):
                p_right = held.p_right
        out = SensorReading(reading.t, z, p_left, p_right)
        self._last_out = out
        return out

    def voltages(self, t: float, volts: tuple[float, float]) -> tuple[float, float]:
        """Valve faults: the voltages that reach the valves at ``t``."""
        if not self._valve_events:
            return volts  # no valve fault in this run
        v_left, v_right = volts
        for ev in self._valve_events:
            self._note_end(t, ev)
            if not self._active(ev, t):
                continue
            self._note(t, ev)
            if ev.side in ("left", "both"):
                v_left = float(ev.value)
            if ev.side in ("right", "both"):
                v_right = float(ev.value)
        return v_left, v_right
