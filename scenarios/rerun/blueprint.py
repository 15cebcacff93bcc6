"""Entity paths of a pam-axis recording and the Rerun viewer layout built from them.

One place names every entity that :mod:`pam_axis.scenarios.rerun.log` writes, so that the logger, the
blueprint and the tests cannot drift apart. The layout: the 3D view of the axis on the left; beside it two
columns of time series (tracking, pressures) and (valves, disturbance estimate, NMPC compute time), all on the
``sim_time`` timeline.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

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
MASS = f"{PLOTS}/carriage_mass_kg"
ROCKER_ANGLE = f"{PLOTS}/rocker_angle_deg"
FORCES = f"{PLOTS}/muscle_force_n"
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
    f"{NMPC_TIME}/budget",
    f"{ROCKER_ANGLE}/phi",
    f"{FORCES}/left",
    f"{FORCES}/right",
)

#: Default camera of the 3D view, world frame, m: behind the hinge axis (+y), a little above the guideways, so
#: that +x (the frame mount of the ``left`` muscle, the paper's +z) is on the left of the picture and both
#: guideways are seen.
CAMERA_POSITION = (0.3, 2.25, 1.05)
CAMERA_TARGET = (0.0, 0.0, 0.40)

#: Plots whose y range the blueprint sets (the others scale to their data), in their units.
RANGED_PLOTS = (POSITION_ERROR, MEAN_PRESSURE, NMPC_TIME)
#: Ranges before any data is known (live viewers): the paper's moving bars around the nominal set-points
#: (2 mm position error, 4 bar +- 1.1 bar mean pressure) and the 2 ms sample of the controller.
DEFAULT_RANGES: dict[str, tuple[float, float]] = {
    POSITION_ERROR: (-2.0, 2.0),
    MEAN_PRESSURE: (2.9, 5.1),
    NMPC_TIME: (0.0, 2.5),
}


def nice_step(span: float) -> float:
    """Choose a 1-2-5 step that divides ``span`` into about four ticks."""
    raw = max(abs(span), 1e-12) / 4.0
    exponent = math.floor(math.log10(raw))
    for mantissa in (1.0, 2.0, 5.0, 10.0):
        step = mantissa * 10.0**exponent
        if step >= raw:
            return step
    return 10.0 ** (exponent + 1)


def readable_range(
    lo: float, hi: float, *, min_span: float, symmetric: bool = False, floor: float | None = None
) -> tuple[float, float]:
    """Choose a y range that holds ``lo..hi`` with a margin and shows several labelled ticks.

    Parameters
    ----------
    lo, hi : float
        The data's extremes.
    min_span : float
        Smallest span shown (so that a quiet signal does not fill the plot with one tick).
    symmetric : bool
        Centre the range on zero (errors).
    floor : float, optional
        Lowest value shown (e.g. 0 for a compute time).

    Returns
    -------
    tuple of float
        ``(low, high)``: multiples of a 1-2-5 tick step, widened by 8 % so that the outer ticks are labelled.
    """
    if not (math.isfinite(lo) and math.isfinite(hi)):
        lo, hi = 0.0, 0.0
    if symmetric:
        half = max(abs(lo), abs(hi), 0.5 * min_span) * 1.1
        step = nice_step(2.0 * half)
        half = math.ceil(half / step) * step * 1.08  # a margin beyond the outer ticks, for their labels
        return -half, half
    mid, half = 0.5 * (lo + hi), max(0.5 * (hi - lo), 0.5 * min_span) * 1.1
    lo, hi = mid - half, mid + half
    if floor is not None:
        lo = max(lo, floor)
    step = nice_step(hi - lo)
    lo, hi = math.floor(lo / step) * step, math.ceil(hi / step) * step
    if floor is not None and lo <= floor:
        return floor, hi + 0.08 * (hi - floor)
    # A margin beyond the outer ticks, so that the viewer draws their labels too.
    margin = 0.08 * (hi - lo)
    return lo - margin, hi + margin


#: Temporal scalar entities logged when the series has their column (the mass estimate of newer runs).
OPTIONAL_SERIES_ENTITIES = (f"{MASS}/estimate",)
#: Every temporal 3D entity (one row per sample).
MOTION_ENTITIES = (ROCKER, HEAD_SLIDER, CARRIAGE, CARRIAGE_REF, MUSCLE_LEFT, MUSCLE_RIGHT)


def _series_view(
    origin: str, name: str, ranges: Mapping[str, tuple[float, float]] | None = None
) -> rrb.TimeSeriesView:
    y_range = (ranges or {}).get(origin)
    axis = rrb.ScalarAxis(range=y_range, zoom_lock=False) if y_range is not None else None
    return rrb.TimeSeriesView(origin=origin, name=name, plot_legend=rrb.PlotLegend(visible=True), axis_y=axis)


def make_blueprint(
    ranges: Mapping[str, tuple[float, float]] | None = None, *, events: bool = True
) -> rrb.Blueprint:
    """Build the viewer layout of a pam-axis recording.

    Parameters
    ----------
    ranges : Mapping[str, tuple[float, float]], optional
        y range per plot of :data:`RANGED_PLOTS` (see :func:`readable_range`); default :data:`DEFAULT_RANGES`.
    events : bool
        Show the scenario-events log (leave it out for a run without events).

    Returns
    -------
    rerun.blueprint.Blueprint
        A 3D view of the axis beside the time series z vs z_ref, position error, mean pressure vs reference,
        muscle pressures, rocker angle, muscle forces, valve voltages, disturbance estimate tau_U, NMPC
        compute time per step against the 2 ms budget and the carriage mass of the control model.

    Notes
    -----
    The camera looks at the axis from behind the hinge axis (+y), a little from above, so that the muscle
    named ``left`` (frame mount at +a, the upper sign of eq. 3) is drawn on the left, both guideways are seen,
    and the carriage moves left for +z.
    """
    ranges = DEFAULT_RANGES if ranges is None else ranges
    scene = rrb.Spatial3DView(
        origin=AXIS,
        name="Axis (left muscle on the left)",
        eye_controls=rrb.EyeControls3D(
            position=CAMERA_POSITION, look_target=CAMERA_TARGET, eye_up=(0.0, 0.0, 1.0)
        ),
    )
    tracking = rrb.Vertical(
        _series_view(POSITION, "Carriage position z vs z_ref [m]"),
        _series_view(POSITION_ERROR, "Position error z - z_ref [mm]", ranges),
        _series_view(MEAN_PRESSURE, "Mean pressure p_M vs reference [bar abs]", ranges),
        name="Tracking",
    )
    muscles = rrb.Vertical(
        _series_view(PRESSURES, "Muscle pressures p_l (left), p_r (right) [bar abs]"),
        _series_view(FORCES, "Muscle forces F_l, F_r [N]"),
        _series_view(ROCKER_ANGLE, "Rocker angle phi [deg]"),
        name="Muscles and rocker",
    )
    controller = [
        _series_view(VALVES, "Valve voltages u_l, u_r [V]"),
        _series_view(TAU_U, "Disturbance estimate tau_U [N m]"),
        _series_view(NMPC_TIME, "NMPC compute time per step [ms], 2 ms budget", ranges),
        _series_view(MASS, "Carriage mass in the control model [kg]"),
    ]
    if events:
        controller.append(rrb.TextLogView(origin=EVENTS, name="Scenario events"))
    inputs = rrb.Vertical(*controller, row_shares=[3] * 3 + [2] + [1] * events, name="Controller")
    return rrb.Blueprint(
        rrb.Horizontal(scene, tracking, muscles, inputs, column_shares=[5, 3, 3, 3]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
    )
