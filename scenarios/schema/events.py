"""Scenario events and faults as declared in a file: the actions, their modifiers and their checks.

Each ``[[events]]`` table has ``time_s`` and exactly one action key; ``duration_s`` where the action lasts
(required for ``pressure_sensor_freeze`` and ``valve_stuck_v``, optional for ``supply_pressure_bar``,
``pressure_sensor_offset_bar`` and ``encoder_glitch_m``), and ``sensor`` or ``valve`` (``left``, ``right``,
``both``; default ``both``) where the action acts on one side. :mod:`pam_axis.scenarios.closed_loop.events`
turns them into the closed loop's hooks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pam_axis.scenarios.schema.keys import ScenarioError, check_keys, check_value, key
from pam_axis.twin.params import BAR, Supply

#: Lowest absolute pressure anywhere (exhaust), bar.
EXHAUST_BAR = Supply().exhaust_pressure / BAR
#: Highest supply pressure the rig allows, bar absolute.
MAX_SUPPLY_BAR = 7.0
SIDES = ("left", "right", "both")


#: Event actions: the key that names the action and how it is checked.
ACTIONS: dict[str, dict[str, Any]] = {
    "carriage_mass_kg": key(None, "float", "kg", 0.0, 500.0, lo_open=True).metadata,
    "supply_pressure_bar": key(None, "float", "bar", EXHAUST_BAR, MAX_SUPPLY_BAR, lo_open=True).metadata,
    "pressure_sensor_offset_bar": key(None, "float", "bar", -1.0, 1.0).metadata,
    "pressure_sensor_freeze": key(None, "bool").metadata,
    "encoder_glitch_m": key(None, "float", "m", -0.1, 0.1).metadata,
    "valve_stuck_v": key(None, "float", "V", 0.0, 10.0).metadata,
}
#: Which modifiers each action accepts; ``duration_s`` required where marked.
ACTION_MODIFIERS: dict[str, dict[str, str]] = {
    "carriage_mass_kg": {},
    "supply_pressure_bar": {"duration_s": "optional"},
    "pressure_sensor_offset_bar": {"duration_s": "optional", "sensor": "optional"},
    "pressure_sensor_freeze": {"duration_s": "required", "sensor": "optional"},
    "encoder_glitch_m": {"duration_s": "optional"},
    "valve_stuck_v": {"duration_s": "required", "valve": "optional"},
}
_EVENT_TIME = key(None, "float", "s", 0.0, 3600.0).metadata
_EVENT_DURATION = key(None, "float", "s", 0.0, 3600.0, lo_open=True).metadata
_EVENT_SIDE = key(None, "str", choices=SIDES).metadata


@dataclass(frozen=True)
class Event:
    """One timed event or fault.

    Attributes
    ----------
    time_s : float
        When it starts, s of sim time.
    action : str
        One of :data:`ACTIONS`.
    value : float | bool
        The action's value (SI-suffixed as the key says; ``True`` for a freeze).
    duration_s : float
        How long it lasts (None = to the end of the run), s.
    side : str
        Which sensor or valve (``left``, ``right``, ``both``) where that applies, else None.
    """

    time_s: float
    action: str
    value: float | bool
    duration_s: float | None = None
    side: str | None = None

    def __post_init__(self) -> None:
        # the same checks as for a file (see _parse_event), for events built in code
        if self.action not in ACTIONS:
            raise ScenarioError(f"event action {self.action!r} is not one of {', '.join(ACTIONS)}")
        mods = ACTION_MODIFIERS[self.action]
        object.__setattr__(self, "time_s", check_value("event.time_s", self.time_s, _EVENT_TIME))
        value = check_value(f"event.{self.action}", self.value, ACTIONS[self.action])
        if self.action == "pressure_sensor_freeze" and value is not True:
            raise ScenarioError("event.pressure_sensor_freeze must be true")
        object.__setattr__(self, "value", value)
        if self.duration_s is not None:
            if "duration_s" not in mods:
                raise ScenarioError(f"event.duration_s is not accepted with {self.action}")
            duration = check_value("event.duration_s", self.duration_s, _EVENT_DURATION)
            object.__setattr__(self, "duration_s", duration)
        elif mods.get("duration_s") == "required":
            raise ScenarioError(f"event.duration_s is missing: {self.action} needs a duration in (0, 3600] s")
        if "sensor" in mods or "valve" in mods:
            side = "both" if self.side is None else self.side
            object.__setattr__(self, "side", check_value("event.side", side, _EVENT_SIDE))
        elif self.side is not None:
            raise ScenarioError(f"event.side is not accepted with {self.action}")

    @property
    def end_s(self) -> float:
        """End of the event (inf if it lasts to the end of the run), s."""
        return math.inf if self.duration_s is None else self.time_s + self.duration_s

    def to_table(self) -> dict[str, Any]:
        """Return the event as it is written in a scenario file."""
        out: dict[str, Any] = {"time_s": self.time_s, self.action: self.value}
        if self.duration_s is not None:
            out["duration_s"] = self.duration_s
        if self.side is not None:
            out["valve" if self.action == "valve_stuck_v" else "sensor"] = self.side
        return out


def parse_event(i: int, table: Any) -> Event:
    """Parse and check the ``i``-th ``[[events]]`` table of a scenario file."""
    path = f"events[{i}]"
    if not isinstance(table, dict):
        raise ScenarioError(f"{path} must be a table, got {table!r}")
    actions = [k for k in table if k in ACTIONS]
    if len(actions) != 1:
        raise ScenarioError(
            f"{path} must have exactly one action, got {len(actions)}: the actions are {', '.join(ACTIONS)}"
        )
    action = actions[0]
    mods = ACTION_MODIFIERS[action]
    check_keys(path, table, ["time_s", action, *mods])
    if "time_s" not in table:
        raise ScenarioError(f"{path}.time_s is missing: every event needs a start time in [0, 3600] s")
    time_s = check_value(f"{path}.time_s", table["time_s"], _EVENT_TIME)
    value = check_value(f"{path}.{action}", table[action], ACTIONS[action])
    if action == "pressure_sensor_freeze" and value is not True:
        raise ScenarioError(f"{path}.pressure_sensor_freeze must be true (use sensor = ... to choose)")
    duration = None
    if "duration_s" in table:
        duration = check_value(f"{path}.duration_s", table["duration_s"], _EVENT_DURATION)
    elif mods.get("duration_s") == "required":
        raise ScenarioError(f"{path}.duration_s is missing: {action} needs a duration in (0, 3600] s")
    side = None
    for side_key in ("sensor", "valve"):
        if side_key in mods:
            side = check_value(f"{path}.{side_key}", table.get(side_key, "both"), _EVENT_SIDE)
    return Event(time_s=time_s, action=action, value=value, duration_s=duration, side=side)
