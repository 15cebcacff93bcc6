"""Scenario files: keys, defaults, validation messages, built-ins and the resolved-scenario writer."""

from __future__ import annotations

import dataclasses
import tomllib

import pytest

from pam_axis.control.controller import ControllerConfig
from pam_axis.control.trajectory import Reference
from pam_axis.scenarios.schema.events import ACTIONS
from pam_axis.scenarios.schema.scenario import (
    ControllerSpec,
    Event,
    PlantSpec,
    Scenario,
    ScenarioError,
    TrajectorySpec,
    builtin_names,
    dump_scenario,
    load_builtin,
    loads_scenario,
    resolve_source,
)
from pam_axis.twin.params import BAR, FORCE_MAP_MEASURED, Mechanics, Simulation, Supply

REQUIRED_BUILTINS = (
    "nominal", "mass_change", "mass_25kg", "payload_step", "measured_force_map", "sine", "pressure_move",
    "supply_drop",
)  # fmt: skip

ALL_EVENTS = """
name = "faults"
duration_s = 3.0
[[events]]
time_s = 0.5
carriage_mass_kg = 43.0
[[events]]
time_s = 0.5
supply_pressure_bar = 5.0
duration_s = 0.5
[[events]]
time_s = 1.0
pressure_sensor_offset_bar = -0.1
sensor = "right"
[[events]]
time_s = 1.5
pressure_sensor_freeze = true
duration_s = 0.2
[[events]]
time_s = 2.0
encoder_glitch_m = 0.001
[[events]]
time_s = 2.5
valve_stuck_v = 0.0
valve = "left"
duration_s = 0.1
"""


def test_builtins_present_and_valid():
    names = builtin_names()
    for name in REQUIRED_BUILTINS:
        assert name in names
    for name in names:
        sc = load_builtin(name)
        assert sc.name == name
        assert sc.description


def test_builtin_contents_match_their_purpose():
    assert load_builtin("mass_change").plant.carriage_mass_kg == 43.0
    assert load_builtin("mass_25kg").plant.carriage_mass_kg == 25.0
    step = load_builtin("payload_step")
    assert step.plant.carriage_mass_kg == 18.0
    assert [(e.action, e.value) for e in step.events] == [("carriage_mass_kg", 43.0)]
    assert load_builtin("measured_force_map").plant.force_map == "measured"
    assert load_builtin("sine").trajectory.kind == "sine"
    assert load_builtin("pressure_move").trajectory.mean_pressure_waypoints_bar is not None
    drop = load_builtin("supply_drop")
    assert [(e.action, e.value, e.duration_s) for e in drop.events] == [("supply_pressure_bar", 5.0, None)]


def test_defaults_are_the_parameter_set():
    plant, ctrl, cfg = PlantSpec(), ControllerSpec(), ControllerConfig()
    assert plant.carriage_mass_kg == Mechanics().carriage_mass
    assert plant.supply_pressure_bar * BAR == pytest.approx(Supply().supply_pressure, rel=1e-12)
    assert ctrl.sample_time_s == Simulation().control_period == cfg.sample_time
    assert (ctrl.horizon_steps, ctrl.iterations, ctrl.observer, ctrl.observer_gain_n_m_s) == (
        cfg.horizon,
        cfg.iterations,
        cfg.observer,
        cfg.observer_gain,
    )
    tr = TrajectorySpec()
    assert (tr.max_velocity_m_s, tr.max_acceleration_m_s2, tr.max_jerk_m_s3) == (0.8, 3.0, 30.0)
    assert (tr.mean_pressure_bar, tr.dwell_s, tr.start_m) == (4.0, 1.5, -Mechanics().workspace)


def test_minimal_scenario_and_all_event_kinds():
    sc = loads_scenario('name = "x"')
    assert sc == Scenario(name="x")
    sc = loads_scenario(ALL_EVENTS)
    assert [e.action for e in sc.events] == list(ACTIONS)
    assert sc.events[2].side == "right" and sc.events[3].side == "both" and sc.events[5].side == "left"
    assert sc.events[1].end_s == 1.0 and sc.events[0].duration_s is None


@pytest.mark.parametrize("name", [*builtin_names(), "faults"])
def test_dump_round_trip(name):
    sc = loads_scenario(ALL_EVENTS) if name == "faults" else load_builtin(name)
    text = dump_scenario(sc)
    assert loads_scenario(text) == sc
    data = tomllib.loads(text)  # every key written, defaults filled in
    given = {f.name for f in dataclasses.fields(PlantSpec) if getattr(sc.plant, f.name) is not None}
    assert set(data["plant"]) == given  # the parameter file's tables only where there is one
    given = {f.name for f in dataclasses.fields(ControllerSpec) if getattr(sc.controller, f.name) is not None}
    assert set(data["controller"]) == given
    assert set(data["trajectory"]) == set(sc.trajectory.keys_for_kind())


def test_dump_writes_resolved_duration_and_strings_safely():
    sc = Scenario(name="q", description='a "quoted" \\ text\tand tab', duration_s=1.25)
    back = loads_scenario(dump_scenario(sc))
    assert back.description == sc.description and back.duration_s == 1.25


# (scenario text, substrings the one-line message must contain: the key and the accepted range)
BAD = {
    "unknown top key": ('name = "a"\nfoo = 1', ["unknown key foo", "accepted keys are"]),
    "unknown section key": ('name = "a"\n[plant]\nmass = 3', ["unknown key plant.mass", "carriage_mass_kg"]),
    "missing name": ("duration_s = 1.0", ["name is missing"]),
    "bad name": ('name = "a b"', ["name = 'a b'", "letters, digits"]),
    "wrong type float": (
        'name = "a"\n[plant]\ncarriage_mass_kg = "heavy"',
        ["plant.carriage_mass_kg", "(0, 500] kg"],
    ),
    "wrong type int": ('name = "a"\n[plant]\nseed = 1.5', ["plant.seed", "must be an integer"]),
    "wrong type bool": ('name = "a"\n[controller]\nobserver = 1', ["controller.observer", "true or false"]),
    "wrong type table": ('name = "a"\nplant = 3', ["plant must be a table"]),
    "negative mass": (
        'name = "a"\n[plant]\ncarriage_mass_kg = -1.0',
        ["plant.carriage_mass_kg = -1.0", "(0, 500] kg"],
    ),
    "force map": ('name = "a"\n[plant]\nforce_map = "fit_c"', ["plant.force_map", "'datasheet', 'measured'"]),
    "supply": ('name = "a"\n[plant]\nsupply_pressure_bar = 8.0', ["plant.supply_pressure_bar", "(1, 7] bar"]),
    "velocity": (
        'name = "a"\n[trajectory]\nmax_velocity_m_s = 0',
        ["trajectory.max_velocity_m_s", "(0, 5] m/s"],
    ),
    "horizon": ('name = "a"\n[controller]\nhorizon_steps = 1', ["controller.horizon_steps", "[2, 500]"]),
    "observer gain": (
        'name = "a"\n[controller]\nobserver_gain_n_m_s = 500.0',
        ["controller.observer_gain_n_m_s", "[-1000, -300] N m s"],
    ),
    "sample time": (
        'name = "a"\n[controller]\nsample_time_s = 0.0011',
        ["controller.sample_time_s", "whole multiple"],
    ),
    "waypoint outside": (
        'name = "a"\n[trajectory]\nwaypoints_m = [0.2, 0.5]',
        ["trajectory.waypoints_m[1] = 0.5", "outside the workspace", "[-0.33, 0.33] m"],
    ),
    "start outside": (
        'name = "a"\n[trajectory]\nstart_m = -0.4',
        ["trajectory.start_m", "outside the workspace"],
    ),
    "empty waypoints": (
        'name = "a"\n[trajectory]\nwaypoints_m = []',
        ["trajectory.waypoints_m", "non-empty"],
    ),
    "sine outside": (
        'name = "a"\n[trajectory]\nkind = "sine"\ncenter_m = 0.2\namplitude_m = 0.2',
        ["center_m +- amplitude_m", "outside the workspace"],
    ),
    "sine with waypoints": (
        'name = "a"\n[trajectory]\nkind = "sine"\nwaypoints_m = [0.1]',
        ["trajectory.waypoints_m is not used with kind = 'sine'"],
    ),
    "pressure waypoints length": (
        'name = "a"\n[trajectory]\nwaypoints_m = [0.1]\nmean_pressure_waypoints_bar = [4.0, 4.5]',
        ["mean_pressure_waypoints_bar", "one per waypoint"],
    ),
    "mean pressure above supply": (
        'name = "a"\n[trajectory]\nmean_pressure_bar = 5.5\n[plant]\nsupply_pressure_bar = 5.0',
        ["trajectory.mean_pressure_bar", "(1, 5) bar"],
    ),
    "duration": ('name = "a"\nduration_s = 0.0', ["duration_s = 0.0", "[0.004, 3600] s"]),
    "events out of order": (
        'name = "a"\n[[events]]\ntime_s = 2.0\ncarriage_mass_kg = 40.0\n'
        "[[events]]\ntime_s = 1.0\ncarriage_mass_kg = 30.0",
        ["events[1].time_s = 1.0", "out of order", ">= 2 s"],
    ),
    "event after the end": (
        'name = "a"\nduration_s = 1.0\n[[events]]\ntime_s = 2.0\ncarriage_mass_kg = 40.0',
        ["events[0].time_s = 2.0", "[0, 1) s"],
    ),
    "event without action": ('name = "a"\n[[events]]\ntime_s = 1.0', ["events[0]", "exactly one action"]),
    "event with two actions": (
        'name = "a"\n[[events]]\ntime_s = 1.0\ncarriage_mass_kg = 40.0\nvalve_stuck_v = 3.0',
        ["events[0]", "exactly one action"],
    ),
    "event without time": (
        'name = "a"\n[[events]]\ncarriage_mass_kg = 40.0',
        ["events[0].time_s is missing"],
    ),
    "event negative time": (
        'name = "a"\n[[events]]\ntime_s = -1.0\ncarriage_mass_kg = 40.0',
        ["events[0].time_s = -1.0", "[0, 3600] s"],
    ),
    "event unknown modifier": (
        'name = "a"\n[[events]]\ntime_s = 1.0\ncarriage_mass_kg = 40.0\nsensor = "left"',
        ["unknown key events[0].sensor"],
    ),
    "stuck without duration": (
        'name = "a"\n[[events]]\ntime_s = 1.0\nvalve_stuck_v = 3.0',
        ["events[0].duration_s is missing", "(0, 3600] s"],
    ),
    "freeze without duration": (
        'name = "a"\n[[events]]\ntime_s = 1.0\npressure_sensor_freeze = true',
        ["events[0].duration_s is missing"],
    ),
    "freeze false": (
        'name = "a"\n[[events]]\ntime_s = 1.0\npressure_sensor_freeze = false\nduration_s = 1.0',
        ["events[0].pressure_sensor_freeze must be true"],
    ),
    "stuck voltage": (
        'name = "a"\n[[events]]\ntime_s = 1.0\nvalve_stuck_v = 12.0\nduration_s = 0.1',
        ["events[0].valve_stuck_v = 12.0", "[0, 10] V"],
    ),
    "bad valve side": (
        'name = "a"\n[[events]]\ntime_s = 1.0\nvalve_stuck_v = 2.0\nduration_s = 0.1\nvalve = "middle"',
        ["events[0].valve", "'left', 'right', 'both'"],
    ),
    "offset range": (
        'name = "a"\n[[events]]\ntime_s = 1.0\npressure_sensor_offset_bar = 2.0',
        ["events[0].pressure_sensor_offset_bar = 2.0", "[-1, 1] bar"],
    ),
    "glitch range": (
        'name = "a"\n[[events]]\ntime_s = 1.0\nencoder_glitch_m = 0.5',
        ["events[0].encoder_glitch_m = 0.5", "[-0.1, 0.1] m"],
    ),
    "supply event range": (
        'name = "a"\n[[events]]\ntime_s = 1.0\nsupply_pressure_bar = 0.5',
        ["events[0].supply_pressure_bar = 0.5", "(1, 7] bar"],
    ),
    "mass event range": (
        'name = "a"\n[[events]]\ntime_s = 1.0\ncarriage_mass_kg = 0.0',
        ["events[0].carriage_mass_kg = 0.0", "(0, 500] kg"],
    ),
    "events not an array": ('name = "a"\nevents = 3', ["events must be an array of tables"]),
    "not toml": ('name = "a', ["not valid TOML"]),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_scenarios_give_one_line_naming_key_and_range(case):
    text, parts = BAD[case]
    with pytest.raises(ScenarioError) as info:
        loads_scenario(text, source="bad.toml")
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith("bad.toml: ")
    for part in parts:
        assert part in message, message


def test_overrides_are_validated_and_drop_events_after_the_end():
    sc = loads_scenario(ALL_EVENTS)
    short = sc.with_overrides(duration_s=1.2, carriage_mass_kg=25.0, seed=7, observer=False)
    assert short.duration_s == 1.2 and short.plant.carriage_mass_kg == 25.0 and short.plant.seed == 7
    assert short.controller.observer is False
    assert [e.time_s for e in short.events] == [0.5, 0.5, 1.0]
    with pytest.raises(ScenarioError, match=r"plant.carriage_mass_kg = -3.0 is out of range"):
        sc.with_overrides(carriage_mass_kg=-3.0)
    with pytest.raises(ScenarioError, match=r"plant.seed = -1 is out of range"):
        sc.with_overrides(seed=-1)
    with pytest.raises(ScenarioError, match=r"duration_s = -1.0 is out of range"):
        sc.with_overrides(duration_s=-1.0)


def test_events_in_code_are_written_back():
    ev = Event(time_s=1.0, action="valve_stuck_v", value=10.0, duration_s=0.5, side="right")
    sc = Scenario(name="code", events=(ev,))
    assert loads_scenario(dump_scenario(sc)).events == (ev,)


def test_resolve_source(tmp_path):
    assert resolve_source("nominal") == load_builtin("nominal")
    path = tmp_path / "mine.toml"
    path.write_text('name = "mine"\n[plant]\nforce_map = "measured"\n')
    assert resolve_source(str(path)).plant.force_map == "measured"
    with pytest.raises(ScenarioError, match=r"unknown scenario 'nope'.*one of .*nominal"):
        resolve_source("nope")
    with pytest.raises(ScenarioError, match="no such scenario file"):
        resolve_source(str(tmp_path / "absent.toml"))


def test_trajectory_keys_reach_the_planner():
    """The scenario's trajectory keys map onto the reference planner (measured force map: fit B plant)."""
    from pam_axis.scenarios.closed_loop.runner import build_reference, plant_parameters

    sc = load_builtin("pressure_move")
    ref = build_reference(sc)
    tr = sc.trajectory
    direct = Reference.plan(
        start_m=tr.start_m, waypoints_m=tr.waypoints_m, dwell_s=tr.dwell_s, max_velocity=tr.max_velocity_m_s,
        max_acceleration=tr.max_acceleration_m_s2, max_jerk=tr.max_jerk_m_s3,
        mean_pressure=tr.mean_pressure_bar * BAR,
        mean_pressure_waypoints=[p * BAR for p in tr.mean_pressure_waypoints_bar],
    )  # fmt: skip
    assert ref.duration == direct.duration
    assert [s.p_end for s in ref.segments] == [p * BAR for p in tr.mean_pressure_waypoints_bar]
    plant = plant_parameters(load_builtin("measured_force_map"))
    assert plant.muscle.force_alpha == FORCE_MAP_MEASURED["alpha"]
    assert plant_parameters(load_builtin("mass_change")).mechanics.carriage_mass == 43.0


def test_events_built_in_code_are_checked_like_files():
    assert Event(1.0, "pressure_sensor_freeze", True, duration_s=0.1).side == "both"
    with pytest.raises(ScenarioError, match="event action 'explode' is not one of"):
        Event(1.0, "explode", 1.0)
    with pytest.raises(
        ScenarioError, match=r"event.valve_stuck_v = 11.0 is out of range: must be in \[0, 10\] V"
    ):
        Event(1.0, "valve_stuck_v", 11.0, duration_s=1.0)
    with pytest.raises(ScenarioError, match=r"event\.duration_s is missing"):
        Event(1.0, "valve_stuck_v", 1.0)
    with pytest.raises(ScenarioError, match=r"event\.side is not accepted with carriage_mass_kg"):
        Event(1.0, "carriage_mass_kg", 30.0, side="left")
