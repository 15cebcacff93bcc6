"""Rerun recording of a run: geometry against eq. (3), and saved .rrd files read back with RrdReader."""

from __future__ import annotations

import types
from pathlib import Path

import mujoco
import numpy as np
import pytest
from rerun.chunk import RrdReader

from pam_axis.scenarios.rerun import blueprint as bp
from pam_axis.scenarios.rerun import log as rl
from pam_axis.scenarios.rerun import scene
from pam_axis.twin.model.builder import build_model
from pam_axis.twin.params import BAR, PlantParameters
from pam_axis.twin.physics.kinematics import LEFT, RIGHT, carriage_position, muscle_length

SERIES_COLUMNS = (
    "t_s", "z_m", "z_ref_m", "phi_rad", "phi_dot_rad_s", "p_left_pa", "p_right_pa", "p_mean_pa",
    "p_mean_ref_pa",
    "valve_left_v", "valve_right_v", "force_left_n", "force_right_n", "tau_u_hat_nm", "nmpc_time_s",
)  # fmt: skip
PARAMS = PlantParameters()
LEVER = PARAMS.mechanics.lever_length


def synthetic_series(n: int = 500) -> dict[str, np.ndarray]:
    """Build a kinematically consistent series with every contract column (z = l tan phi)."""
    t = np.arange(n) * 2e-3
    phi = 0.4 * np.sin(2.0 * t)
    z = LEVER * np.tan(phi)
    p_l, p_r = 4e5 + 2.5e5 * np.sin(3.0 * t), 4e5 - 2.5e5 * np.sin(3.0 * t)
    return {
        "t_s": t, "z_m": z, "z_ref_m": z + 1e-3 * np.cos(7.0 * t), "phi_rad": phi,
        "phi_dot_rad_s": 0.8 * np.cos(2 * t), "p_left_pa": p_l, "p_right_pa": p_r,
        "p_mean_pa": 0.5 * (p_l + p_r),
        "p_mean_ref_pa": np.full(n, 4e5), "valve_left_v": 5.0 + np.sin(t), "valve_right_v": 5.0 - np.sin(t),
        "force_left_n": np.full(n, 400.0), "force_right_n": np.full(n, 380.0),
        "tau_u_hat_nm": 0.3 * np.sin(t),
        "nmpc_time_s": np.full(n, 4e-4),
    }  # fmt: skip


def save_args(path: Path) -> types.SimpleNamespace:
    """Parse arguments as :func:`rerun.script_add_args` makes them, asking for ``--save path``."""
    return types.SimpleNamespace(
        save=str(path), connect=False, serve=False, stdout=False, url=None, headless=True
    )


def read_rrd(path: Path) -> dict[str, dict]:
    """Per entity: static columns, and temporal columns concatenated and sorted by ``sim_time``."""
    out: dict[str, dict] = {}
    for chunk in RrdReader(path).stream():
        entry = out.setdefault(chunk.entity_path, {"static": {}, "temporal": {}, "timelines": set()})
        batch = chunk.to_record_batch()
        entry["timelines"].update(chunk.timeline_names)
        target = entry["static"] if chunk.is_static else entry["temporal"]
        for name in batch.schema.names:
            if name != "rerun.controls.RowId":
                target.setdefault(name, []).extend(batch.column(name).to_pylist())
    for entry in out.values():
        temporal = entry["temporal"]
        if "sim_time" in temporal:
            order = np.argsort([t.total_seconds() for t in temporal["sim_time"]], kind="stable")
            for name, values in temporal.items():
                temporal[name] = [values[i] for i in order]
    return out


def vectors(values: list) -> np.ndarray:
    """Rows of one-element vector batches (translations, quaternions) as an (n, k) array."""
    return np.array([v[0] for v in values], dtype=float)


def scalars(store: dict, entity: str) -> np.ndarray:
    return np.array([v[0] for v in store[f"/{entity}"]["temporal"]["Scalars:scalars"]])


def rotate_y(angle: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Points (n, 3) rotated about +y by angle (n,)."""
    s, c = np.sin(angle), np.cos(angle)
    x, y, z = point[..., 0], point[..., 1], point[..., 2]
    return np.stack([c * x + s * z, y, -s * x + c * z], axis=-1)


# -- geometry ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("side", [LEFT, RIGHT])
def test_drawn_muscles_have_the_length_of_eq_3(side: float) -> None:
    g = rl.AxisGeometry.from_params(PARAMS)
    m = PARAMS.mechanics
    phi = np.linspace(-0.5, 0.5, 21)
    drawn = np.linalg.norm(g.rocker_mount(phi, side) - g.frame_mount(side), axis=1)
    a, b = PARAMS.frame_mount_offset, m.rocker_mount_offset
    expected = [muscle_length(p, m.mount_height, a, b, side)[0] for p in phi]
    np.testing.assert_allclose(drawn, expected, rtol=0, atol=1e-12)


def test_geometry_of_the_twin_model_is_that_of_the_parameters() -> None:
    params = PARAMS.with_carriage_mass(43.0)
    from_model = rl.AxisGeometry.from_model(build_model(params))
    from_params = rl.AxisGeometry.from_params(params)
    for name in ("lever_length", "mount_height", "rocker_offset", "frame_offset"):
        assert getattr(from_model, name) == pytest.approx(getattr(from_params, name), abs=1e-12), name


def test_muscles_are_horizontal_at_rest() -> None:
    g = rl.AxisGeometry.from_params(PARAMS)
    for side in (LEFT, RIGHT):
        mount = g.rocker_mount(np.array([0.0]), side)[0]
        assert mount[2] == pytest.approx(g.frame_mount(side)[2])
        length = np.linalg.norm(g.frame_mount(side) - mount)
        assert length == pytest.approx(PARAMS.muscle.length * (1.0 - PARAMS.mechanics.rest_contraction))


@pytest.mark.parametrize("side_rgb", [rl.LEFT_RGB, rl.RIGHT_RGB])
def test_muscle_style_grows_and_brightens_with_pressure_in_its_side_colour(side_rgb) -> None:
    radii, colours = rl.muscle_style(np.array([1e5, 4e5, 7e5, 9e5, 0.5e5]), side_rgb)
    assert np.all(np.diff(radii[:3]) > 0)
    assert radii[3] == radii[2] and radii[4] == radii[0]  # clipped to 0..6 bar gauge
    assert colours.dtype == np.uint8 and colours.shape == (5, 4)
    brightness = colours[:3, :3].astype(int).sum(axis=1)
    assert np.all(np.diff(brightness) > 0)  # dark at 0 bar gauge, light at 6 bar
    np.testing.assert_array_equal(colours[1, :3], side_rgb)  # the plot traces' colour at 3 bar gauge
    assert int(np.argmax(colours[1, :3])) == int(np.argmax(side_rgb))  # green left, purple (blue-red) right


def test_default_camera_shows_the_left_muscle_on_the_left() -> None:
    """Project the muscles' frame mounts with the blueprint's camera: ``left`` must land left of ``right``."""
    eye, target = np.array(bp.CAMERA_POSITION), np.array(bp.CAMERA_TARGET)
    forward = (target - eye) / np.linalg.norm(target - eye)
    screen_right = np.cross(forward, [0.0, 0.0, 1.0])
    g = rl.AxisGeometry.from_params(PARAMS)
    left_x = float(np.dot(g.frame_mount(LEFT) - eye, screen_right))
    right_x = float(np.dot(g.frame_mount(-LEFT) - eye, screen_right))
    assert left_x < 0.0 < right_x
    # both guideways in sight: the camera is above the guideways and off the plane through them
    assert eye[2] > PARAMS.mechanics.lever_length and abs(eye[1]) > 1.0


def test_plot_ranges_are_readable() -> None:
    """Every ranged plot spans several 1-2-5 ticks with margin, whatever the amplitude of the signal."""
    for lo, hi, min_span, symmetric in (
        (-0.43, 0.41, 1.0, True),
        (-3.4, 2.9, 1.0, True),
        (3.95, 4.12, 0.4, False),
    ):
        low, high = bp.readable_range(lo, hi, min_span=min_span, symmetric=symmetric)
        assert low < lo and high > hi and high - low >= min_span
        step = 10.0 ** np.floor(np.log10((high - low) / 2.0))  # the viewer's grid: powers of ten
        ticks = np.arange(np.ceil(low / step), np.floor(high / step) + 1) * step
        assert len(ticks) >= 3 and ticks[0] > low and ticks[-1] < high  # outer ticks inside: labelled
        if symmetric:
            assert low == -high
    series = synthetic_series()
    ranges = rl.plot_ranges(series)
    assert set(ranges) == set(bp.RANGED_PLOTS)
    assert ranges[bp.NMPC_TIME][0] == 0.0 and ranges[bp.NMPC_TIME][1] > 2.0  # the 2 ms budget line is inside


def test_flatten_properties_names_nested_keys() -> None:
    tree = {
        "name": "x",
        "trajectory": {"waypoints_m": [0.33, -0.33], "dwell_s": 1.5},
        "events": [{"time_s": 5.0}],
    }
    flat = rl.flatten_properties({**tree, "seed": None})
    expected = {"name": "x", "trajectory.waypoints_m": [0.33, -0.33], "trajectory.dwell_s": 1.5}
    assert flat == {**expected, "events.0.time_s": 5.0}


# -- recording ---------------------------------------------------------------------------------------------


def test_saved_run_reads_back_with_every_entity_and_sample(tmp_path: Path) -> None:
    series = synthetic_series(600)
    path = tmp_path / "run.rrd"
    scenario = {"name": "nominal", "duration_s": 1.2, "trajectory": {"waypoints_m": [0.33, -0.33]}}
    with rl.open_recording(save_args(path), recording_id="test-run", name="nominal") as run:
        assert rl.log_run(run.rec, series, PARAMS, scenario_properties=scenario) == 600
    assert [p.name for p in tmp_path.iterdir()] == ["run.rrd"]
    store = read_rrd(path)

    for entity in (*bp.SERIES_ENTITIES, *bp.MOTION_ENTITIES):
        entry = store[f"/{entity}"]
        assert entry["timelines"] == {"sim_time"}, entity
        times = [t.total_seconds() for t in entry["temporal"]["sim_time"]]
        assert len(times) == 600, entity
        np.testing.assert_allclose(times, series["t_s"], atol=1e-9)

    model = build_model(PARAMS)
    geoms = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) for i in range(model.ngeom)]
    bodies = [
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.geom_bodyid[i]) for i in range(model.ngeom)
    ]
    for geom, body in zip(geoms, bodies, strict=True):
        entry = store[f"/{scene.BODY_ENTITIES[body]}/{geom}"]
        assert entry["static"] and not entry["temporal"], geom
        if body == "carriage":
            assert store[f"/{bp.CARRIAGE_REF}/{geom}"]["static"], geom
    for site in ("mount_frame_left", "mount_frame_right"):
        positions = store[f"/{bp.BASE}/{site}"]["static"]["Points3D:positions"]
        np.testing.assert_allclose(positions[0][0], model.site(site).pos, atol=1e-7)

    carriage = vectors(store[f"/{bp.CARRIAGE}"]["temporal"]["Transform3D:translation"])
    np.testing.assert_allclose(carriage[:, 0], series["z_m"], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(carriage[:, 2], LEVER, rtol=1e-6)
    ghost = vectors(store[f"/{bp.CARRIAGE_REF}"]["temporal"]["Transform3D:translation"])
    np.testing.assert_allclose(ghost[:, 0], series["z_ref_m"], rtol=1e-6, atol=1e-7)

    # The rocker's rotation about +y carries the head slider (on the rocker axis) onto the carriage.
    q = vectors(store[f"/{bp.ROCKER}"]["temporal"]["Transform3D:quaternion"])
    np.testing.assert_allclose(q[:, [0, 2]], 0.0, atol=1e-7)
    angle = 2.0 * np.arctan2(q[:, 1], q[:, 3])
    np.testing.assert_allclose(angle, series["phi_rad"], atol=1e-6)
    slider = vectors(store[f"/{bp.HEAD_SLIDER}"]["temporal"]["Transform3D:translation"])
    np.testing.assert_allclose(rotate_y(angle, slider), carriage, atol=1e-5)

    strips = store[f"/{bp.MUSCLE_LEFT}"]["temporal"]["LineStrips3D:strips"]
    ends = np.array([s[0][1] for s in strips])
    expected_ends = rl.AxisGeometry.from_params(PARAMS).rocker_mount(series["phi_rad"], LEFT)
    np.testing.assert_allclose(ends, expected_ends, atol=1e-6)
    radii = np.array([r[0] for r in store[f"/{bp.MUSCLE_RIGHT}"]["temporal"]["LineStrips3D:radii"]])
    np.testing.assert_allclose(radii, rl.muscle_style(series["p_right_pa"], rl.RIGHT_RGB)[0], rtol=1e-6)

    error = scalars(store, f"{bp.POSITION_ERROR}/error")
    np.testing.assert_allclose(error, 1e3 * (series["z_m"] - series["z_ref_m"]), atol=1e-9)
    np.testing.assert_allclose(scalars(store, f"{bp.PRESSURES}/left"), series["p_left_pa"] / BAR)
    np.testing.assert_allclose(scalars(store, f"{bp.NMPC_TIME}/step"), 1e3 * series["nmpc_time_s"])
    assert store[f"/{bp.POSITION}/z"]["static"]["SeriesLines:names"] == [["z"]]

    props = store["/__properties/scenario"]["static"]
    assert props["name"] == [["nominal"]] and props["trajectory.waypoints_m"] == [[0.33, -0.33]]
    plant = store["/__properties/plant"]["static"]
    assert plant["mechanics.carriage_mass [kg]"] == [[PARAMS.mechanics.carriage_mass]]
    assert ["nominal"] in store["/__properties"]["static"]["RecordingInfo:name"]

    reader = RrdReader(path)
    assert [r.recording_id for r in reader.recordings()] == ["test-run"]
    layouts = []
    for blueprint in reader.blueprints():
        origins = []
        for chunk in reader.stream(store=blueprint):
            batch = chunk.to_record_batch()
            if "ViewBlueprint:space_origin" in batch.schema.names:
                origins += [o[0] for o in batch.column("ViewBlueprint:space_origin").to_pylist()]
        layouts.append(sorted(origins))
    views = (bp.AXIS, bp.POSITION, bp.POSITION_ERROR, bp.MEAN_PRESSURE, bp.PRESSURES, bp.VALVES, bp.TAU_U)
    views = (*views, bp.NMPC_TIME, bp.ROCKER_ANGLE, bp.FORCES, bp.MASS)
    # One layout, fitted to the whole run: it leaves the events log out, since the run had no events.
    assert layouts == [sorted(views)], layouts
    np.testing.assert_allclose(scalars(store, f"{bp.FORCES}/left"), series["force_left_n"])
    np.testing.assert_allclose(scalars(store, f"{bp.ROCKER_ANGLE}/phi"), np.degrees(series["phi_rad"]))
    np.testing.assert_allclose(
        scalars(store, f"{bp.NMPC_TIME}/budget"), 1e3 * PARAMS.simulation.control_period
    )


def test_open_loop_twin_run_matches_the_twin_bodies(tmp_path: Path) -> None:
    """The recorded frames, composed as the viewer does, put carriage and rocker where MuJoCo has them."""
    from pam_axis.twin.plant import Twin

    twin = Twin(PARAMS, seed=0)
    probe = mujoco.MjData(
        twin.model
    )  # body poses at the state reached (after mj_step, data.xpos lags a step)
    rows, carriage_xpos, slider_xpos, rocker_xquat = [], [], [], []
    with twin:
        p_l, p_r = twin.equilibrium_pressures(-0.1, 4e5)
        twin.reset(z=-0.1, p_left=p_l, p_right=p_r)
        for _ in range(150):  # 0.3 s with the left valve open a little, the right one venting a little
            voltages = (5.8, 4.2)
            twin.step(voltages)
            st = twin.state()
            rows.append({
                "t_s": st.t, "z_m": st.z, "z_ref_m": -0.1, "phi_rad": st.phi, "p_left_pa": st.p_left,
                "p_right_pa": st.p_right, "p_mean_pa": 0.5 * (st.p_left + st.p_right), "p_mean_ref_pa": 4e5,
                "valve_left_v": voltages[0], "valve_right_v": voltages[1], "tau_u_hat_nm": 0.0,
                "nmpc_time_s": 0.0, "force_left_n": st.force_left, "force_right_n": st.force_right,
            })  # fmt: skip
            probe.qpos[:] = twin.data.qpos
            mujoco.mj_kinematics(twin.model, probe)
            carriage_xpos.append(probe.body("carriage").xpos.copy())
            slider_xpos.append(probe.body("head_slider").xpos.copy())
            rocker_xquat.append(probe.body("rocker").xquat.copy())
        model = twin.model
        series = {c: np.array([r[c] for r in rows]) for c in rl.LOGGED_COLUMNS}
        path = tmp_path / "twin.rrd"
        with rl.open_recording(save_args(path), recording_id="test-twin") as run:
            rl.log_run(run.rec, series, PARAMS, {"name": "open_loop"}, model=model)
    assert np.ptp(series["z_m"]) > 0.01  # the carriage did move

    store = read_rrd(path)
    carriage = vectors(store[f"/{bp.CARRIAGE}"]["temporal"]["Transform3D:translation"])
    assert len(carriage) == 150
    np.testing.assert_allclose(carriage, np.array(carriage_xpos), atol=2e-7)  # float32
    q = vectors(store[f"/{bp.ROCKER}"]["temporal"]["Transform3D:quaternion"])
    np.testing.assert_allclose(q[:, [3, 0, 1, 2]], np.array(rocker_xquat), atol=1e-6)  # xyzw vs MuJoCo's wxyz
    slider = vectors(store[f"/{bp.HEAD_SLIDER}"]["temporal"]["Transform3D:translation"])
    angle = 2.0 * np.arctan2(q[:, 1], q[:, 3])
    np.testing.assert_allclose(rotate_y(angle, slider), np.array(slider_xpos), atol=2e-5)  # chain error: um
    strips = store[f"/{bp.MUSCLE_LEFT}"]["temporal"]["LineStrips3D:strips"]
    twin_sites = rotate_y(series["phi_rad"], np.tile(model.site("mount_rocker_left").pos, (150, 1)))
    np.testing.assert_allclose(np.array([s[0][1] for s in strips]), twin_sites, atol=1e-6)


def test_scenario_events_are_logged_on_the_timeline(tmp_path: Path) -> None:
    path = tmp_path / "events.rrd"
    events = [(0.2, "start carriage_mass = 43 kg"), (0.5, "start supply_pressure = 5 bar")]
    with rl.open_recording(save_args(path)) as run:
        rl.log_run(run.rec, synthetic_series(300), PARAMS, {"name": "payload_step"}, events=events)
    entry = read_rrd(path)[f"/{bp.EVENTS}"]["temporal"]
    # the timeline stores integer nanoseconds: the times come back to within that resolution
    assert [t.total_seconds() for t in entry["sim_time"]] == pytest.approx([0.2, 0.5], abs=1e-9)
    assert entry["TextLog:text"] == [[text] for _, text in events]


def test_live_logger_in_chunks_sends_the_same_samples(tmp_path: Path) -> None:
    series = synthetic_series(237)
    path = tmp_path / "live.rrd"
    with rl.open_recording(save_args(path), recording_id="test-live") as run:
        live = rl.LiveLogger(run.rec, PARAMS, {"name": "live"}, chunk_samples=50)
        for i in range(100):
            live.append({c: series[c][i] for c in SERIES_COLUMNS})
        assert live.sent == 100
        live.send_new(series, 180)  # a growing series, rows 100..179
        for i in range(180, 237):
            live.append({c: series[c][i] for c in SERIES_COLUMNS})
        live.close()
        assert live.sent == 237
    store = read_rrd(path)
    carriage = vectors(store[f"/{bp.CARRIAGE}"]["temporal"]["Transform3D:translation"])
    np.testing.assert_allclose(carriage[:, 0], series["z_m"], rtol=1e-6, atol=1e-7)
    for entity in bp.SERIES_ENTITIES:
        assert len(store[f"/{entity}"]["temporal"]["sim_time"]) == 237


def test_no_sink_asked_means_no_recording() -> None:
    args = types.SimpleNamespace(save=None, connect=False, serve=False, stdout=False, url=None, headless=True)
    assert rl.open_recording(args) is None


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("run.txt", "must end in .rrd"),
        ("adir.rrd", "is a directory"),
        ("afile/run.rrd", "afile is a file, not a directory"),
    ],
)
def test_bad_save_path_is_a_clear_error(tmp_path: Path, name: str, message: str) -> None:
    (tmp_path / "adir.rrd").mkdir()
    (tmp_path / "afile").write_text("")
    with pytest.raises(ValueError, match=message):
        rl.open_recording(save_args(tmp_path / name))
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["adir.rrd", "afile"]


def test_save_inside_the_run_directory_is_refused(tmp_path: Path) -> None:
    args = save_args(tmp_path / "runs" / "nominal" / "run.rrd")
    args.out = str(tmp_path / "runs" / "nominal")
    with pytest.raises(ValueError, match="must lie outside --out"):
        rl.open_recording(args)
    assert not any(tmp_path.iterdir())


def test_failed_run_leaves_no_file_nor_the_directories_made_for_it(tmp_path: Path) -> None:
    path = tmp_path / "runs" / "new" / "run.rrd"
    with pytest.raises(RuntimeError, match="diverged"):
        with rl.open_recording(save_args(path)) as run:
            assert path.parent.is_dir()
            rl.log_run(run.rec, synthetic_series(10), PARAMS)
            raise RuntimeError("diverged at t = 0.02 s")
    assert not any(tmp_path.iterdir())
    with rl.open_recording(save_args(path)) as run:
        rl.log_run(run.rec, synthetic_series(10), PARAMS)
    assert run.save_path == path and [p.name for p in path.parent.iterdir()] == ["run.rrd"]


def test_series_without_contract_columns_is_rejected(tmp_path: Path) -> None:
    series = synthetic_series(5)
    del series["phi_rad"]
    with rl.open_recording(save_args(tmp_path / "x.rrd")) as run, pytest.raises(ValueError, match="phi_rad"):
        rl.log_series(run.rec, series, PARAMS)


def test_synthetic_series_is_kinematically_consistent() -> None:
    s = synthetic_series(50)
    np.testing.assert_allclose(s["z_m"], [carriage_position(p, LEVER) for p in s["phi_rad"]])


def test_cli_run_saves_a_recording_that_matches_its_timeseries(tmp_path: Path) -> None:
    """``pam-axis run nominal --save``: the .rrd holds every closed-loop sample of ``timeseries.csv``."""
    from pam_axis.scenarios.cli.main import main
    from pam_axis.scenarios.outputs.results import read_timeseries_csv

    out, path = tmp_path / "out", tmp_path / "run.rrd"
    code = main(["run", "nominal", "--duration-s", "0.4", "--out", str(out), "--save", str(path)])
    assert code == 0
    series = read_timeseries_csv(out / "timeseries.csv")
    n = len(series["t_s"])
    assert n == 200
    store = read_rrd(path)
    for entity in (*bp.SERIES_ENTITIES, *bp.MOTION_ENTITIES):
        assert len(store[f"/{entity}"]["temporal"]["sim_time"]) == n, entity
    carriage = vectors(store[f"/{bp.CARRIAGE}"]["temporal"]["Transform3D:translation"])
    np.testing.assert_allclose(carriage[:, 0], series["z_m"], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(scalars(store, f"{bp.NMPC_TIME}/step"), 1e3 * series["nmpc_time_s"], rtol=1e-6)
    props = store["/__properties/scenario"]["static"]
    assert props["name"] == [["nominal"]] and props["duration_s"] == [[0.4]]
    assert ["nominal"] in store["/__properties"]["static"]["RecordingInfo:name"]


def test_mass_estimate_is_logged_when_the_series_has_it(tmp_path: Path) -> None:
    series = synthetic_series(300)
    series["carriage_mass_hat_kg"] = np.linspace(18.0, 43.0, 300)
    path = tmp_path / "run.rrd"
    with rl.open_recording(save_args(path), recording_id="test-mass", name="nominal") as run:
        assert rl.log_run(run.rec, series, PARAMS) == 300
    store = read_rrd(path)
    (entity,) = bp.OPTIONAL_SERIES_ENTITIES
    np.testing.assert_allclose(scalars(store, entity), series["carriage_mass_hat_kg"])


def test_segments_array_is_rerun_s_own_conversion_of_the_strips() -> None:
    """The vectorised strips array equals Rerun's conversion of the same (n, 2, 3) array; bad shapes fail."""
    import rerun as rr

    rng = np.random.default_rng(3)
    segments = rng.normal(size=(257, 2, 3))
    ours = rl.segments_array(segments)
    theirs = rr.components.LineStrip3DBatch(segments).as_arrow_array()
    assert ours.type == theirs.type
    assert ours.equals(theirs)
    assert len(rl.segments_array(np.empty((0, 2, 3)))) == 0
    with pytest.raises(ValueError, match=r"\(n, 2, 3\)"):
        rl.segments_array(np.zeros((4, 3, 3)))
