"""The planner plans every feasible rest-to-rest move, also those whose limits meet at a profile boundary."""

from __future__ import annotations

import numpy as np
import pytest
import ruckig

from pam_axis.control.trajectory import LIMIT_NUDGES, PlanningError, Reference, _plan_move
from pam_axis.scenarios.cli.main import main
from pam_axis.twin.params import BAR


def _boundary_move(rng: np.random.Generator, scale: float = 1.0) -> tuple[float, float, float, float]:
    """(distance, v, a, j) with v = a^2 / j and d = 2 a^3 / j^2: no constant-acceleration, no cruise phase."""
    a = rng.uniform(0.5, 8.0) * scale
    j = rng.uniform(5.0, 100.0) * a
    return 2.0 * a**3 / j**2, a * a / j, a, j


def _plain_ruckig_fails(d: float, v: float, a: float, j: float) -> bool:
    inp = ruckig.InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [d]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
    try:
        result = ruckig.Ruckig(1).calculate(inp, ruckig.Trajectory(1))
    except Exception:
        return True
    return result not in (ruckig.Result.Working, ruckig.Result.Finished)


def test_boundary_moves_exist_that_plain_ruckig_refuses():
    """The defect is real: without the nudges a good share of boundary-hitting moves fails."""
    rng = np.random.default_rng(7)
    fails = sum(_plain_ruckig_fails(*_boundary_move(rng)) for _ in range(2000))
    assert fails > 50  # measured: 267 of 2000 (13 %)


@pytest.mark.parametrize("dof", [0, 1])
def test_every_boundary_hitting_move_is_planned_within_its_limits(dof):
    """Random boundary-hitting moves on either degree of freedom (z or p_M): all planned, limits held."""
    rng = np.random.default_rng(100 + dof)
    otg = ruckig.Ruckig(2)
    for _ in range(1500):
        d, v, a, j = _boundary_move(rng)
        other = (0.3, 3.0, 30.0)  # a quiet second degree of freedom
        limits = [(v, a, j), other] if dof == 0 else [other, (v, a, j)]
        target = [d, 0.05] if dof == 0 else [0.05, d]
        traj = _plan_move(
            otg, (0.0, 0.0), target, *([lim[k] for lim in limits] for k in range(3)), move="test"
        )
        for k, (vmax, amax, _jmax) in enumerate(limits):
            ts = np.linspace(0.0, traj.duration, 50)
            samples = (
                np.array([traj.at_time(t)[1][k] for t in ts]),
                np.array([traj.at_time(t)[2][k] for t in ts]),
            )
            assert np.all(np.abs(samples[0]) <= vmax * (1 + 1e-9)) and np.all(
                np.abs(samples[1]) <= amax * (1 + 1e-9)
            )
            assert traj.at_time(traj.duration)[0][k] == pytest.approx(target[k], abs=1e-9)


def test_random_reference_plans_with_pressure_waypoints():
    """Random feasible scenarios of both degrees of freedom, some on the boundary, all plan to the end."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        waypoints = list(rng.uniform(-0.33, 0.33, size=3))
        if rng.random() < 0.5:  # a boundary-hitting carriage move
            d = _boundary_move(rng, scale=0.5)[0]
            waypoints[0] = float(np.clip(d, 1e-3, 0.33))
        ref = Reference.plan(
            start_m=0.0,
            waypoints_m=waypoints,
            dwell_s=0.1,
            max_velocity=float(rng.uniform(0.1, 1.0)),
            max_acceleration=float(rng.uniform(0.5, 5.0)),
            max_jerk=float(rng.uniform(5.0, 60.0)),
            mean_pressure=4.0 * BAR,
            mean_pressure_waypoints=list(rng.uniform(3.0, 5.0, size=3) * BAR),
        )
        end = ref.sample(np.array([ref.duration]))
        assert end["z"][0] == pytest.approx(waypoints[-1], abs=1e-9)
        assert end["p_mean"][0] > 0.0


def test_nudges_only_lower_the_limits():
    assert LIMIT_NUDGES[0] == (0.0, 0.0, 0.0)
    assert all(0.0 <= x < 1e-6 for nudge in LIMIT_NUDGES for x in nudge)


def test_a_genuine_refusal_is_one_line_naming_the_move(monkeypatch, tmp_path, capsys):
    def refuse(self, inp, traj):
        raise ruckig.RuckigError("[ruckig] error in step 1, dof: 0 input:\ninp.current_position = [0]\n...")

    monkeypatch.setattr(ruckig.Ruckig, "calculate", refuse)
    with pytest.raises(PlanningError, match=r"could not plan the move 0\.0 m -> 0\.1 m, .* error in step 1"):
        _plan_move(ruckig.Ruckig(1), (0.0,), (0.1,), (1.0,), (1.0,), (1.0,), move="0.0 m -> 0.1 m, 4 bar")
    spec = tmp_path / "s.toml"
    spec.write_text('name = "s"\n[trajectory]\nstart_m = 0.0\nwaypoints_m = [0.1]\n')
    assert main(["run", str(spec), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "could not plan the move" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()
