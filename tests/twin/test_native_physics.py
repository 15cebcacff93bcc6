"""The compiled callbacks against the Python reference: every value on random states, and a whole run.

The native callbacks (:mod:`pam_axis.twin.actuators.native`) are called through their raw function pointers
with
the model's and data's addresses, exactly as MuJoCo calls them; the Python ones through their methods. Both
must
give
the same numbers (1e-12 relative) on states drawn at random over the operating range, for parameter sets that
take every branch (hysteresis and friction on and off, spool at its stops, choked and subsonic flow, the
optional structures: Dahl hysteresis, first-order spool, venting path of its own, Stribeck friction).
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from pam_axis.scenarios.closed_loop.loop import COLUMNS
from pam_axis.scenarios.closed_loop.runner import run_scenario
from pam_axis.scenarios.schema.scenario import load_builtin
from pam_axis.twin.actuators import block, callbacks, layout, native
from pam_axis.twin.params import PlantParameters
from pam_axis.twin.plant import Twin

RTOL = 1e-12


def _frictionless_no_hysteresis() -> PlantParameters:
    p = PlantParameters()
    return dataclasses.replace(
        p,
        muscle=dataclasses.replace(p.muscle, hysteresis=0.0),
        friction=dataclasses.replace(p.friction, carriage_coulomb=0.0, pivot_coulomb=0.0),
    )


PARAMS = {
    "nominal": PlantParameters(),
    "heavy_low_supply": dataclasses.replace(
        PlantParameters().with_carriage_mass(43.0),
        supply=dataclasses.replace(PlantParameters().supply, supply_pressure=5.0e5),
    ),
    "no_hysteresis_no_friction": _frictionless_no_hysteresis(),
    "structures": dataclasses.replace(
        PlantParameters(),
        muscle=dataclasses.replace(PlantParameters().muscle, hysteresis_model="dahl"),
        valve=dataclasses.replace(
            PlantParameters().valve,
            spool_model="first_order",
            vent_sonic_conductance=1.9e-8,
            vent_critical_ratio=0.42,
        ),
        friction=dataclasses.replace(PlantParameters().friction, carriage_stribeck=12.0),
    ),
}


def _random_state(twin: Twin, rng: np.random.Generator) -> None:
    """Set a random state over the operating range (positions, rates, spools incl. their stops, pressures)."""
    m, d = twin.model, twin.data
    lever = twin.params.mechanics.lever_length
    z = rng.uniform(-0.38, 0.38)
    phi = np.arctan(z / lever)
    d.qpos[m.joint("rocker_hinge").qposadr[0]] = phi
    d.qpos[m.joint("head_slide").qposadr[0]] = lever / np.cos(phi) - lever + rng.normal(0.0, 1e-6)
    d.qpos[m.joint("carriage_slide").qposadr[0]] = z
    d.qvel[:] = rng.normal(0.0, 1.5, m.nv)
    vmax = twin.params.valve.max_voltage
    for name in block.MUSCLES:
        i = m.actuator(name).id
        adr = m.actuator_actadr[i]
        d.act[adr + block.ACT_SPOOL] = rng.choice([rng.uniform(0.0, vmax), 0.0, vmax, 5.0])
        d.act[adr + block.ACT_SPOOL_RATE] = rng.normal(0.0, 800.0)
        d.act[adr + block.ACT_HYSTERESIS] = rng.uniform(-1.0, 1.0)  # read by the Dahl model only
        d.act[adr + block.ACT_PRESSURE] = rng.uniform(0.9e5, 7.5e5)
        d.ctrl[i] = rng.choice([rng.uniform(0.0, vmax), 0.0, vmax])
    with callbacks.suspended():  # lengths and velocities of the tendons, no callback involved
        mujoco.mj_fwdPosition(m, d)
        mujoco.mj_fwdVelocity(m, d)


@pytest.mark.parametrize("case", sorted(PARAMS))
def test_every_callback_value_equals_the_reference(case: str) -> None:
    twin = Twin(PARAMS[case])
    m, d, phys = twin.model, twin.data, twin.physics
    dyn, gain, bias, passive = native.CALLBACKS
    rng = np.random.default_rng(12)
    ids = [m.actuator(name).id for name in block.MUSCLES]
    m_ptr, d_ptr = layout.struct_addresses(m, d)  # the raw mjModel* / mjData* MuJoCo hands its callbacks
    for _ in range(300):
        _random_state(twin, rng)
        for i in ids:
            assert gain(m_ptr, d_ptr, i) == pytest.approx(phys.gain(d, i), rel=RTOL, abs=0)
            assert bias(m_ptr, d_ptr, i) == pytest.approx(phys.bias(d, i), rel=RTOL, abs=0)
            d.act_dot[:] = np.nan
            p_dot_ref = phys.act_dot(d, i)
            ref = d.act_dot.copy()
            d.act_dot[:] = np.nan
            p_dot = dyn(m_ptr, d_ptr, i)
            assert p_dot == pytest.approx(p_dot_ref, rel=RTOL, abs=0)
            adr = m.actuator_actadr[i]
            part = slice(adr, adr + block.ACT_DIM)
            np.testing.assert_allclose(d.act_dot[part], ref[part], rtol=RTOL, atol=0)
        d.qfrc_passive[:] = 1.0
        phys.passive(d)
        ref = d.qfrc_passive.copy()
        d.qfrc_passive[:] = 1.0
        passive(m_ptr, d_ptr)
        np.testing.assert_allclose(d.qfrc_passive, ref, rtol=RTOL, atol=0)


def test_a_whole_forward_pass_is_the_same_through_mujoco() -> None:
    """mj_forward with either implementation installed: forces, rates and accelerations agree."""
    twin = Twin()
    m, d = twin.model, twin.data
    rng = np.random.default_rng(3)
    for _ in range(50):
        _random_state(twin, rng)
        out = {}
        for physics in callbacks.PHYSICS:
            with callbacks.installed(physics):
                assert callbacks.installed_physics() == physics
                mujoco.mj_forward(m, d)
            out[physics] = (d.actuator_force.copy(), d.act_dot.copy(), d.qacc.copy(), d.qfrc_passive.copy())
        for mine, ref in zip(out["native"], out["python"], strict=True):
            np.testing.assert_allclose(mine, ref, rtol=RTOL, atol=1e-9 * np.max(np.abs(ref)))


def test_native_physics_follows_a_supply_change_and_dispatches_per_model() -> None:
    """Two twins with different plants in one process; a supply change reaches the compiled callbacks."""
    a, b = Twin(), Twin(PlantParameters().with_carriage_mass(43.0), physics="python")
    for twin in (a, b):
        twin.reset(0.0, 3e5, 3e5)
    a.set_supply_pressure(5.0e5)
    b.set_supply_pressure(5.0e5)
    with callbacks.installed("native"):
        for _ in range(20):
            a.step((9.0, 4.0))
            b.step((9.0, 4.0))
    ref_a, ref_b = Twin(), Twin(PlantParameters().with_carriage_mass(43.0))
    for twin in (ref_a, ref_b):
        twin.reset(0.0, 3e5, 3e5)
        twin.set_supply_pressure(5.0e5)
    with callbacks.installed("python"):
        for _ in range(20):
            ref_a.step((9.0, 4.0))
            ref_b.step((9.0, 4.0))
    for mine, ref in ((a, ref_a), (b, ref_b)):
        np.testing.assert_allclose(
            dataclasses.astuple(mine.state()), dataclasses.astuple(ref.state()), rtol=1e-12, atol=1e-15
        )
    assert a.state().z != pytest.approx(b.state().z, abs=1e-6)  # the heavy one lags: they did differ


def test_a_dead_twin_leaves_its_model_without_physics() -> None:
    twin = Twin()
    model = twin.model
    addr = model.actuator("muscle_left").dynprm[0]
    assert addr == float(twin.physics.block.ctypes.data)
    del twin
    import gc

    gc.collect()
    assert model.actuator("muscle_left").dynprm[0] == 0.0


@pytest.mark.slow
def test_nominal_run_gives_the_same_series_with_either_physics() -> None:
    """The whole nominal scenario, python vs native callbacks: every column of timeseries.csv to 1e-9."""
    scenario = load_builtin("nominal")
    runs = {physics: run_scenario(scenario, physics=physics) for physics in callbacks.PHYSICS}
    for column in COLUMNS:
        if column == "nmpc_time_s":  # wall time of the NMPC step, not a simulated quantity
            continue
        ref = runs["python"].series[column]
        mine = runs["native"].series[column]
        assert mine.shape == ref.shape
        np.testing.assert_allclose(mine, ref, rtol=1e-9, atol=1e-9 * np.max(np.abs(ref)), err_msg=column)
    assert not runs["native"].diverged
