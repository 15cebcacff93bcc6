"""Timed events and faults as closed-loop hooks: timing, targets, restoring, and their effect in a run."""

from __future__ import annotations

import numpy as np
import pytest

from pam_axis.scenarios.closed_loop.events import EventSchedule
from pam_axis.scenarios.closed_loop.runner import run_scenario
from pam_axis.scenarios.schema.scenario import Event, loads_scenario
from pam_axis.twin.params import BAR, PlantParameters
from pam_axis.twin.readings import SensorReading

TS = 0.002


class FakeTwin:
    """Records the plant-event calls an :class:`EventSchedule` makes."""

    def __init__(self) -> None:
        self.calls: list[tuple[float, str, float]] = []
        self.t = 0.0

    def set_carriage_mass(self, kg: float) -> None:
        self.calls.append((self.t, "mass", kg))

    def set_supply_pressure(self, pa: float) -> None:
        self.calls.append((self.t, "supply", pa))

    def set_pressure_sensor_offset(self, pa: float) -> None:
        self.calls.append((self.t, "offset", pa))


def drive(schedule: EventSchedule, n: int, reading=None, volts=(5.0, 5.0)):
    """Run the hooks over n samples like the closed loop; returns the readings and voltages they produced."""
    twin = FakeTwin()
    readings, voltages = [], []
    for k in range(n):
        t = k * TS  # sample times as the loop computes them, with rounding noise added below
        t += 1e-13 * (-1) ** k
        twin.t = t
        schedule.before_step(t, twin)
        r = reading(k, t) if reading else SensorReading(t, 0.01 * k, 4e5 + k, 3e5 - k)
        readings.append(schedule.reading(t, r))
        voltages.append(schedule.voltages(t, volts))
    return twin, readings, voltages


def test_plant_events_fire_once_at_their_sample_and_restore():
    events = [
        Event(0.010, "carriage_mass_kg", 43.0),
        Event(0.010, "supply_pressure_bar", 5.0, duration_s=0.006),
        Event(0.020, "pressure_sensor_offset_bar", 0.2, side="both"),
    ]
    twin, _, _ = drive(EventSchedule(events, PlantParameters()), 10)
    calls = [(round(t / TS), what, v) for t, what, v in twin.calls]
    assert calls == [(5, "mass", 43.0), (5, "supply", 5.0 * BAR), (8, "supply", 7.0 * BAR)]
    twin, _, _ = drive(EventSchedule(events, PlantParameters()), 11)
    assert [what for _, what, _ in twin.calls][-1] == "offset" and twin.calls[-1][2] == pytest.approx(
        0.2 * BAR
    )


def test_overlapping_supply_events_restore_what_they_replaced():
    events = [
        Event(0.002, "supply_pressure_bar", 6.0),
        Event(0.004, "supply_pressure_bar", 5.0, duration_s=0.004),
    ]
    twin, _, _ = drive(EventSchedule(events, PlantParameters()), 6)
    assert [v / BAR for _, _, v in twin.calls] == [6.0, 5.0, 6.0]


def test_sensor_offset_on_one_side_acts_on_the_reading_only():
    events = [Event(0.004, "pressure_sensor_offset_bar", -0.1, duration_s=0.004, side="right")]
    twin, readings, _ = drive(EventSchedule(events, PlantParameters()), 6)
    assert twin.calls == []
    d_right = [r.p_right - (3e5 - k) for k, r in enumerate(readings)]
    d_left = [r.p_left - (4e5 + k) for k, r in enumerate(readings)]
    assert d_right == pytest.approx([0, 0, -0.1 * BAR, -0.1 * BAR, 0, 0])
    assert d_left == [0] * 6


def test_freeze_holds_the_last_value_before_it():
    events = [Event(0.004, "pressure_sensor_freeze", True, duration_s=0.006, side="left")]
    _, readings, _ = drive(EventSchedule(events, PlantParameters()), 8)
    left = [r.p_left for r in readings]  # exact: readings pass through or are held, never recomputed
    assert left == [4e5, 4e5 + 1, 4e5 + 1, 4e5 + 1, 4e5 + 1, 4e5 + 5, 4e5 + 6, 4e5 + 7]
    assert [r.p_right for r in readings] == [3e5 - k for k in range(8)]
    assert [r.z for r in readings] == [0.01 * k for k in range(8)]


def test_encoder_glitch_is_one_jump_that_stays_or_recovers():
    stay = [Event(0.004, "encoder_glitch_m", 0.001)]
    _, readings, _ = drive(EventSchedule(stay, PlantParameters()), 6)
    assert [r.z - 0.01 * k for k, r in enumerate(readings)] == pytest.approx([0, 0, 1e-3, 1e-3, 1e-3, 1e-3])
    back = [Event(0.004, "encoder_glitch_m", -0.002, duration_s=0.004)]
    _, readings, _ = drive(EventSchedule(back, PlantParameters()), 6)
    assert [r.z - 0.01 * k for k, r in enumerate(readings)] == pytest.approx([0, 0, -2e-3, -2e-3, 0, 0])


def test_valve_stuck_overrides_the_command_for_its_duration():
    events = [Event(0.002, "valve_stuck_v", 10.0, duration_s=0.004, side="left"),
              Event(0.004, "valve_stuck_v", 0.0, duration_s=0.002, side="both")]  # fmt: skip
    schedule = EventSchedule(events, PlantParameters())
    _, _, volts = drive(schedule, 5, volts=(6.0, 4.0))
    assert volts == [(6.0, 4.0), (10.0, 4.0), (0.0, 0.0), (6.0, 4.0), (6.0, 4.0)]
    texts = [text for _, text in schedule.log]
    assert texts[0].startswith("start valve_stuck_v = 10 V (left)") and any(
        t.startswith("end") for t in texts
    )


NO_MOTION = """
name = "rest"
duration_s = 1.0
[trajectory]
start_m = 0.0
waypoints_m = [0.0]
lead_in_s = 2.0
"""


def test_encoder_glitch_moves_the_true_carriage_in_closed_loop():
    """The controller trusts its encoder: after a +2 mm glitch at rest it holds the true carriage 2 mm off."""
    sc = loads_scenario(NO_MOTION + "[[events]]\ntime_s = 0.2\nencoder_glitch_m = 0.002\n")
    res = run_scenario(sc)
    s = res.series
    err = s["z_m"] - s["z_ref_m"]
    assert not res.diverged
    assert np.max(np.abs(err[s["t_s"] < 0.2])) < 3e-4
    late = s["t_s"] > 0.8
    assert np.mean(err[late]) == pytest.approx(-0.002, abs=3e-4)
    assert [text for _, text in res.events] == ["start encoder_glitch_m = 0.002 m"]


def test_valve_stuck_and_payload_reach_the_twin():
    sc = loads_scenario(
        NO_MOTION
        + "[[events]]\ntime_s = 0.3\ncarriage_mass_kg = 43.0\n"
        + '[[events]]\ntime_s = 0.4\nvalve_stuck_v = 10.0\nvalve = "left"\nduration_s = 0.02\n'
    )
    res = run_scenario(sc)
    s = res.series
    stuck = np.flatnonzero(s["valve_left_v"] == 10.0)  # exact: the stuck voltage is the event's value
    assert s["t_s"][stuck[0]] == pytest.approx(0.4) and len(stuck) == 10
    # the open valve fills the left muscle: its pressure rises well beyond the noise
    k0 = stuck[0]
    assert s["p_left_pa"][k0 + 10] - s["p_left_pa"][k0] > 0.1 * BAR
    assert not res.diverged and np.all(np.isfinite(s["z_m"]))
    assert res.metrics["events"][0] == {"t_s": pytest.approx(0.3), "event": "start carriage_mass_kg = 43 kg"}


HARSH_FAULTS = {
    "supply to 1.5 bar": "supply_pressure_bar = 1.5",
    "both sensors frozen 1 s": "pressure_sensor_freeze = true\nduration_s = 1.0",
    "50 mm encoder glitch": "encoder_glitch_m = 0.05",
    "both valves shut 1 s": 'valve_stuck_v = 0.0\nvalve = "both"\nduration_s = 1.0',
    "1 bar sensor offset": 'pressure_sensor_offset_bar = 1.0\nsensor = "left"',
    "payload to 200 kg": "carriage_mass_kg = 200.0",
}


@pytest.mark.parametrize("fault", sorted(HARSH_FAULTS))
def test_harsh_faults_stay_finite_or_end_with_a_diagnosis(fault):
    """Mid-stroke faults far beyond the rig's margins.

    The loop either stays finite or stops with a message that names the sim time; it never hangs (a fixed
    number of samples) and never hides a NaN.
    """
    sc = loads_scenario(
        'name = "harsh"\nduration_s = 2.5\n[trajectory]\nwaypoints_m = [0.33, -0.33]\n'
        f"[[events]]\ntime_s = 0.6\n{HARSH_FAULTS[fault]}\n"
    )
    res = run_scenario(sc)
    s = res.series
    finite = all(np.all(np.isfinite(s[c])) for c in s)
    assert finite  # the rows recorded before a failure are finite too
    if res.diverged:
        assert res.error.startswith("t = ") and float(res.error.split()[2]) >= 0.6
        assert len(s["t_s"]) < round(2.5 / TS)
    else:
        assert len(s["t_s"]) == round(2.5 / TS) and res.error is None
    assert res.metrics["events"][0]["t_s"] == pytest.approx(0.6)
