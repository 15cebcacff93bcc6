"""Entity paths of a pam-axis recording and the Rerun viewer layout built from them.

One place names every entity that :mod:`pam_axis.scenarios.rerun.log` writes, so that the logger, the blueprint and the
tests cannot drift apart. The layout: the 3D view of the axis on the left; beside it two columns of time
series (tracking, pressures) and (valves, disturbance estimate, NMPC compute time), all on the ``sim_time``
timeline.
"""

from __future__ import annotations

import rerun.blueprint as rrb

#: Timeline of every temporal entity: simulated time, a duration in s.
TIMELINE = "sim_time"

#: Root of the 3D scene (world frame of the twin: x along the carriage guide, z up, hinge axis +y). The bodies
#: of the MJCF each have an entity; their geoms and sites are drawn under it (``axis/base/base_plate``, ...).
AXIS = "axis"
BASE = f"{AXIS}/base"
GUIDEWAY_FRONT = f"{AXIS}/guideway_front"
GUIDEWAY_BACK = f"{AXIS}/guideway_back"
END_STOPS = f"{AXIS}/end_stops"
#: Rocker frame: rotated about +y by phi at every sample.
ROCKER = f"{AXIS}/rocker"
CONNECTING_RODS = f"{ROCKER}/connecting_rods"
#: Head bearing slider: translated along the rocker axis to l / cos(phi) at every sample.
HEAD_SLIDER = f"{ROCKER}/head_slider"
#: Carriage frame: translated to (z, 0, l) at every sample (the MuJoCo body ``carriage``).
CARRIAGE = f"{AXIS}/carriage"
#: Ghost of the carriage at the reference position (z_ref, 0, l).
CARRIAGE_REF = f"{AXIS}/carriage_ref"
#: The two muscles, one line strip per sample from the frame mount to the rocker mount.
MUSCLE_LEFT = f"{AXIS}/muscles/left"
MUSCLE_RIGHT = f"{AXIS}/muscles/right"

PLOTS = "plots"
POSITION = f"{PLOTS}/position_m"
POSITION_ERROR = f"{PLOTS}/position_error_mm"
MEAN_PRESSURE = f"{PLOTS}/mean_pressure_bar"
PRESSURES = f"{PLOTS}/pressure_bar"
VALVES = f"{PLOTS}/valve_v"
TAU_U = f"{PLOTS}/tau_u_hat_nm"
NMPC_TIME = f"{PLOTS}/nmpc_time_ms"
#: Scenario events (payload steps, supply drops, faults) as text entries on the timeline.
EVENTS = "events"

#: Every temporal scalar entity, each one series.
SERIES_ENTITIES = (
    f"{POSITION}/z",
    f"{POSITION}/z_ref",
    f"{POSITION_ERROR}/error",
    f"{MEAN_PRESSURE}/p_mean",
    f"{MEAN_PRESSURE}/p_mean_ref",
    f"{PRESSURES}/left",
    f"{PRESSURES}/right",
    f"{VALVES}/left",
    f"{VALVES}/right",
    f"{TAU_U}/estimate",
    f"{NMPC_TIME}/step",
)
#: Every temporal 3D entity (one row per sample).
MOTION_ENTITIES = (ROCKER, HEAD_SLIDER, CARRIAGE, CARRIAGE_REF, MUSCLE_LEFT, MUSCLE_RIGHT)


def _series_view(origin: str, name: str) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(origin=origin, name=name, plot_legend=rrb.PlotLegend(visible=True))


def make_blueprint() -> rrb.Blueprint:
    """The viewer layout of a pam-axis recording.

    Returns
    -------
    rerun.blueprint.Blueprint
        A 3D view of the axis (camera looking at the yz-plane of the paper from the front) beside the time
        series z vs z_ref, position error, mean pressure vs reference, muscle pressures, valve voltages,
        disturbance estimate tau_U and NMPC compute time per step.
    """
    scene = rrb.Spatial3DView(
        origin=AXIS,
        name="Axis",
        eye_controls=rrb.EyeControls3D(
            position=(0.0, -2.6, 0.55), look_target=(0.0, 0.0, 0.45), eye_up=(0.0, 0.0, 1.0)
        ),
    )
    tracking = rrb.Vertical(
        _series_view(POSITION, "Carriage position z vs z_ref [m]"),
        _series_view(POSITION_ERROR, "Position error z - z_ref [mm]"),
        _series_view(MEAN_PRESSURE, "Mean pressure p_M vs reference [bar abs]"),
        _series_view(PRESSURES, "Muscle pressures p_l, p_r [bar abs]"),
        name="Tracking",
    )
    inputs = rrb.Vertical(
        _series_view(VALVES, "Valve voltages [V]"),
        _series_view(TAU_U, "Disturbance estimate tau_U [N m]"),
        _series_view(NMPC_TIME, "NMPC compute time per step [ms]"),
        rrb.TextLogView(origin=EVENTS, name="Scenario events"),
        row_shares=[3, 3, 3, 1],
        name="Controller",
    )
    return rrb.Blueprint(
        rrb.Horizontal(scene, tracking, inputs, column_shares=[3, 2, 2]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=TIMELINE, state="expanded"),
    )
