"""Reference trajectories: time-optimality, limits, synchronisation, exact derivatives, phi, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
import ruckig

from pam_axis.control.trajectory import (
    DEFAULT_PRESSURE_RATE_LIMITS,
    FIELDS,
    Reference,
    RefPoint,
    rocker_angle_derivatives,
)

BAR = 1e5
PAPER = dict(max_velocity=0.8, max_acceleration=3.0, max_jerk=30.0)


def paper_reference(**kw) -> Reference:
    args = dict(start_m=-0.33, waypoints_m=[0.33, -0.33, 0.33], dwell_s=1.5, **PAPER)
    args.update(kw)
    return Reference.plan(**args)


def pressure_reference() -> Reference:
    """Plan moves of both degrees of freedom where either one sets the duration."""
    return Reference.plan(
        start_m=-0.33,
        waypoints_m=[0.33, 0.30, 0.30, -0.1],
        mean_pressure=4 * BAR,
        mean_pressure_waypoints=[4.5 * BAR, 6.5 * BAR, 2.0 * BAR, 2.0 * BAR],
        dwell_s=0.7,
        lead_in_s=0.3,
        **PAPER,
    )


def central_difference(ref: Reference, t: np.ndarray, name: str, h: float) -> np.ndarray:
    return (ref.sample(t + h)[name] - ref.sample(t - h)[name]) / (2 * h)


def inside_phases(ref: Reference, t: np.ndarray, h: float) -> np.ndarray:
    """Pick times whose stencil t +- h stays between two breakpoints (inside one phase of both outputs)."""
    gap = np.min(np.abs(t[:, None] - ref.breakpoints[None, :]), axis=1)
    return t[gap > h]


# ------------------------------------------------------------------------------------------ time-optimality
def test_paper_stroke_reaches_peak_velocity_in_about_1_2_s():
    ref = Reference.plan(start_m=-0.33, waypoints_m=[0.33], dwell_s=0.0, **PAPER)
    (seg,) = ref.segments
    move = seg.t_end - seg.t_start
    # time-optimal rest-to-rest with all three limits reached: T = d / v + v / a + a / j
    assert move == pytest.approx(0.66 / 0.8 + 0.8 / 3.0 + 3.0 / 30.0, abs=1e-9)
    assert 1.15 < move < 1.25
    s = ref.sample(np.linspace(0.0, ref.duration, 20001))
    assert np.max(s["z_dot"]) == pytest.approx(0.8, abs=1e-12)
    assert np.max(s["z_ddot"]) == pytest.approx(3.0, abs=1e-12)
    assert np.min(s["z_ddot"]) == pytest.approx(-3.0, abs=1e-12)
    assert np.max(np.abs(s["z_dddot"])) == pytest.approx(30.0, abs=1e-12)


def test_short_move_duration_is_time_optimal_without_cruise():
    # d = 0.02 m cannot reach 3 m/s^2 with 30 m/s^3 and 0.8 m/s: jerk-only profile, T = 4 (d / (2 j))^(1/3)
    ref = Reference.plan(start_m=0.0, waypoints_m=[0.02], dwell_s=0.0, **PAPER)
    (seg,) = ref.segments
    assert seg.t_end - seg.t_start == pytest.approx(4 * (0.02 / (2 * 30.0)) ** (1 / 3), rel=1e-9)


def test_pressure_move_duration_uses_pressure_limits():
    ref = Reference.plan(
        start_m=0.1,
        waypoints_m=[0.1],
        mean_pressure=3 * BAR,
        mean_pressure_waypoints=[5 * BAR],
        dwell_s=0.0,
        **PAPER,
    )
    v, a, j = DEFAULT_PRESSURE_RATE_LIMITS
    (seg,) = ref.segments
    assert seg.t_end - seg.t_start == pytest.approx(2 * BAR / v + v / a + a / j, rel=1e-9)
    s = ref.sample(np.linspace(0.0, ref.duration, 20001))
    assert np.max(s["p_mean_dot"]) == pytest.approx(v, rel=1e-9)
    assert np.all(s["z"] == 0.1)  # exact: see test_reaches_each_waypoint_at_rest_and_dwells


# ------------------------------------------------------------------------------------ waypoints and limits
@pytest.mark.parametrize("make", [paper_reference, pressure_reference])
def test_reaches_each_waypoint_at_rest_and_dwells(make):
    ref = make()
    # exact at rest: a rest piece stores the end point with zero rates, and p0 + dt * 0.0 is p0
    for k, seg in enumerate(ref.segments):
        end = ref.at(seg.t_end)
        assert end.z == seg.z_end and end.p_mean == seg.p_end
        assert end.z_dot == end.z_ddot == end.z_dddot == end.p_mean_dot == 0.0
        assert end.phi == pytest.approx(math.atan(seg.z_end / 0.75), abs=1e-15)
        dwell_end = ref.segments[k + 1].t_start if k + 1 < len(ref.segments) else ref.duration
        assert dwell_end - seg.t_end == pytest.approx(0.7 if make is pressure_reference else 1.5, abs=1e-12)
        # the jerk is right-continuous: the next move's first phase owns its start time
        held = ref.sample(np.linspace(seg.t_end, dwell_end, 101, endpoint=False))
        for name in FIELDS:
            if name == "phi":  # atan(z / l): numpy's arctan and math.atan may differ in the last bit
                np.testing.assert_allclose(held[name], end.phi, rtol=4 * np.finfo(float).eps, atol=0.0)
            else:
                assert np.all(held[name] == getattr(end, name)), name


@pytest.mark.parametrize("make", [paper_reference, pressure_reference])
def test_holds_end_points_at_rest_outside_the_plan(make):
    ref = make()
    first, last = ref.segments[0], ref.segments[-1]
    before, after = ref.at(-1.0), ref.at(ref.duration + 5.0)
    assert (before.z, before.p_mean) == (first.z_start, first.p_start)
    assert (after.z, after.p_mean) == (last.z_end, last.p_end)
    for name in ("z_dot", "z_ddot", "z_dddot", "p_mean_dot", "phi_dot", "phi_ddot", "phi_dddot"):
        assert getattr(before, name) == 0.0 and getattr(after, name) == 0.0


@pytest.mark.parametrize("make", [paper_reference, pressure_reference])
def test_respects_velocity_acceleration_and_jerk_limits(make):
    ref = make()
    t = np.linspace(-0.1, ref.duration + 0.1, 200001)
    s = ref.sample(t)
    tol = 1 + 1e-9
    assert np.max(np.abs(s["z_dot"])) <= 0.8 * tol
    assert np.max(np.abs(s["z_ddot"])) <= 3.0 * tol
    assert np.max(np.abs(s["z_dddot"])) <= 30.0 * tol
    assert np.all(np.abs(s["z"]) <= 0.33 + 1e-12)
    v, a, j = DEFAULT_PRESSURE_RATE_LIMITS
    assert np.max(np.abs(s["p_mean_dot"])) <= v * tol
    h = 1e-5
    inner = inside_phases(ref, t[::20], 2 * h)
    p_ddot = central_difference(ref, inner, "p_mean_dot", h)
    assert np.max(np.abs(p_ddot)) <= a * (1 + 1e-6)
    p_dddot = (
        ref.sample(inner + h)["p_mean_dot"]
        - 2 * ref.sample(inner)["p_mean_dot"]
        + ref.sample(inner - h)["p_mean_dot"]
    ) / h**2
    assert np.max(np.abs(p_dddot)) <= j * (1 + 1e-3)


def test_moves_are_monotonic_between_waypoints():
    ref = pressure_reference()
    for seg in ref.segments:
        s = ref.sample(np.linspace(seg.t_start, seg.t_end, 5001))
        for key, a, b in (("z", seg.z_start, seg.z_end), ("p_mean", seg.p_start, seg.p_end)):
            steps = np.diff(s[key]) * np.sign(b - a)
            assert np.all(steps >= -1e-12 * max(1.0, abs(b))), key


def test_both_degrees_of_freedom_start_and_end_together():
    ref = pressure_reference()
    eps = 1e-4
    for seg in ref.segments:
        moving = [("z", "z_dot", seg.z_start, seg.z_end), ("p_mean", "p_mean_dot", seg.p_start, seg.p_end)]
        for key, rate, a, b in moving:
            if a == b:
                continue
            inner = ref.sample(np.array([seg.t_start + eps, seg.t_end - eps]))
            outer = ref.sample(np.array([seg.t_start - eps, seg.t_end + eps]))
            assert np.all(inner[rate] != 0.0), (key, seg)  # still moving just inside the segment
            assert np.all(outer[rate] == 0.0), (key, seg)  # at rest just outside
            assert inner[key][1] != b and outer[key][1] == b  # reaches the target exactly at t_end
            near = ref.sample(np.array([seg.t_end - 1e-7]))
            assert 0.0 < abs(near[rate][0]) < 1e-6 * abs(b - a), (key, seg)  # arrives continuously at rest
    # a move where the pressure sets the duration still stretches the carriage move to the same end
    seg = ref.segments[1]  # 0.33 -> 0.30 m (0.32 s alone) with 4.5 -> 6.5 bar (1.2 s)
    assert seg.t_end - seg.t_start == pytest.approx(2 * BAR / 2e5 + 0.1 + 0.1, rel=1e-9)


@pytest.mark.parametrize("make", [paper_reference, pressure_reference, lambda: sine_reference()])
def test_position_velocity_acceleration_are_continuous_at_every_breakpoint(make):
    ref = make()
    assert ref.breakpoints.size >= 2
    lo, hi = ref.sample(ref.breakpoints - 1e-9), ref.sample(ref.breakpoints + 1e-9)
    for name, scale in (
        ("z", 1.0),
        ("z_dot", 1.0),
        ("z_ddot", 3.0),
        ("p_mean", 4e5),
        ("p_mean_dot", 2e5),
        ("phi", 1.0),
        ("phi_dot", 1.0),
        ("phi_ddot", 5.0),
    ):
        np.testing.assert_allclose(hi[name], lo[name], rtol=0, atol=1e-7 * scale, err_msg=name)


def test_zero_length_move_only_dwells():
    ref = Reference.plan(start_m=0.2, waypoints_m=[0.2], dwell_s=0.8, **PAPER)
    assert ref.duration == pytest.approx(0.8)
    s = ref.sample(np.linspace(-1, 2, 301))
    assert np.all(s["z"] == 0.2) and np.all(s["z_dot"] == 0.0) and np.all(s["z_dddot"] == 0.0)


def test_lead_in_rest_delays_the_first_move():
    ref = paper_reference(lead_in_s=0.4)
    assert ref.segments[0].t_start == pytest.approx(0.4)
    s = ref.sample(np.linspace(0.0, 0.4, 50, endpoint=False))
    assert np.all(s["z"] == -0.33) and np.all(s["z_dddot"] == 0.0)
    assert ref.duration == pytest.approx(paper_reference().duration + 0.4)


# ----------------------------------------------------------------------------------- derivatives and phi
def test_matches_ruckig_own_evaluation_of_the_move():
    ref = pressure_reference()
    rng = np.random.default_rng(7)
    for seg in ref.segments:
        inp = ruckig.InputParameter(2)
        inp.current_position = [seg.z_start, seg.p_start / BAR]
        inp.target_position = [seg.z_end, seg.p_end / BAR]
        inp.max_velocity = [0.8, DEFAULT_PRESSURE_RATE_LIMITS[0] / BAR]
        inp.max_acceleration = [3.0, DEFAULT_PRESSURE_RATE_LIMITS[1] / BAR]
        inp.max_jerk = [30.0, DEFAULT_PRESSURE_RATE_LIMITS[2] / BAR]
        traj = ruckig.Trajectory(2)
        ruckig.Ruckig(2).calculate(inp, traj)
        assert seg.t_end - seg.t_start == pytest.approx(traj.duration, abs=1e-12)
        for tau in rng.uniform(0.0, traj.duration, 50):
            pos, vel, acc = traj.at_time(float(tau))
            point = ref.at(seg.t_start + tau)
            assert (point.z, point.z_dot, point.z_ddot) == pytest.approx((pos[0], vel[0], acc[0]), abs=1e-9)
            assert (point.p_mean, point.p_mean_dot) == pytest.approx((pos[1] * BAR, vel[1] * BAR), abs=1e-4)


def test_sample_accepts_scalars_and_lists():
    ref = paper_reference()
    s = ref.sample(0.5)
    assert s["z"].shape == () and float(s["z"]) == ref.at(0.5).z
    assert ref.sample([0.1, 0.2])["z_dot"].shape == (2,)


def test_jerk_is_exactly_piecewise_constant_from_the_profile():
    ref = Reference.plan(start_m=-0.33, waypoints_m=[0.33], dwell_s=0.5, **PAPER)
    j = ref.sample(np.arange(-0.1, ref.duration + 0.1, 0.0005))["z_dddot"]
    assert np.all(np.isin(j, [-30.0, 0.0, 30.0]))
    # the seven phases of the stroke, in order: +j, 0, -j, 0 (cruise), -j, 0, +j
    signs = np.sign(j[j != 0.0])
    changes = signs[np.flatnonzero(np.diff(signs)) + 1]
    assert signs[0] == 1 and list(changes) == [-1, 1]


@pytest.mark.parametrize("make", [paper_reference, pressure_reference])
def test_derivatives_match_finite_differences_inside_phases(make):
    ref = make()
    h = 1e-5
    t = inside_phases(ref, np.linspace(0.0, ref.duration, 4001), 2 * h)
    assert t.size > 2000
    s = ref.sample(t)
    pairs = [
        ("z", "z_dot"),
        ("z_dot", "z_ddot"),
        ("z_ddot", "z_dddot"),
        ("p_mean", "p_mean_dot"),
        ("phi", "phi_dot"),
        ("phi_dot", "phi_ddot"),
        ("phi_ddot", "phi_dddot"),
    ]
    for name, rate in pairs:
        fd = central_difference(ref, t, name, h)
        scale = max(1.0, float(np.max(np.abs(s[rate]))))
        np.testing.assert_allclose(fd, s[rate], rtol=0, atol=1e-6 * scale, err_msg=f"d/dt {name} vs {rate}")
    # second difference of phi itself, independent of the analytic rate
    phi2 = (ref.sample(t + h)["phi"] - 2 * s["phi"] + ref.sample(t - h)["phi"]) / h**2
    np.testing.assert_allclose(phi2, s["phi_ddot"], rtol=0, atol=1e-4 * np.max(np.abs(s["phi_ddot"])))


def test_phi_mapping_is_atan_of_z_over_l():
    ref = paper_reference(lever_length=0.6)
    s = ref.sample(np.linspace(0.0, ref.duration, 1001))
    np.testing.assert_allclose(s["phi"], np.arctan(s["z"] / 0.6), rtol=0, atol=1e-15)
    assert ref.at(ref.segments[0].t_end).phi == pytest.approx(math.atan(0.33 / 0.6), abs=1e-15)


def test_chain_rule_is_exact_for_z_equal_l_tan_theta():
    # z = l tan(theta(t)) with a cubic theta: phi = theta, so phi's derivatives are theta's
    rng = np.random.default_rng(3)
    lev = 0.75
    c = rng.uniform(-0.5, 0.5, size=4)
    t = np.linspace(-0.5, 0.5, 101)
    th = c[0] + c[1] * t + c[2] * t**2 + c[3] * t**3
    th1 = c[1] + 2 * c[2] * t + 3 * c[3] * t**2
    th2 = 2 * c[2] + 6 * c[3] * t
    th3 = np.full_like(t, 6 * c[3])
    tn, s2 = np.tan(th), 1 / np.cos(th) ** 2
    z = lev * tn
    z1 = lev * s2 * th1
    z2 = lev * (2 * s2 * tn * th1**2 + s2 * th2)
    z3 = lev * ((4 * s2 * tn**2 + 2 * s2**2) * th1**3 + 6 * s2 * tn * th1 * th2 + s2 * th3)
    for got, want in zip(rocker_angle_derivatives(z, z1, z2, z3, lev), (th, th1, th2, th3), strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_at_agrees_with_sample_and_returns_a_frozen_refpoint():
    ref = pressure_reference()
    t = np.linspace(-0.2, ref.duration + 0.2, 777)
    s = ref.sample(t)
    for i in range(0, t.size, 37):
        point = ref.at(float(t[i]))
        for name in FIELDS:
            assert getattr(point, name) == pytest.approx(s[name][i], rel=1e-13, abs=1e-12), name
    point = ref.at(0.5)
    assert isinstance(point, RefPoint)
    with pytest.raises(AttributeError):
        point.z = 1.0  # type: ignore[misc]
    assert set(s) == set(FIELDS) and all(v.shape == t.shape for v in s.values())


# ------------------------------------------------------------------------------------------------- sine
def sine_reference(**kw) -> Reference:
    args = dict(center_m=0.05, amplitude_m=0.25, period_s=2.0, cycles=3, lead_in_s=0.2, dwell_s=1.0)
    args.update(kw)
    return Reference.sine(**args)


def test_sine_starts_and_ends_at_rest_and_is_smooth():
    ref = sine_reference()
    (seg,) = ref.segments
    assert (seg.t_start, seg.t_end, ref.duration) == pytest.approx((0.2, 6.2, 7.2))
    for t in (seg.t_start, seg.t_end, -1.0, ref.duration + 1.0):
        p = ref.at(t)
        assert p.z == pytest.approx(0.05, abs=1e-15)
        for name in ("z_dot", "z_ddot", "z_dddot", "phi_dot", "phi_ddot", "phi_dddot"):
            assert getattr(p, name) == pytest.approx(0.0, abs=1e-12), (t, name)
    # continuity of every derivative across the window's edges and ramp ends
    for t in (seg.t_start, seg.t_start + 2.0, seg.t_end - 2.0, seg.t_end):
        lo, hi = ref.sample(np.array([t - 1e-9])), ref.sample(np.array([t + 1e-9]))
        for name in ("z", "z_dot", "z_ddot", "z_dddot"):
            assert hi[name][0] == pytest.approx(lo[name][0], abs=1e-6), (t, name)


def test_sine_amplitude_and_peak_velocity():
    ref = sine_reference()
    s = ref.sample(np.linspace(0.0, ref.duration, 40001))
    assert np.max(s["z"]) == pytest.approx(0.30, abs=1e-7)  # full amplitude in the middle cycle
    assert np.min(s["z"]) == pytest.approx(-0.20, abs=1e-7)
    assert ref.at(0.2 + 3.5).z == pytest.approx(-0.20, abs=1e-15)  # the trough of the middle cycle
    peak = 0.25 * 2 * math.pi / 2.0
    middle = ref.sample(np.linspace(2.2, 4.2, 4001))
    assert np.max(np.abs(middle["z_dot"])) == pytest.approx(peak, rel=1e-6)
    assert np.all(s["p_mean"] == 4 * BAR) and np.all(s["p_mean_dot"] == 0.0)


def test_sine_derivatives_match_finite_differences():
    ref = sine_reference()
    h = 1e-5
    t = np.linspace(0.0, ref.duration, 3001)
    s = ref.sample(t)
    for name, rate in [
        ("z", "z_dot"),
        ("z_dot", "z_ddot"),
        ("z_ddot", "z_dddot"),
        ("phi", "phi_dot"),
        ("phi_dot", "phi_ddot"),
        ("phi_ddot", "phi_dddot"),
    ]:
        fd = central_difference(ref, t, name, h)
        scale = max(1.0, float(np.max(np.abs(s[rate]))))
        np.testing.assert_allclose(fd, s[rate], rtol=0, atol=1e-6 * scale, err_msg=f"d/dt {name} vs {rate}")


def test_sine_checks_optional_limits():
    ref = sine_reference(max_velocity=0.8, max_acceleration=3.0, max_jerk=30.0)
    assert ref.duration > 0
    with pytest.raises(ValueError, match="max_velocity"):
        sine_reference(max_velocity=0.5)
    with pytest.raises(ValueError, match="max_acceleration"):
        sine_reference(period_s=1.0, max_acceleration=3.0)


# ------------------------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("change", "match"),
    [
        (dict(start_m=0.4), r"start_m = 0\.4 m is outside the workspace: must be in \[-0\.33, 0\.33\] m"),
        (dict(waypoints_m=[0.3, -0.34]), r"waypoints_m\[1\] = -0\.34 m is outside the workspace"),
        (dict(waypoints_m=[]), "waypoints_m must be a non-empty sequence"),
        (dict(waypoints_m=0.3), "waypoints_m must be a non-empty sequence"),
        (
            dict(waypoints_m=[0.1, float("nan")]),
            r"waypoints_m\[1\] must be finite and in \[-0\.33, 0\.33\] m, got nan",
        ),
        (dict(dwell_s=-0.1), r"dwell_s = -0\.1 s is out of range: must be >= 0"),
        (dict(lead_in_s=-1.0), "lead_in_s"),
        (dict(max_velocity=0.0), r"max_velocity = 0\.0 m/s is out of range: must be > 0 m/s"),
        (dict(max_velocity=-1.0), "max_velocity"),
        (dict(max_acceleration=float("inf")), r"max_acceleration must be finite and > 0 m/s\^2, got inf"),
        (dict(max_jerk=float("nan")), "max_jerk must be finite"),
        (dict(max_jerk="30"), r"max_jerk must be a number > 0 m/s\^3, got '30'"),
        (
            dict(mean_pressure=0.5e5),
            r"mean_pressure = 50000\.0 Pa is out of range: "
            r"must be in \[100000, 700000\] Pa \(1\.\.7 bar absolute\)",
        ),
        (dict(mean_pressure=8e5), "mean_pressure"),
        (dict(mean_pressure_waypoints=[4e5, 7.5e5, 4e5]), r"mean_pressure_waypoints\[1\] = 750000\.0 Pa"),
        (dict(mean_pressure_waypoints=[4e5]), "needs one per waypoint"),
        (dict(pressure_rate_limits=(2e5, -1.0, 2e7)), r"pressure_rate_limits\[1\] = -1\.0 Pa/s\^2"),
        (dict(pressure_rate_limits=(2e5, 2e6)), "pressure_rate_limits must be"),
        (dict(lever_length=0.0), "lever_length"),
        (dict(workspace=-0.33), "workspace"),
        (dict(workspace=0.2), r"start_m = -0\.33 m is outside the workspace: must be in \[-0\.2, 0\.2\] m"),
    ],
)
def test_plan_rejects_bad_input(change, match):
    with pytest.raises(ValueError, match=match):
        paper_reference(**change)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (dict(center_m=0.2, amplitude_m=0.2), r"\|center_m\| \+ amplitude_m must be <= 0\.33"),
        (dict(center_m=0.5), "center_m = 0.5 m is outside the workspace"),
        (dict(amplitude_m=0.0), "amplitude_m"),
        (dict(period_s=0.0), "period_s"),
        (dict(cycles=-1), "cycles"),
        (dict(cycles=1, ramp_cycles=1), r"ramp_cycles = 1\.0 must be <= cycles / 2"),
        (dict(dwell_s=-1.0), "dwell_s"),
        (dict(mean_pressure=9e5), "mean_pressure"),
    ],
)
def test_sine_rejects_bad_input(change, match):
    with pytest.raises(ValueError, match=match):
        sine_reference(**change)


def test_sample_rejects_non_finite_times():
    with pytest.raises(ValueError, match="finite"):
        paper_reference().sample([0.0, float("nan")])
    with pytest.raises(ValueError, match="finite"):
        paper_reference().at(float("inf"))
