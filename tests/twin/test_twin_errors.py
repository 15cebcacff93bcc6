"""Bad states raise a TwinError that names the sim time; bad inputs raise ValueError; nothing hangs."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from pam_axis.twin.plant import Twin, TwinError


def test_end_stop_raises_with_time() -> None:
    twin = Twin()
    with (
        twin,
        pytest.raises(TwinError, match=r"t = \d+\.\d+ s: carriage at z = 0\.4\d* m, past the end stop"),
    ):
        twin.reset(0.0, 4e5, 4e5)
        for _ in range(2000):
            twin.step((10.0, 0.0))
    assert 0.05 < twin.time < 4.0


def test_non_finite_state_raises(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its warning to MUJOCO_LOG.TXT in the working directory
    twin = Twin()
    with twin:
        twin.reset(0.0, 4e5, 4e5)
        twin.step((5.0, 5.0))
        twin.data.qvel[twin.model.joint("rocker_hinge").dofadr[0]] = math.nan
        # the state is not reset by MuJoCo: the message names the time of the period that failed
        with pytest.raises(TwinError, match=r"t = 0\.0040 s: non-finite plant state"):
            twin.step((5.0, 5.0))


def test_non_finite_pressure_raises(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    twin = Twin()
    with twin:
        twin.reset(0.0, 4e5, 4e5)
        twin.data.act[0] = math.inf
        with pytest.raises(TwinError, match=r"t = 0\.0020 s: non-finite plant state"):
            twin.step((5.0, 5.0))


def test_chain_apart_raises() -> None:
    twin = Twin()
    with twin:
        twin.reset(0.0, 4e5, 4e5)
        twin.data.eq_active[twin.model.equality("head_bearing").id] = 0  # the head bearing breaks
        with pytest.raises(TwinError, match=r"t = \d+\.\d+ s: kinematic chain apart"):
            for _ in range(500):
                twin.step((8.0, 2.0))


def test_bad_inputs() -> None:
    twin = Twin()
    with twin, pytest.raises(ValueError, match="voltages must be finite"):
        twin.step((math.nan, 5.0))
    with pytest.raises(ValueError, match="end stops"):
        twin.reset(0.41, 4e5, 4e5)
    with pytest.raises(ValueError, match="p_right"):
        twin.reset(0.0, 4e5, -1.0)
    with pytest.raises(ValueError, match="carriage_mass"):
        twin.set_carriage_mass(0.0)


def test_step_without_callbacks_raises() -> None:
    """Outside ``with twin:`` MuJoCo would run the muscles with zero force: refuse to."""
    twin = Twin()
    with pytest.raises(TwinError, match="callbacks are not installed"):
        twin.step((6.0, 4.0))


def test_voltages_saturate_at_the_valve_range() -> None:
    """Commands outside 0..10 V act like the range ends (the valve input saturates)."""
    a, b = Twin(), Twin()
    with a:
        for _ in range(20):
            a.step((14.0, -3.0))
            b.step((10.0, 0.0))
    assert a.state() == b.state()
    assert a.data.ctrl[0] == 10.0 and a.data.ctrl[1] == 0.0
