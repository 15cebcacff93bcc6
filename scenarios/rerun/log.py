"""Rerun recordings of pam-axis runs: one recording per run, geometry once, the series with ``send_columns``.

Usage from a runner (flags of :func:`rerun.script_add_args`, sinks in :mod:`pam_axis.scenarios.rerun.sink`)::

    recording = open_recording(args, name=scenario.name)     # None: no sink requested
    if recording is not None:
        with recording:                      # a file sink is committed on success, removed on an exception
            log_run(recording.rec, result.series, result.plant, scenario_properties=scenario.to_dict(),
                    events=result.events)

or, to watch a run while it is computed, feed a :class:`LiveLogger` with the rows as they arrive. Without a
sink nothing must be logged at all: a recording with no sink keeps everything in memory.

The scene is the twin's world frame: x along the carriage guide (the paper's z), z up (the paper's y), the
rocker's hinge axis +y through the origin. The static parts are the twin's MuJoCo model
(:mod:`pam_axis.scenarios.rerun.scene`); per sample the rocker turns about +y by phi, the head slider sits at
l / cos(phi) on the rocker, the carriage at (z, 0, l), and each muscle is a line strip from its frame mount to
its rocker mount (eq. 3 of the paper: its length is :func:`pam_axis.twin.physics.kinematics.muscle_length`).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import pyarrow as pa
import rerun as rr

from pam_axis.errors import InputError
from pam_axis.provenance import versions
from pam_axis.scenarios.outputs import columns
from pam_axis.scenarios.rerun import blueprint as bp
from pam_axis.scenarios.rerun.scene import log_model_geometry
from pam_axis.scenarios.rerun.sink import RunRecording, open_recording, wants_recording
from pam_axis.twin.model.builder import build_model
from pam_axis.twin.params import ATMOSPHERE_PA, BAR, PlantParameters
from pam_axis.twin.physics.kinematics import LEFT, RIGHT

__all__ = [
    "LOGGED_COLUMNS",
    "AxisGeometry",
    "LiveLogger",
    "RunRecording",
    "flatten_properties",
    "log_events",
    "log_properties",
    "log_run",
    "log_series",
    "log_static_geometry",
    "muscle_style",
    "open_recording",
    "wants_recording",
]

#: Series columns this module reads (a subset of the closed loop's series contract).
LOGGED_COLUMNS = columns.RERUN

#: Muscle radius drawn at atmospheric pressure and its growth up to 6 bar gauge, m (display only).
MUSCLE_RADIUS_M = 0.010
MUSCLE_RADIUS_GAIN_M = 0.010
#: Colours of the left and right muscle, the same as their traces in the plots (p_l, u_l, F_l green; the right
#: ones purple); the 3D muscles go from dark (0 bar gauge) through this colour (3 bar) to light (6 bar).
LEFT_RGB = (44, 160, 44)
RIGHT_RGB = (148, 103, 189)
_RAMP_BAR = np.array([0.0, 3.0, 6.0])


@dataclass(frozen=True)
class AxisGeometry:
    """Dimensions of the mechanism that the 3D view draws, m."""

    lever_length: float  # l: pivot to the carriage guide at z_C = 0
    mount_height: float  # l_A: muscle mounts on the rocker
    rocker_offset: float  # b: lateral offset of the rocker mounts
    frame_offset: float  # a: lateral position of the frame mounts

    @classmethod
    def from_params(cls, params: PlantParameters) -> AxisGeometry:
        """Compute the geometry of a plant parameter set."""
        m = params.mechanics
        return cls(m.lever_length, m.mount_height, m.rocker_mount_offset, params.frame_mount_offset)

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> AxisGeometry:
        """Read the geometry of a compiled twin model, from its named sites and bodies."""
        frame, rocker = model.site("mount_frame_left").pos, model.site("mount_rocker_left").pos
        return cls(float(model.body("carriage").pos[2]), float(frame[2]), float(rocker[0]), float(frame[0]))

    def frame_mount(self, side: float) -> np.ndarray:
        """World position of a muscle's frame-side mount, shape (3,); side = LEFT (+1) or RIGHT (-1)."""
        return np.array([side * self.frame_offset, 0.0, self.mount_height])

    def rocker_mount(self, phi: np.ndarray, side: float) -> np.ndarray:
        """World position of a rocker-side mount, shape (n, 3): (side b, 0, l_A) turned about +y by phi."""
        phi = np.asarray(phi, dtype=float)
        s, c = np.sin(phi), np.cos(phi)
        b, la = side * self.rocker_offset, self.mount_height
        return np.stack([b * c + la * s, np.zeros_like(phi), -b * s + la * c], axis=-1)


_SERIES_STYLE = {
    # The references wide and translucent, the measured value thin and opaque: both stay visible where they
    # coincide (which is most of the time).
    f"{bp.POSITION}/z": ("z", (80, 170, 255), 1.5),
    f"{bp.POSITION}/z_ref": ("z_ref", (255, 200, 80, 70), 5.0),
    f"{bp.POSITION_ERROR}/error": ("z - z_ref", (214, 39, 40), 1.5),
    f"{bp.MEAN_PRESSURE}/p_mean": ("p_M", (80, 170, 255), 1.5),
    f"{bp.MEAN_PRESSURE}/p_mean_ref": ("p_M ref", (255, 200, 80, 70), 5.0),
    f"{bp.PRESSURES}/left": ("p_l (left)", LEFT_RGB, 1.5),
    f"{bp.PRESSURES}/right": ("p_r (right)", RIGHT_RGB, 1.5),
    f"{bp.ROCKER_ANGLE}/phi": ("phi", (31, 119, 180), 1.5),
    f"{bp.FORCES}/left": ("F_l (left)", LEFT_RGB, 1.5),
    f"{bp.FORCES}/right": ("F_r (right)", RIGHT_RGB, 1.5),
    f"{bp.VALVES}/left": ("u_l (left)", LEFT_RGB, 1.5),
    f"{bp.VALVES}/right": ("u_r (right)", RIGHT_RGB, 1.5),
    f"{bp.TAU_U}/estimate": ("tau_U estimate", (255, 127, 14), 1.5),
    f"{bp.NMPC_TIME}/step": ("NMPC step", (140, 86, 75), 1.0),
    f"{bp.NMPC_TIME}/budget": ("sample time (budget)", (214, 39, 40), 2.0),
    f"{bp.MASS}/estimate": ("m_C in the control model", (23, 190, 207), 1.5),
}
#: Optional series column -> its entity (logged when the series has it).
_OPTIONAL_SCALARS = {"carriage_mass_hat_kg": f"{bp.MASS}/estimate"}


def muscle_style(
    pressure_pa: np.ndarray, base_rgb: tuple[int, int, int] = LEFT_RGB
) -> tuple[np.ndarray, np.ndarray]:
    """Radii (m, float32) and RGBA colours (uint8) showing absolute muscle pressures.

    Parameters
    ----------
    pressure_pa : numpy.ndarray
        Absolute muscle pressures, Pa.
    base_rgb : tuple of int
        The muscle's colour (that of its plot traces), shown at 3 bar gauge; darker below, lighter above.

    Returns
    -------
    tuple of numpy.ndarray
        Radii growing with the pressure, and the colours.
    """
    gauge_bar = np.clip((np.asarray(pressure_pa, dtype=float) - ATMOSPHERE_PA) / BAR, 0.0, 6.0)
    radii = (MUSCLE_RADIUS_M + MUSCLE_RADIUS_GAIN_M * gauge_bar / 6.0).astype(np.float32)
    base = np.asarray(base_rgb, dtype=float)
    ramp = np.stack([0.35 * base, base, base + 0.6 * (255.0 - base)])
    rgb = np.stack([np.interp(gauge_bar, _RAMP_BAR, ramp[:, k]) for k in range(3)], axis=-1)
    colours = np.concatenate([rgb, np.full((rgb.shape[0], 1), 255.0)], axis=-1)
    return radii, colours.round().astype(np.uint8)


def _as_geometry(params: PlantParameters | AxisGeometry) -> AxisGeometry:
    return params if isinstance(params, AxisGeometry) else AxisGeometry.from_params(params)


def log_static_geometry(
    rec: rr.RecordingStream, params: PlantParameters, model: mujoco.MjModel | None = None
) -> list[str]:
    """Log the twin's model (every body, geom and site), the end stops and the series styles, statically.

    Parameters
    ----------
    rec
        The run's recording (with a sink set).
    params
        The plant parameters the run used.
    model
        The twin's model (``twin.model``); default: the model built from ``params``.

    Returns
    -------
    list of str
        The entity paths of the geoms drawn.
    """
    if model is None:
        model = build_model(params)
    rec.log(bp.AXIS, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    drawn = log_model_geometry(rec, model, params.mechanics.end_stop)
    for path, (name, colour, width) in _SERIES_STYLE.items():
        rec.log(path, rr.SeriesLines(names=name, colors=colour, widths=width), static=True)
    return drawn


def _require(series: Mapping[str, Any], names: tuple[str, ...]) -> int:
    missing = [c for c in names if c not in series]
    if missing:
        raise InputError(f"series lacks the columns {missing}")
    lengths = {np.shape(series[c]) for c in names}
    if len(lengths) != 1 or len(next(iter(lengths))) != 1:
        raise InputError(f"series columns must be 1-D and of one length, got shapes {sorted(lengths)}")
    return int(next(iter(lengths))[0])


def log_series(
    rec: rr.RecordingStream,
    series: Mapping[str, Any],
    params: PlantParameters | AxisGeometry,
    budget_s: float = 0.002,
) -> int:
    """Send a run's series (or a chunk of it) as columns on the ``sim_time`` timeline.

    Per sample: the rocker frame (rotation about +y by phi), the head slider on it (translation l / cos(phi)
    along the rocker), the carriage frame (translation (z, 0, l)), the reference ghost (z_ref, 0, l), both
    muscles as line strips from the frame mount to the rocker mount with pressure-coded radius and colour, and
    one scalar per time series.

    Parameters
    ----------
    rec
        The run's recording (with a sink set).
    series
        Columns of the closed-loop series contract (SI); at least :data:`LOGGED_COLUMNS`.
    params
        The plant parameters (or an :class:`AxisGeometry`) the run used.
    budget_s
        The controller's sample time, s: the compute budget drawn beside the NMPC time.

    Returns
    -------
    int
        Number of samples sent.
    """
    n = _require(series, LOGGED_COLUMNS)
    if n == 0:
        return 0
    if isinstance(params, PlantParameters):
        budget_s = params.simulation.control_period
    g = _as_geometry(params)
    col = {c: np.asarray(series[c], dtype=float) for c in LOGGED_COLUMNS}
    index = [rr.TimeColumn(bp.TIMELINE, duration=col["t_s"])]
    half = 0.5 * col["phi_rad"]
    zeros = np.zeros(n)
    quat = np.stack([zeros, np.sin(half), zeros, np.cos(half)], axis=-1)  # xyzw, about +y
    rec.send_columns(bp.ROCKER, indexes=index, columns=rr.Transform3D.columns(quaternion=quat))
    height = np.full(n, g.lever_length)
    slider = np.stack([zeros, zeros, g.lever_length / np.cos(col["phi_rad"])], axis=-1)  # along the rocker
    rec.send_columns(bp.HEAD_SLIDER, indexes=index, columns=rr.Transform3D.columns(translation=slider))
    for path, x in ((bp.CARRIAGE, col["z_m"]), (bp.CARRIAGE_REF, col["z_ref_m"])):
        translation = np.stack([x, zeros, height], axis=-1)
        rec.send_columns(path, indexes=index, columns=rr.Transform3D.columns(translation=translation))
    for path, side, p, rgb in (
        (bp.MUSCLE_LEFT, LEFT, col["p_left_pa"], LEFT_RGB),
        (bp.MUSCLE_RIGHT, RIGHT, col["p_right_pa"], RIGHT_RGB),
    ):
        strips = np.empty((n, 2, 3))
        strips[:, 0, :] = g.frame_mount(side)
        strips[:, 1, :] = g.rocker_mount(col["phi_rad"], side)
        radii, colours = muscle_style(p, rgb)
        rec.send_columns(
            path,
            indexes=index,
            columns=rr.LineStrips3D.columns(strips=segments_array(strips), radii=radii, colors=colours),
        )
    scalars = {
        f"{bp.POSITION}/z": col["z_m"],
        f"{bp.POSITION}/z_ref": col["z_ref_m"],
        f"{bp.POSITION_ERROR}/error": 1e3 * (col["z_m"] - col["z_ref_m"]),
        f"{bp.MEAN_PRESSURE}/p_mean": col["p_mean_pa"] / BAR,
        f"{bp.MEAN_PRESSURE}/p_mean_ref": col["p_mean_ref_pa"] / BAR,
        f"{bp.PRESSURES}/left": col["p_left_pa"] / BAR,
        f"{bp.PRESSURES}/right": col["p_right_pa"] / BAR,
        f"{bp.VALVES}/left": col["valve_left_v"],
        f"{bp.VALVES}/right": col["valve_right_v"],
        f"{bp.TAU_U}/estimate": col["tau_u_hat_nm"],
        f"{bp.NMPC_TIME}/step": 1e3 * col["nmpc_time_s"],
        f"{bp.NMPC_TIME}/budget": np.full(n, 1e3 * budget_s),
        f"{bp.ROCKER_ANGLE}/phi": np.degrees(col["phi_rad"]),
        f"{bp.FORCES}/left": col["force_left_n"],
        f"{bp.FORCES}/right": col["force_right_n"],
    }
    for column, path in _OPTIONAL_SCALARS.items():
        if column in series:
            scalars[path] = np.asarray(series[column], dtype=float)[:n]
    for path, values in scalars.items():
        rec.send_columns(path, indexes=index, columns=rr.Scalars.columns(scalars=values))
    return n


@functools.cache
def _strip_type() -> pa.DataType:
    """Rerun's Arrow type of a batch of 3D line strips (read from Rerun, so it follows its version)."""
    return rr.components.LineStrip3DBatch([[[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]]).as_arrow_array().type


def segments_array(segments: np.ndarray) -> pa.Array:
    """Line strips of two points each, (n, 2, 3), as Rerun's Arrow array, built without a loop per strip.

    Rerun's own conversion of an (n, 2, 3) array computes the strip offsets in a Python loop (about 0.15 us
    a strip); this gives the same array from numpy in one go.

    Parameters
    ----------
    segments : numpy.ndarray
        Start and end point of each strip, shape (n, 2, 3), m.

    Returns
    -------
    pyarrow.Array
        The strips, for ``rr.LineStrips3D.columns(strips=...)``.
    """
    segments = np.asarray(segments)
    if segments.ndim != 3 or segments.shape[1:] != (2, 3):
        raise InputError(f"segments must have the shape (n, 2, 3), got {segments.shape}")
    strip_type = _strip_type()
    points = pa.FixedSizeListArray.from_arrays(
        pa.array(segments.astype(np.float32).reshape(-1)), type=strip_type.value_type
    )
    offsets = pa.array(np.arange(0, 2 * segments.shape[0] + 1, 2, dtype=np.int32))
    return pa.ListArray.from_arrays(offsets, points, type=strip_type)


def log_events(rec: rr.RecordingStream, events: Sequence[tuple[float, str]]) -> int:
    """Log scenario events ``(t_s, text)`` (e.g. ``RunResult.events``) as text entries on ``sim_time``."""
    if not events:
        return 0
    times = np.array([float(t) for t, _ in events])
    texts = [str(text) for _, text in events]
    index = [rr.TimeColumn(bp.TIMELINE, duration=times)]
    rec.send_columns(
        bp.EVENTS, indexes=index, columns=rr.TextLog.columns(text=texts, level=["INFO"] * len(texts))
    )
    return len(texts)


def flatten_properties(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Flatten nested mappings and lists of mappings into dotted keys (``events.0.time_s``); drop ``None``."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten_properties(value, f"{name}."))
        elif isinstance(value, list | tuple) and value and all(isinstance(v, Mapping) for v in value):
            for i, item in enumerate(value):
                out.update(flatten_properties(item, f"{name}.{i}."))
        elif isinstance(value, list | tuple):
            out[name] = list(value)
        elif value is not None:
            out[name] = value if isinstance(value, bool | int | float | str) else str(value)
    return out


def _plant_properties(params: PlantParameters) -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for group, fields in params.describe().items():
        for key, entry in fields.items():
            if entry["value"] is None:  # an optional key that is not given
                continue
            unit = entry.get("unit", "")
            shown = unit and unit not in ("1", "-")  # "-": a choice
            flat[f"{group}.{key} [{unit}]" if shown else f"{group}.{key}"] = entry["value"]
    return flat


def log_properties(
    rec: rr.RecordingStream, params: PlantParameters, scenario_properties: Mapping[str, Any] | None
) -> None:
    """Attach the scenario (flattened) and the plant parameter set as recording properties."""
    if scenario_properties:
        name = scenario_properties.get("name")
        if isinstance(name, str) and name:
            rec.send_recording_name(name)
        rec.send_property("scenario", rr.AnyValues(**flatten_properties(scenario_properties)))
    rec.send_property("plant", rr.AnyValues(**_plant_properties(params)))
    rec.send_property("versions", rr.AnyValues(**{k.replace("-", "_"): v for k, v in versions().items()}))


def log_run(
    rec: rr.RecordingStream,
    series: Mapping[str, Any],
    params: PlantParameters,
    scenario_properties: Mapping[str, Any] | None = None,
    model: mujoco.MjModel | None = None,
    events: Sequence[tuple[float, str]] = (),
) -> int:
    """Log a whole run: properties, static geometry and styles, then every sample with ``send_columns``.

    Parameters
    ----------
    rec
        The run's recording (with a sink set), e.g. ``open_recording(...).rec``.
    series
        The run's series (closed-loop contract columns, SI).
    params
        The plant parameters the run started with.
    scenario_properties
        The resolved scenario (nested mapping as read from TOML), attached as recording properties; its
        ``name`` becomes the recording name.
    model
        The twin's model (``twin.model``) to draw; default: built from ``params``.
    events
        The run's scenario events ``(t_s, text)`` (``RunResult.events``), shown in the events log.

    Returns
    -------
    int
        Number of samples logged.
    """
    log_properties(rec, params, scenario_properties)
    log_static_geometry(rec, params, model)
    log_events(rec, events)
    n = log_series(rec, series, params)
    # The layout, fitted to the run (a file sink is opened without one, so the file holds exactly this one).
    rec.send_blueprint(bp.make_blueprint(plot_ranges(series) if n else None, events=bool(events)))
    return n


def plot_ranges(series: Mapping[str, Any]) -> dict[str, tuple[float, float]]:
    """Readable y ranges of the position-error, mean-pressure and NMPC-time plots for a whole run.

    Parameters
    ----------
    series : Mapping[str, Any]
        The run's series (closed-loop contract columns, SI).

    Returns
    -------
    dict
        Plot entity -> (low, high) in the plot's unit (mm, bar, ms), from
        :func:`pam_axis.scenarios.rerun.blueprint.readable_range`: the position error symmetric about zero
        and at least +-0.5 mm, the mean pressure at least 0.4 bar wide, the NMPC time from 0 to above both
        its 99th percentile and the 2 ms budget.
    """
    error_mm = 1e3 * (np.asarray(series["z_m"], dtype=float) - np.asarray(series["z_ref_m"], dtype=float))
    p_mean = (
        np.concatenate([np.asarray(series[c], dtype=float) for c in ("p_mean_pa", "p_mean_ref_pa")]) / BAR
    )
    step_ms = 1e3 * np.asarray(series["nmpc_time_s"], dtype=float)
    finite = step_ms[np.isfinite(step_ms)]
    # Up to the 99th percentile (or the budget): a few scheduler hiccups of a shared machine must not squash
    # the budget line and the typical step into the bottom pixel row.
    top_ms = max(2.0, float(np.percentile(finite, 99)) if finite.size else 0.0)
    return {
        bp.POSITION_ERROR: bp.readable_range(
            float(np.nanmin(error_mm)), float(np.nanmax(error_mm)), min_span=1.0, symmetric=True
        ),
        bp.MEAN_PRESSURE: bp.readable_range(float(np.nanmin(p_mean)), float(np.nanmax(p_mean)), min_span=0.4),
        bp.NMPC_TIME: bp.readable_range(0.0, top_ms, min_span=2.0, floor=0.0),
    }


class LiveLogger:
    """Stream a run into a recording while it is computed, in chunks of ``chunk_samples`` rows.

    Parameters
    ----------
    rec
        The run's recording (with a live sink such as a spawned or connected viewer).
    params
        The plant parameters of the run.
    scenario_properties
        The resolved scenario, attached as recording properties.
    chunk_samples
        Rows buffered before they are sent (50 rows = 0.1 s of a 2 ms loop).
    model
        The twin's model (``twin.model``) to draw; default: built from ``params``.
    """

    def __init__(
        self,
        rec: rr.RecordingStream,
        params: PlantParameters,
        scenario_properties: Mapping[str, Any] | None = None,
        *,
        chunk_samples: int = 50,
        model: mujoco.MjModel | None = None,
    ) -> None:
        if chunk_samples < 1:
            raise InputError(f"chunk_samples = {chunk_samples} must be >= 1")
        self.rec, self.params, self.chunk_samples = rec, params, chunk_samples
        self._rows: dict[str, list[float]] = {c: [] for c in LOGGED_COLUMNS}
        self.sent = 0
        log_properties(rec, params, scenario_properties)
        log_static_geometry(rec, params, model)

    def append(self, row: Mapping[str, float]) -> None:
        """Buffer one sample (a mapping with at least :data:`LOGGED_COLUMNS`); send when a chunk is full."""
        missing = [c for c in LOGGED_COLUMNS if c not in row]
        if missing:
            raise InputError(f"sample lacks the columns {missing}")
        for c, values in self._rows.items():
            values.append(float(row[c]))
        if len(self._rows["t_s"]) >= self.chunk_samples:
            self.flush()

    def send_new(self, series: Mapping[str, Any], count: int | None = None) -> None:
        """Send the rows of a growing series not sent yet, up to ``count`` (default: all it holds)."""
        self.flush()
        n = _require(series, LOGGED_COLUMNS) if count is None else count
        if n > self.sent:
            cols = (*LOGGED_COLUMNS, *(c for c in _OPTIONAL_SCALARS if c in series))
            self.sent += log_series(
                self.rec, {c: np.asarray(series[c])[self.sent : n] for c in cols}, self.params
            )

    def flush(self) -> None:
        """Send the buffered rows now."""
        if self._rows["t_s"]:
            self.sent += log_series(self.rec, {c: np.array(v) for c, v in self._rows.items()}, self.params)
            for values in self._rows.values():
                values.clear()

    def close(self) -> None:
        """Send what is left."""
        self.flush()


def log_controller_side(
    rec: rr.RecordingStream,
    series: Mapping[str, Any],
    params: PlantParameters,
    scenario_properties: Mapping[str, Any] | None = None,
) -> int:
    """Log a session of ``pam-axis control`` (the controller's side of a rig) as a run is logged.

    On a rig only the sensors are known: the carriage is drawn at the encoder reading, the rocker at
    phi = atan(z / l) of it, the muscles with the measured pressures; the muscle forces are not known (NaN).

    Parameters
    ----------
    rec
        The session's recording (with a sink set).
    series
        The session's columns (:data:`pam_axis.scenarios.outputs.columns.CONTROLLER_SIDE`).
    params
        The controller's model parameters (the geometry drawn).
    scenario_properties
        Stored as recording properties.

    Returns
    -------
    int
        Number of samples sent.
    """
    z = np.asarray(series["z_sensor_m"], float)
    p_left = np.asarray(series["p_left_sensor_pa"], float)
    p_right = np.asarray(series["p_right_sensor_pa"], float)
    unknown = np.full(z.shape, np.nan)
    as_run = dict(series)
    as_run.update(
        {
            "z_m": z,
            "phi_rad": np.arctan(z / params.mechanics.lever_length),
            "p_left_pa": p_left,
            "p_right_pa": p_right,
            "p_mean_pa": 0.5 * (p_left + p_right),
            "force_left_n": unknown,
            "force_right_n": unknown,
        }
    )
    return log_run(rec, as_run, params, scenario_properties=scenario_properties)
