"""Batched rollouts against sequential twin steps: the same states, on one thread or several."""

from __future__ import annotations

import numpy as np
import pytest

from pam_axis.twin.params import PlantParameters
from pam_axis.twin.plant import Twin
from pam_axis.twin.rollout import rollout

PERIODS = 60


def _voltages(rng: np.random.Generator, n: int) -> np.ndarray:
    """Random valve sequences around the closed voltage, with some beyond the valve range (clipped)."""
    v = 5.0 + rng.normal(0.0, 1.5, (n, PERIODS, 2))
    v[:, ::17, 0] = 11.0
    return v


def _sequential(twin: Twin, x0: np.ndarray, v: np.ndarray) -> np.ndarray:
    twin.set_physics_state(x0)
    out = []
    with twin:
        for k in range(v.shape[0]):
            twin.step(v[k])
            st = twin.state()
            out.append((st.z, st.phi_dot, st.p_left, st.p_right, st.spool_left, st.t))
    return np.array(out)


def test_rollout_equals_sequential_twin_steps_for_plants_and_voltages() -> None:
    rng = np.random.default_rng(1)
    plants = [PlantParameters(), PlantParameters().with_carriage_mass(43.0), PlantParameters()]
    twins = [Twin(p) for p in plants]
    starts = []
    for tw, z in zip(twins, (0.0, 0.1, -0.2), strict=True):
        tw.reset(z, *tw.equilibrium_pressures(z, 4e5))
        starts.append(tw.physics_state())
    v = _voltages(rng, 3)
    out = rollout(twins, np.array(starts), v, nthread=2)
    assert out.z.shape == (3, PERIODS) and out.finite.all()
    for i, tw in enumerate(twins):
        ref = _sequential(tw, starts[i], v[i])
        got = np.stack(
            [out.z[i], out.phi_dot[i], out.p_left[i], out.p_right[i], out.spool_left[i], out.t[i]], 1
        )
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)
    # the heavy plant really is another plant in the batch
    assert np.max(np.abs(out.z[1] - out.z[0])) > 1e-4


def test_threads_do_not_change_the_result_and_one_twin_serves_many_sequences() -> None:
    twin = Twin()
    twin.reset(0.0, 4e5, 4e5)
    x0 = twin.physics_state()
    v = _voltages(np.random.default_rng(2), 8)
    one = rollout(twin, x0, v, nthread=1)
    two = rollout(twin, x0, v, nthread=2)
    np.testing.assert_array_equal(one.state, two.state)
    ref = _sequential(Twin(), x0, v[5])
    np.testing.assert_allclose(one.p_left[5], ref[:, 2], rtol=1e-12)
    # continuing from a rollout's end state is the same as one longer rollout
    first = rollout(twin, x0, v[:, : PERIODS // 2], nthread=2)
    second = rollout(twin, first.state[:, -1], v[:, PERIODS // 2 :], nthread=2)
    np.testing.assert_allclose(second.z, one.z[:, PERIODS // 2 :], rtol=1e-12, atol=1e-15)


def test_bad_shapes_are_refused() -> None:
    twin = Twin()
    x0 = twin.physics_state()
    with pytest.raises(ValueError, match="shape"):
        rollout(twin, x0, np.zeros((4, 3)))
    with pytest.raises(ValueError, match="entries per trajectory"):
        rollout(twin, x0[:-1], np.zeros((4, 2)))
    with pytest.raises(ValueError, match="trajectories"):
        rollout([twin, Twin()], x0, np.zeros((3, 4, 2)))
    with pytest.raises(ValueError, match="finite"):
        rollout(twin, x0, np.full((4, 2), np.nan))
