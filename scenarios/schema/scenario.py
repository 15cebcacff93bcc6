"""Scenario files: the dataclasses, TOML loading with validation, and the resolved-scenario writer.

A scenario is a TOML file (stdlib :mod:`tomllib`) with SI, unit-suffixed keys. Everything but ``name`` is
optional; the defaults are those of the project's parameter set. Each key is declared once, with its type,
unit and accepted range, by :func:`pam_axis.scenarios.schema.keys.key` (events:
:mod:`pam_axis.scenarios.schema.events`); :func:`parse_scenario` rejects unknown keys, wrong types, values out
of range, waypoints outside the workspace and events out of time order with a
:class:`~pam_axis.scenarios.schema.keys.ScenarioError` whose one-line message names the key and the accepted
range.

Example::

    name = "nominal"
    description = "Fig. 6 of the paper"
    duration_s = 11.0                 # default: end of the trajectory + final dwell
    [trajectory]
    start_m = -0.33
    waypoints_m = [0.33, -0.33, 0.33]
    mean_pressure_bar = 4.0           # absolute
    [plant]
    carriage_mass_kg = 18.0
    force_map = "datasheet"           # or "measured" (fit B)
    seed = 0
    parameters = "rig.toml"           # a plant parameter file, relative to this file (optional)
    [controller]
    horizon_steps = 75
    model = "identified.toml"         # the controller's nominal model from a parameter file (optional)
    [[events]]
    time_s = 5.0
    carriage_mass_kg = 43.0           # payload step; see pam_axis.scenarios.schema.events for the faults

Built-in scenarios are the ``*.toml`` files of :mod:`pam_axis.scenarios.builtin` (:func:`builtin_names`).
:func:`dump_scenario` writes a scenario back as TOML with every default filled in, so that a run can be
repeated exactly from its ``scenario.toml``.

Parameter files (:mod:`pam_axis.twin.param_files`): ``[plant] parameters = "rig.toml"`` makes the twin's
parameter set that file on top of the defaults; the other ``[plant]`` keys act on top of it, and those the
scenario does not give take the file's values (carriage mass, supply pressure, force map).
``[controller] model = "identified.toml"`` gives the controller's nominal model from a file
(:meth:`pam_axis.control.model.NominalModel.from_tables`); the plant never sees it, nor the controller the
plant's file. Both are embedded as tables (``[plant.parameters.valve]``, ``[controller.model.muscle]``) in the
resolved ``scenario.toml``, so that it repeats the run without the original files.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pam_axis.control.config import file_keys
from pam_axis.fields import declare
from pam_axis.limits import MAX_SIM_TIME_S
from pam_axis.names import check_name
from pam_axis.scenarios import builtin
from pam_axis.scenarios.schema.events import (
    EXHAUST_BAR,
    MAX_SUPPLY_BAR,
    Event,
    parse_event,
)
from pam_axis.scenarios.schema.keys import (
    ScenarioError,
    Section,
    check_keys,
    check_value,
    key,
    optional,
    table,
)
from pam_axis.toml_files import TomlFileError, load_toml, loads_toml
from pam_axis.twin.param_files import (
    ParameterFileError,
    Tables,
    parse_tables,
    read_tables,
    table_lines,
    toml_value,
)
from pam_axis.twin.params import BAR, FORCE_MAPS, Mechanics, Simulation, Supply

#: Scenario names become directory names: letters, digits, ``_`` and ``-`` only.

_NOMINAL_MECHANICS = Mechanics()
_NOMINAL_SUPPLY = Supply()
_NOMINAL_SIMULATION = Simulation()

#: The carriage workspace (+-), m: waypoints and sine excursions must stay inside it.
WORKSPACE_M = _NOMINAL_MECHANICS.workspace

TRAJECTORY_KINDS = ("waypoints", "sine")
#: Shortest run, s: two control periods of 2 ms.
MIN_DURATION_S = 0.004
#: ``[plant] force_map`` value for "the force map of the plant's parameter file".
FORCE_MAP_FROM_FILE = "parameters"
TOP_KEYS = ("name", "description", "duration_s", "trajectory", "plant", "controller", "events")


# ----------------------------------------------------------------------------------------------------------
# Sections
# ----------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrajectorySpec(Section):
    """The reference: jerk-limited point-to-point moves through waypoints, or a smooth sinusoid.

    Both kinds use ``lead_in_s, dwell_s``, the limits (for a sine: checked, not imposed) and the mean
    pressure; ``kind = "waypoints"`` adds ``start_m, waypoints_m`` (and optionally
    ``mean_pressure_waypoints_bar``), ``kind = "sine"`` adds ``center_m, amplitude_m, period_s, cycles``.
    """

    section = "trajectory"

    kind: str = key("waypoints", "str", choices=TRAJECTORY_KINDS, doc="waypoints or sine")
    start_m: float = key(
        -0.33, "float", "m", -WORKSPACE_M, WORKSPACE_M, workspace=True, doc="carriage position at t = 0"
    )
    waypoints_m: tuple[float, ...] = key(
        [0.33, -0.33, 0.33],
        "floats",
        "m",
        -WORKSPACE_M,
        WORKSPACE_M,
        workspace=True,
        doc="targets, visited in order",
    )
    lead_in_s: float = key(0.0, "float", "s", 0.0, 60.0, doc="rest at the start before the first move")
    dwell_s: float = key(1.5, "float", "s", 0.0, 60.0, doc="rest after each move (after the sinusoid)")
    max_velocity_m_s: float = key(0.8, "float", "m/s", 0.0, 5.0, lo_open=True, doc="paper: 0.8 m/s")
    max_acceleration_m_s2: float = key(3.0, "float", "m/s^2", 0.0, 50.0, lo_open=True, doc="EST: 3 m/s^2")
    max_jerk_m_s3: float = key(30.0, "float", "m/s^3", 0.0, 5000.0, lo_open=True, doc="EST: 30 m/s^3")
    mean_pressure_bar: float = key(
        4.0,
        "float",
        "bar",
        EXHAUST_BAR,
        MAX_SUPPLY_BAR,
        lo_open=True,
        hi_open=True,
        doc="absolute mean muscle pressure at the start (constant unless waypoints are given)",
    )
    mean_pressure_waypoints_bar: tuple[float, ...] | None = optional(
        key(
            None,
            "floats",
            "bar",
            EXHAUST_BAR,
            MAX_SUPPLY_BAR,
            lo_open=True,
            hi_open=True,
            doc="mean pressure reached at each waypoint, moved synchronously with the position",
        )
    )
    center_m: float = key(0.0, "float", "m", -WORKSPACE_M, WORKSPACE_M, workspace=True, doc="sine: centre")
    amplitude_m: float = key(0.25, "float", "m", 0.0, WORKSPACE_M, lo_open=True, doc="sine: amplitude")
    period_s: float = key(2.0, "float", "s", 0.1, 60.0, doc="sine: period")
    cycles: float = key(
        4.0, "float", "", 2.0, 1000.0, doc="sine: number of periods (one each to ramp up and down)"
    )

    def _check(self) -> None:
        if self.kind == "sine":
            for sign in (-1.0, 1.0):
                z = self.center_m + sign * self.amplitude_m
                if abs(z) > WORKSPACE_M:
                    raise ScenarioError(
                        f"trajectory.center_m +- amplitude_m reaches {z:g} m, outside the workspace: "
                        f"must stay in [{-WORKSPACE_M:g}, {WORKSPACE_M:g}] m"
                    )
        mpw = self.mean_pressure_waypoints_bar
        if mpw is not None and len(mpw) != len(self.waypoints_m):
            raise ScenarioError(
                f"trajectory.mean_pressure_waypoints_bar has {len(mpw)} entries: must have one per "
                f"waypoint ({len(self.waypoints_m)})"
            )
        if mpw is not None and self.kind != "waypoints":
            raise ScenarioError(
                "trajectory.mean_pressure_waypoints_bar is accepted only with kind = 'waypoints'"
            )

    def keys_for_kind(self) -> tuple[str, ...]:
        """Return the keys that mean something for this kind (what :func:`dump_scenario` writes)."""
        common = (
            "kind",
            "lead_in_s",
            "dwell_s",
            "max_velocity_m_s",
            "max_acceleration_m_s2",
            "max_jerk_m_s3",
            "mean_pressure_bar",
        )
        if self.kind == "sine":
            return (*common, "center_m", "amplitude_m", "period_s", "cycles")
        keys = (*common, "start_m", "waypoints_m")
        if self.mean_pressure_waypoints_bar is not None:
            keys = (*keys, "mean_pressure_waypoints_bar")
        return keys


@dataclass(frozen=True)
class PlantSpec(Section):
    """The twin: changes relative to the nominal plant parameter set."""

    section = "plant"

    carriage_mass_kg: float = key(
        _NOMINAL_MECHANICS.carriage_mass, "float", "kg", 0.0, 500.0, lo_open=True, doc="m_C"
    )
    force_map: str = key(
        "datasheet",
        "str",
        choices=(*sorted(FORCE_MAPS), FORCE_MAP_FROM_FILE),
        doc="fit A, fit B, or the map of the parameter file",
    )
    supply_pressure_bar: float = key(
        _NOMINAL_SUPPLY.supply_pressure / BAR,
        "float",
        "bar",
        EXHAUST_BAR,
        MAX_SUPPLY_BAR,
        lo_open=True,
        doc="absolute supply pressure",
    )
    seed: int = key(0, "int", "", 0, 2**32 - 1, doc="seed of the sensor noise")
    #: The plant parameter file's tables (:mod:`pam_axis.twin.param_files`), None: the defaults.
    parameters: Tables | None = table("plant parameter file")  # noqa: RUF009 - a field declaration


def _controller_check(self: Section) -> None:
    ratio = self.sample_time_s / _NOMINAL_SIMULATION.timestep  # type: ignore[attr-defined]
    if abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise ScenarioError(
            f"controller.sample_time_s = {self.sample_time_s!r} is not accepted: must be a whole "  # type: ignore[attr-defined]
            f"multiple of the plant time step ({_NOMINAL_SIMULATION.timestep:g} s) in [0.0005, 0.01] s"
        )


_KEY_TYPES = {"float": float, "int": int, "bool": bool, "str": str}

ControllerSpec = dataclasses.make_dataclass(
    "ControllerSpec",
    [(k.key, _KEY_TYPES[k.kind], declare(k.default, k.kind, k.bounds, doc=k.doc)) for k in file_keys()]
    + [("model", "Tables | None", table("controller model parameter file"))],
    bases=(Section,),
    frozen=True,
    namespace={
        "section": "controller",
        "_check": _controller_check,
        "__doc__": "The NMPC's settings of a scenario (its model is always the nominal one); the keys, "
        "defaults and ranges are those :class:`~pam_axis.control.config.ControllerConfig` declares.",
        "__module__": __name__,
    },
)


_TOP_META = {
    "name": key("", "str").metadata,
    "description": key("", "str").metadata,
    # At least two 2 ms samples (a run needs a start and an end); at most MAX_SIM_TIME_S.
    "duration_s": key(None, "float", "s", MIN_DURATION_S, MAX_SIM_TIME_S).metadata,
}


@dataclass(frozen=True)
class Scenario:
    """A complete scenario. ``duration_s`` None means: end of the trajectory + final dwell.

    Parameters
    ----------
    name : str
        The scenario's name (1-64 letters, digits, ``_``, ``-``).
    description : str, optional
        One line on what it shows.
    duration_s : float or None, optional
        Simulated time, s; None: end of the trajectory + final dwell.
    trajectory, plant, controller
        The ``[trajectory]``, ``[plant]`` and ``[controller]`` tables.
    events : tuple of Event, optional
        The ``[[events]]``, in time order.
    """

    name: str
    description: str = ""
    duration_s: float | None = None
    trajectory: TrajectorySpec = field(default_factory=TrajectorySpec)
    plant: PlantSpec = field(default_factory=PlantSpec)
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    events: tuple[Event, ...] = ()

    def __post_init__(self) -> None:
        try:
            check_name(self.name)
        except ValueError as exc:
            raise ScenarioError(str(exc)) from None
        if self.duration_s is not None:
            object.__setattr__(
                self, "duration_s", check_value("duration_s", self.duration_s, _TOP_META["duration_s"])
            )
        mpw = self.trajectory.mean_pressure_waypoints_bar or ()
        for path, p in [("trajectory.mean_pressure_bar", self.trajectory.mean_pressure_bar)] + [
            (f"trajectory.mean_pressure_waypoints_bar[{i}]", v) for i, v in enumerate(mpw)
        ]:
            if p >= self.plant.supply_pressure_bar:
                raise ScenarioError(
                    f"{path} = {p!r} is out of range: must be in ({EXHAUST_BAR:g}, "
                    f"{self.plant.supply_pressure_bar:g}) bar (below plant.supply_pressure_bar)"
                )
        previous = 0.0
        for i, ev in enumerate(self.events):
            if ev.time_s < previous:
                raise ScenarioError(
                    f"events[{i}].time_s = {ev.time_s!r} is out of order: events must be in time order, "
                    f"so it must be >= {previous:g} s (events[{i - 1}].time_s)"
                )
            if self.duration_s is not None and ev.time_s >= self.duration_s:
                raise ScenarioError(
                    f"events[{i}].time_s = {ev.time_s!r} is out of range: must be in "
                    f"[0, {self.duration_s:g}) s (before duration_s)"
                )
            previous = ev.time_s

    def replace(self, **changes: Any) -> Scenario:
        """Return a copy with top-level fields changed (validated again).

        Parameters
        ----------
        **changes : Any
            Top-level fields, by name.
        """
        return dataclasses.replace(self, **changes)

    def with_overrides(
        self,
        *,
        carriage_mass_kg: float | None = None,
        duration_s: float | None = None,
        seed: int | None = None,
        observer: bool | None = None,
        method: str | None = None,
        mass_estimation: bool | None = None,
    ) -> Scenario:
        """Apply the command-line overrides (None = keep).

        Events after a shortened ``duration_s`` are kept: they simply never fire.

        Parameters
        ----------
        carriage_mass_kg : float or None, optional
            ``--mass-kg``: the plant's carriage mass, kg.
        duration_s : float or None, optional
            ``--duration-s``: simulated time, s.
        seed : int or None, optional
            ``--seed``: the seed of the sensor noise.
        observer : bool or None, optional
            ``--no-observer`` gives False.
        method : str or None, optional
            ``--method``: ``"paper"`` or ``"rti"``.
        mass_estimation : bool or None, optional
            ``--mass-estimation`` gives True.
        """
        plant, controller = self.plant, self.controller
        if carriage_mass_kg is not None:
            plant = dataclasses.replace(plant, carriage_mass_kg=carriage_mass_kg)
        if seed is not None:
            plant = dataclasses.replace(plant, seed=seed)
        if observer is not None:
            controller = dataclasses.replace(controller, observer=observer)
        if method is not None:
            controller = dataclasses.replace(controller, method=method)
        if mass_estimation is not None:
            controller = dataclasses.replace(controller, mass_estimation=mass_estimation)
        events = self.events
        if duration_s is not None:
            check_value("duration_s", duration_s, _TOP_META["duration_s"])
            events = tuple(ev for ev in self.events if ev.time_s < duration_s)
        return dataclasses.replace(
            self,
            plant=plant,
            controller=controller,
            duration_s=self.duration_s if duration_s is None else float(duration_s),
            events=events,
        )

    def to_dict(self) -> dict[str, Any]:
        """Return the scenario as plain data, as it is written to a file (None values left out)."""
        out: dict[str, Any] = {"name": self.name, "description": self.description}
        if self.duration_s is not None:
            out["duration_s"] = self.duration_s
        out["trajectory"] = {k: _plain(getattr(self.trajectory, k)) for k in self.trajectory.keys_for_kind()}
        out["plant"] = _section_dict(self.plant)
        out["controller"] = _section_dict(self.controller)
        if self.events:
            out["events"] = [ev.to_table() for ev in self.events]
        return out


def _section_dict(section: Any) -> dict[str, Any]:
    out = {}
    for f in dataclasses.fields(section):
        value = getattr(section, f.name)
        if value is None:
            continue
        if isinstance(value, dict):
            value = {t: {k: _plain(v) for k, v in e.items()} for t, e in value.items()}
        out[f.name] = value
    return out


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


# ----------------------------------------------------------------------------------------------------------
# Parsing
# ----------------------------------------------------------------------------------------------------------


def _section_keys(cls: type) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


def _parse_section(cls: type, name: str, table: Any) -> Any:
    table = check_keys(name, table, _section_keys(cls))
    return cls(**table)


def _parameter_tables(path: str, value: Any, base_dir: Path | None) -> Tables:
    """Read the tables of ``[plant] parameters`` / ``[controller] model``.

    A file (relative to the scenario's folder) or embedded tables (a resolved ``scenario.toml``).
    """
    if isinstance(value, str):
        file = Path(value)
        if not file.is_absolute() and base_dir is not None:
            file = base_dir / file
        if not file.is_file():
            raise ScenarioError(f"{path} = {value!r}: no such parameter file ({file})")
        try:
            return read_tables(file)
        except ParameterFileError as exc:
            raise ScenarioError(f"{path}: {exc}") from None
    if isinstance(value, dict):
        try:
            return parse_tables(value, path)
        except ParameterFileError as exc:
            raise ScenarioError(str(exc)) from None
    raise ScenarioError(f"{path} must be a parameter file name (string), got {value!r}")


#: ``[plant]`` keys that a parameter file also gives: key -> (the file's values it stands for).
_PLANT_FILE_KEYS = {
    "carriage_mass_kg": ("mechanics.carriage_mass",),
    "supply_pressure_bar": ("supply.supply_pressure",),
    "force_map": ("muscle.force_alpha", "muscle.force_beta"),
}


def _file_gives(tables: Tables, plant_key: str) -> bool:
    return any(
        name in tables.get(table, {})
        for table, _, name in (p.partition(".") for p in _PLANT_FILE_KEYS[plant_key])
    )


def _parse_plant(table: Any, base_dir: Path | None) -> PlantSpec:
    """``[plant]``: with a parameter file, the keys the scenario does not give take the file's values."""
    table = dict(check_keys("plant", table, _section_keys(PlantSpec)))
    if "parameters" in table:
        tables = _parameter_tables("plant.parameters", table["parameters"], base_dir)
        table["parameters"] = tables
        mech, sup = tables.get("mechanics", {}), tables.get("supply", {})
        if "carriage_mass_kg" not in table and "carriage_mass" in mech:
            table["carriage_mass_kg"] = mech["carriage_mass"]
        if "supply_pressure_bar" not in table and "supply_pressure" in sup:
            table["supply_pressure_bar"] = sup["supply_pressure"] / BAR
        if "force_map" not in table and _file_gives(tables, "force_map"):
            table["force_map"] = FORCE_MAP_FROM_FILE
    return PlantSpec(**table)


def _parse_controller(table: Any, plant: PlantSpec, base_dir: Path | None) -> ControllerSpec:
    table = dict(check_keys("controller", table, _section_keys(ControllerSpec)))
    if "model" in table:
        table["model"] = _parameter_tables("controller.model", table["model"], base_dir)
    period = (plant.parameters or {}).get("simulation", {}).get("control_period")
    if "sample_time_s" not in table and period is not None:
        table["sample_time_s"] = period
    return ControllerSpec(**table)


def parse_scenario(data: dict[str, Any], base_dir: str | Path | None = None) -> Scenario:
    """Build a validated :class:`Scenario` from the tables of a TOML file.

    ``base_dir`` is the folder that parameter file names (``[plant] parameters``, ``[controller] model``)
    are relative to (the scenario file's folder); default the working directory.

    Raises
    ------
    ScenarioError
        Unknown key, wrong type, value out of range, waypoint outside the workspace, event out of order, a
        bad parameter file.
    """
    base = None if base_dir is None else Path(base_dir)
    check_keys("", data, list(TOP_KEYS))
    if "name" not in data:
        raise ScenarioError("name is missing: every scenario needs a name (letters, digits, '_' or '-')")
    name = check_value("name", data["name"], _TOP_META["name"])
    description = check_value("description", data.get("description", ""), _TOP_META["description"])
    duration = data.get("duration_s")
    if duration is not None:
        duration = check_value("duration_s", duration, _TOP_META["duration_s"])
    trajectory = _parse_section(TrajectorySpec, "trajectory", data.get("trajectory", {}))
    allowed = list(trajectory.keys_for_kind())
    if trajectory.kind == "waypoints" and "mean_pressure_waypoints_bar" not in allowed:
        allowed.append("mean_pressure_waypoints_bar")
    for k in data.get("trajectory", {}):
        if k not in allowed:
            raise ScenarioError(
                f"trajectory.{k} is not used with kind = {trajectory.kind!r}: accepted keys are "
                f"{', '.join(allowed)}"
            )
    plant = _parse_plant(data.get("plant", {}), base)
    controller = _parse_controller(data.get("controller", {}), plant, base)
    raw_events = data.get("events", [])
    if not isinstance(raw_events, list):
        raise ScenarioError(f"events must be an array of tables ([[events]]), got {raw_events!r}")
    events = tuple(parse_event(i, t) for i, t in enumerate(raw_events))
    return Scenario(
        name=name,
        description=description,
        duration_s=duration,
        trajectory=trajectory,
        plant=plant,
        controller=controller,
        events=events,
    )


def load_scenario_file(path: str | Path, files: ParameterFiles | None = None) -> Scenario:
    """Read and validate a scenario file; errors are prefixed with the file name.

    Parameter file names in it are relative to its folder.

    Parameters
    ----------
    path : str or pathlib.Path
        The scenario file.
    files : ParameterFiles, optional
        Parameter files given on the command line (``--plant``,
        ``--controller-model``); they replace the scenario's.
    """
    try:
        data = load_toml(path, "scenario file")
    except TomlFileError as exc:
        raise ScenarioError(str(exc)) from None
    if files is not None:
        data = files.inject(data)
    return _parse(data, str(path), Path(path).parent)


@dataclass(frozen=True)
class ParameterFiles:
    """Parameter files given on the command line (``--plant``, ``--controller-model``).

    They replace the scenario's ``[plant] parameters`` / ``[controller] model``. The command line has the
    last word: the scenario's own ``[plant]`` carriage mass, supply pressure and force map count only where
    the ``--plant`` file does not give them.
    """

    plant: str | None = None
    controller_model: str | None = None

    def inject(self, data: dict[str, Any]) -> dict[str, Any]:
        """Return the scenario's TOML tables with the files put in (absolute paths)."""
        data = dict(data)
        for section, name, value in (
            ("plant", "parameters", self.plant),
            ("controller", "model", self.controller_model),
        ):
            if value is None:
                continue
            table = data.get(section, {})
            table = dict(table) if isinstance(table, dict) else table
            if isinstance(table, dict):
                path = Path(value).resolve()
                table[name] = str(path)
                if section == "plant":
                    tables = _parameter_tables("--plant", str(path), None)
                    for k in _PLANT_FILE_KEYS:
                        if _file_gives(tables, k):
                            table.pop(k, None)
                data[section] = table
        return data


def loads_scenario(
    text: str,
    source: str = "<scenario>",
    base_dir: str | Path | None = None,
    files: ParameterFiles | None = None,
) -> Scenario:
    """Parse and validate scenario TOML text (``base_dir``: see :func:`parse_scenario`)."""
    try:
        data = loads_toml(text, source)
    except TomlFileError as exc:
        raise ScenarioError(str(exc)) from None
    if files is not None:
        data = files.inject(data)
    return _parse(data, source, base_dir)


def _parse(data: dict[str, Any], source: str, base_dir: str | Path | None = None) -> Scenario:
    try:
        return parse_scenario(data, base_dir)
    except ScenarioError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    except ValueError as exc:  # a range check of a shared parameter class
        raise ScenarioError(f"{source}: {exc}") from None


# ----------------------------------------------------------------------------------------------------------
# Built-ins
# ----------------------------------------------------------------------------------------------------------


def builtin_names() -> list[str]:
    """Names of the scenarios shipped in the ``scenarios`` package, sorted."""
    return builtin.scenario_names()


def load_builtin(name: str, files: ParameterFiles | None = None) -> Scenario:
    """Load a built-in scenario by name."""
    if name not in builtin_names():
        raise ScenarioError(
            f"unknown scenario {name!r}: not a .toml file and not a built-in "
            f"(one of {', '.join(builtin_names())})"
        )
    res = builtin.scenario_file(name)
    return loads_scenario(res.read_text(encoding="utf-8"), source=f"{name}.toml", files=files)


def resolve_source(source: str, files: ParameterFiles | None = None) -> Scenario:
    """Load a scenario from a built-in name or a path to a ``.toml`` file.

    ``files``: command-line parameter files that replace the scenario's.

    Parameters
    ----------
    source : str
        A built-in scenario's name or the path of a ``.toml`` file.
    files : ParameterFiles, optional
        Command-line parameter files that replace the scenario's.
    """
    path = Path(source)
    if source.endswith(".toml") or path.is_file() or "/" in source:
        if not path.is_file():
            raise ScenarioError(f"{source}: no such scenario file")
        return load_scenario_file(path, files)
    return load_builtin(source, files)


# ----------------------------------------------------------------------------------------------------------
# Writer
# ----------------------------------------------------------------------------------------------------------


_toml_value = toml_value


def dump_scenario(scenario: Scenario) -> str:
    """Write the scenario as TOML text, defaults filled in; :func:`loads_scenario` reads it back equal.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    """
    data = scenario.to_dict()
    lines = []
    for k in ("name", "description", "duration_s"):
        if k in data:
            lines.append(f"{k} = {_toml_value(data[k])}")
    for section in ("trajectory", "plant", "controller"):
        lines.append("")
        lines.append(f"[{section}]")
        nested = {k: v for k, v in data[section].items() if isinstance(v, dict)}
        lines.extend(f"{k} = {_toml_value(v)}" for k, v in data[section].items() if k not in nested)
        for k, tables in nested.items():
            lines.extend(table_lines(tables, prefix=f"{section}.{k}."))
    for ev in data.get("events", []):
        lines.append("")
        lines.append("[[events]]")
        lines.extend(f"{k} = {_toml_value(v)}" for k, v in ev.items())
    return "\n".join(lines) + "\n"
