"""The optional structures of the twin, each against its equation written out here.

- Dahl hysteresis (``muscle.hysteresis_model = "dahl"``): dz/d(dl) = (1 - z sgn(d(dl))) / L_h, force times
  H = 1 - h z; rate independent, a state per muscle that persists across steps and save/restore;
- first-order spool lag (``valve.spool_model = "first_order"``): tau x' + x = u;
- venting path with its own ISO 6358 C and b (``valve.vent_sonic_conductance``,
  ``valve.vent_critical_ratio``);
- Stribeck friction of the carriage (``friction.carriage_stribeck``, ``friction.stribeck_velocity``).

Each option is compared native against the Python reference on a short run; the defaults are today's
structures; the parameter reader refuses bad values with one line.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from pam_axis.errors import InputError
from pam_axis.scenarios.cli import main as cli
from pam_axis.twin.actuators import block, callbacks
from pam_axis.twin.param_files import (
    ParameterFileError,
    dump_parameters,
    load_parameter_file,
    numeric_keys,
)
from pam_axis.twin.params import Friction, Muscle, PlantParameters, Valve
from pam_axis.twin.physics.friction import coulomb, stribeck
from pam_axis.twin.physics.muscle import dahl_factor, dahl_step, hysteresis_factor
from pam_axis.twin.physics.spool import Spool
from pam_axis.twin.physics.valve import conductances, muscle_mass_flow
from pam_axis.twin.plant import Twin
from pam_axis.twin.rollout import rollout


def _with(**tables: dict) -> PlantParameters:
    """Return the nominal plant with some fields of some tables replaced (``muscle={"hysteresis": 0.05}``)."""
    p = PlantParameters()
    return dataclasses.replace(
        p, **{t: dataclasses.replace(getattr(p, t), **fields) for t, fields in tables.items()}
    )


DAHL = _with(muscle={"hysteresis_model": "dahl", "hysteresis_length": 0.002, "hysteresis": 0.05})
FIRST_ORDER = _with(valve={"spool_model": "first_order", "spool_time_constant": 0.004})
VENT = _with(valve={"vent_sonic_conductance": 1.6e-8, "vent_critical_ratio": 0.45})
STRIBECK = _with(friction={"carriage_stribeck": 15.0, "stribeck_velocity": 0.02})
OPTIONS = {"dahl": DAHL, "first_order": FIRST_ORDER, "vent": VENT, "stribeck": STRIBECK}


# ------------------------------------------------------------------------------------------------ Dahl
def _drive_dahl(phys, d: mujoco.MjData, i: int, rates: list[float], dt: float) -> list[float]:
    """Integrate the Dahl state of actuator ``i`` as MuJoCo does (z += dt z_dot) under prescribed rates."""
    z_adr = phys.act_address[i] + block.ACT_HYSTERESIS
    out = []
    for rate in rates:
        d.actuator_velocity[i] = -rate  # d(dl)/dt = -tendon velocity
        phys.act_dot(d, i)
        d.act[z_adr] += dt * d.act_dot[z_adr]
        out.append(float(d.act[z_adr]))
    return out


def _history(speed: float, dt: float, amplitude: float) -> list[float]:
    """Contraction rates of a triangle 0 -> +A -> -A -> +A at ``speed``; each leg a whole number of steps."""
    n = round(amplitude / (speed * dt))
    return [speed] * n + [-speed] * (2 * n) + [speed] * (2 * n)


def test_dahl_state_follows_its_branches_written_out() -> None:
    """Virgin branch z = 1 - exp(-dl / L); after the reversal z = -1 + (z_top + 1) exp(-(dl_top - dl) / L)."""
    length = 0.002
    dl, z = 0.0, 0.0
    for _ in range(40):  # contracting in uneven steps
        dl += 1.7e-4
        z = dahl_step(z, 1.7e-4, length)
        assert z == pytest.approx(1.0 - math.exp(-dl / length), rel=1e-12)
    top, z_top = dl, z
    for _ in range(60):
        dl -= 2.3e-4
        z = dahl_step(z, -2.3e-4, length)
        assert z == pytest.approx(-1.0 + (z_top + 1.0) * math.exp(-(top - dl) / length), rel=1e-12, abs=1e-15)
    assert -1.0 <= z < -0.99
    assert dahl_step(0.3, 0.0, length) == 0.3  # no contraction, no change


def test_hysteresis_factors_written_out() -> None:
    """H = 1 - h tanh(d(dl)/dt / v_h) (rate model) and H = 1 - h z (Dahl), exactly 1 without hysteresis."""
    h, v_h = 0.06, 0.05
    for rate in (-0.4, -0.02, 0.0, 0.01, 0.3):
        assert hysteresis_factor(h, v_h, rate) == pytest.approx(1.0 - h * math.tanh(rate / v_h), rel=1e-15)
        assert hysteresis_factor(0.0, v_h, rate) == 1.0
    assert hysteresis_factor(h, v_h, 0.3) < 1.0 < hysteresis_factor(h, v_h, -0.3)  # lower while contracting
    for z in (-1.0, -0.3, 0.0, 0.7, 1.0):
        assert dahl_factor(h, z) == pytest.approx(1.0 - h * z, rel=1e-15)
        assert dahl_factor(0.0, z) == 1.0


def test_dahl_loop_is_rate_independent_and_dissipative() -> None:
    """The twin's Dahl state on a prescribed contraction history: the same loop at two speeds, a real loop."""
    twin = Twin(DAHL, physics="python")
    phys, d = twin.physics, twin.data
    i = twin.model.actuator("muscle_left").id
    dt = twin.params.simulation.timestep
    loops = {}
    for speed in (0.01, 0.03):
        twin.reset(0.0, 4e5, 4e5)
        rates = _history(speed, dt, 0.006)
        z = _drive_dahl(phys, d, i, rates, dt)
        dl = np.cumsum(np.asarray(rates) * dt)
        every = round(0.03 / speed)  # the slow run's samples at the fast run's points
        loops[speed] = (dl[every - 1 :: every], np.asarray(z)[every - 1 :: every])
    (dl_slow, z_slow), (dl_fast, z_fast) = loops[0.01], loops[0.03]
    np.testing.assert_allclose(dl_slow, dl_fast, rtol=0, atol=1e-12)
    np.testing.assert_allclose(z_slow, z_fast, rtol=0, atol=1e-12)  # rate independent
    # a loop: at dl = 0 the stretching branch has z < 0, the contracting one z > 0 (the path decides)
    n = len(dl_fast) // 5
    k_down = n + int(np.argmin(np.abs(dl_fast[n : 3 * n])))
    k_up = 3 * n + int(np.argmin(np.abs(dl_fast[3 * n :])))
    assert abs(dl_fast[k_down]) < 1e-12 and abs(dl_fast[k_up]) < 1e-12
    z_top, z_bottom, amplitude, length = z_fast[n - 1], z_fast[3 * n - 1], 0.006, 0.002
    assert z_fast[k_down] == pytest.approx(-1.0 + (z_top + 1.0) * math.exp(-amplitude / length), rel=1e-12)
    assert z_fast[k_up] == pytest.approx(1.0 + (z_bottom - 1.0) * math.exp(-amplitude / length), rel=1e-12)
    assert z_fast[k_down] < -0.9 and z_fast[k_up] > 0.9
    # force times 1 - h z: lower on the contracting branch than on the stretching one, by 2 h about
    p, fmax, h = 4e5, 1e4, DAHL.muscle.hysteresis
    static = phys.tension(0.05, 0.0, p, fmax, 0.0)
    contracting = phys.tension(0.05, 0.0, p, fmax, z_fast[k_up])
    stretching = phys.tension(0.05, 0.0, p, fmax, z_fast[k_down])
    assert contracting == pytest.approx(static * (1.0 - h * z_fast[k_up]), rel=1e-12)
    assert contracting < static < stretching
    assert (stretching - contracting) / static == pytest.approx(2.0 * h, rel=0.1)


def test_dahl_state_persists_across_steps_save_restore_and_mass_change() -> None:
    """The state is plant state: in mjData.act, kept by physics_state and a mass change; reset zeroes it."""
    twin = Twin(DAHL)
    with twin:
        twin.reset(0.0, 4e5, 4e5)
        dl0 = twin.state().contraction_left
        for _ in range(60):
            twin.step((8.0, 3.0))
        z = twin.hysteresis_states()
        assert z[0] > 0.5 and z[1] < -0.5  # the left contracts, the right is stretched
        # the virgin branch z = 1 - exp(-(dl - dl_0) / L_h) (the plant steps the rate, not the exact dl)
        dl = twin.state().contraction_left - dl0
        assert z[0] == pytest.approx(1.0 - math.exp(-dl / DAHL.muscle.hysteresis_length), rel=0.02)
        f = twin.muscle_forces()
        saved = twin.physics_state()
        other = Twin(DAHL)
        other.set_physics_state(saved)
        assert other.hysteresis_states() == z
        assert other.muscle_forces() == f
        for _ in range(10):
            twin.step((2.0, 8.0))
            other.step((2.0, 8.0))
        # (the full physics state has no solver warm start: the continuation agrees to round-off)
        np.testing.assert_allclose(other.hysteresis_states(), twin.hysteresis_states(), rtol=1e-9)
        mine, ref = dataclasses.astuple(other.state()), dataclasses.astuple(twin.state())
        np.testing.assert_allclose(mine, ref, rtol=1e-9)
        assert abs(twin.hysteresis_states()[0] - z[0]) > 0.1  # it moved on from the saved state
        before = twin.hysteresis_states()
        twin.set_carriage_mass(30.0)
        assert twin.hysteresis_states() == before
        twin.reset(0.0, 4e5, 4e5)
        assert twin.hysteresis_states() == (0.0, 0.0)
    # the force MuJoCo applies carries the factor 1 - h z
    with twin:
        for _ in range(30):
            twin.step((8.0, 3.0))
        s, z = twin.state(), twin.hysteresis_states()
        static = twin.physics.tension(s.contraction_left, 0.0, s.p_left, 1e4, 0.0)
        assert s.force_left == pytest.approx(static * (1.0 - DAHL.muscle.hysteresis * z[0]), rel=1e-12)
        assert -twin.data.actuator("muscle_left").force[0] == pytest.approx(s.force_left, rel=1e-12)


def test_rate_hysteresis_keeps_the_dahl_state_at_zero() -> None:
    twin = Twin()
    with twin:
        for _ in range(30):
            twin.step((8.0, 3.0))
    assert twin.hysteresis_states() == (0.0, 0.0)


# ------------------------------------------------------------------------------------------- first order
def test_first_order_spool_reaches_63_percent_at_tau() -> None:
    """First order, tau x' + x = u, from 5 V to u = 10 V: x = 10 - 5 exp(-t / tau), 63.2 % of it at tau."""
    tau, dt = 0.004, 1e-4
    valve = Valve(spool_model="first_order", spool_time_constant=tau)
    spool = Spool(valve, dt)
    spool.reset(5.0)
    n = round(tau / dt)
    mids = []
    for k in range(1, n + 1):
        mids.append(spool.advance(10.0))
        assert spool.position == pytest.approx(10.0 - 5.0 * math.exp(-k * dt / tau), rel=1e-12)
        assert spool.velocity == pytest.approx(5.0 / tau * math.exp(-k * dt / tau), rel=1e-12)
    assert (spool.position - 5.0) / 5.0 == pytest.approx(1.0 - math.exp(-1.0), rel=1e-12)  # 63.2 %
    assert mids[0] == pytest.approx(10.0 - 5.0 * math.exp(-0.5 * dt / tau), rel=1e-12)  # mid-step
    # the twin's spools follow the same law (whole control periods, 4 plant steps each)
    twin = Twin(FIRST_ORDER)
    with twin:
        twin.reset(0.0, 4e5, 4e5)
        twin.step((10.0, 0.0))
        t = twin.time
        tau = FIRST_ORDER.valve.spool_time_constant
        assert twin.state().spool_left == pytest.approx(10.0 - 5.0 * math.exp(-t / tau), rel=1e-12)
        assert twin.state().spool_right == pytest.approx(5.0 * math.exp(-t / tau), rel=1e-12)


def test_second_order_spool_stays_the_default() -> None:
    assert Valve().spool_model == "second_order"
    assert Spool(Valve(spool_time_constant=0.5), 5e-4).full_step == Spool(Valve(), 5e-4).full_step
    assert Spool(FIRST_ORDER.valve, 5e-4).full_step != Spool(Valve(), 5e-4).full_step


# -------------------------------------------------------------------------------------------- vent path
def _psi(r: float, b: float) -> float:
    """ISO 6358: 1 when choked (r <= b), else sqrt(1 - ((r - b) / (1 - b))^2)."""
    return 1.0 if r <= b else math.sqrt(1.0 - ((r - b) / (1.0 - b)) ** 2)


def test_the_vent_path_uses_its_own_conductance_and_critical_ratio() -> None:
    """Spool at 0 V: mdot = leak in through the filling path - C_v rho0 p sqrt(T0/T) psi(p_e / p, b_v)."""
    params = VENT
    val, sup = params.valve, params.supply
    phys = Twin(params, physics="python").physics
    p = 2.5e5  # p_e / p = 0.4: subsonic with b = 0.3, choked with b_v = 0.45
    k = val.reference_density * math.sqrt(val.reference_temperature / sup.temperature)
    leak_in = val.leakage * val.sonic_conductance * k * sup.supply_pressure * _psi(p / 7e5, 0.30)
    out = val.vent_sonic_conductance * k * p * _psi(sup.exhaust_pressure / p, val.vent_critical_ratio)
    assert phys.mass_flow(0.0, p) == pytest.approx(leak_in - out, rel=1e-12)
    # filling through the fully open filling path, the vent port leaking at leakage * C_v
    p = 4e5
    into = val.sonic_conductance * k * 7e5 * _psi(p / 7e5, val.critical_ratio)
    leak_out = val.leakage * val.vent_sonic_conductance * k * p * _psi(1e5 / p, val.vent_critical_ratio)
    assert phys.mass_flow(10.0, p) == pytest.approx(into - leak_out, rel=1e-12)
    # not given: the filling path's values, bit for bit today's formula
    nominal = Twin(physics="python").physics
    v = Valve()
    assert v.vent_sonic_conductance is None and v.vent_critical_ratio is None
    for voltage, pressure in ((0.0, 2.5e5), (10.0, 4e5), (4.2, 3e5), (5.05, 6e5)):
        c_fill, c_vent = conductances(voltage, v.sonic_conductance, 5.0, 10.0, v.overlap, v.leakage)
        today = muscle_mass_flow(c_fill, c_vent, v.critical_ratio, 1.185, 293.15, pressure, 7e5, 1e5, 293.15)
        assert nominal.mass_flow(voltage, pressure) == today


def test_vent_values_equal_to_the_filling_path_run_as_today() -> None:
    same = _with(valve={"vent_sonic_conductance": 2.75e-8, "vent_critical_ratio": 0.30})
    runs = []
    for params in (PlantParameters(), same):
        twin = Twin(params)
        with twin:
            twin.reset(0.1, 4e5, 4e5)
            for k in range(40):
                twin.step((9.0, 1.0) if k < 20 else (1.0, 9.0))
        runs.append(twin.physics_state())
    np.testing.assert_array_equal(runs[0], runs[1])


# --------------------------------------------------------------------------------------------- Stribeck
def test_stribeck_friction_breaks_away_above_coulomb() -> None:
    """F = -(F_c + F_s exp(-(v / v_s)^2)) tanh(v / v_eps): peak near F_c + F_s, F_c when sliding fast."""
    f_c, f_s, v_s, v_eps = 10.0, 15.0, 0.02, 0.0005
    for v in (-0.3, -0.01, -1e-4, 0.0, 2e-4, 0.005, 0.05, 0.3):
        want = -(f_c + f_s * math.exp(-((v / v_s) ** 2))) * math.tanh(v / v_eps)
        assert stribeck(v, f_c, f_s, v_s, v_eps) == pytest.approx(want, rel=1e-14, abs=0)
    speeds = np.linspace(1e-5, 0.2, 20001)
    force = np.array([-stribeck(v, f_c, f_s, v_s, v_eps) for v in speeds])
    breakaway = force.max()
    assert breakaway > f_c + 0.95 * f_s  # the static level, well above Coulomb
    assert force[-1] == pytest.approx(f_c, rel=1e-12)  # kinetic: Coulomb
    assert speeds[force.argmax()] < 0.1 * v_s
    # the default smoothing and Stribeck velocity keep 74 % of the excess (docs/parameters.md)
    fr = Friction(carriage_stribeck=f_s)
    force = [
        -stribeck(v, fr.carriage_coulomb, f_s, fr.stribeck_velocity, fr.carriage_smoothing) for v in speeds
    ]
    assert (max(force) - f_c) / f_s == pytest.approx(0.74, abs=0.005)
    # no Stribeck excess: exactly today's Coulomb friction
    for v in (-0.1, -1e-4, 0.0, 3e-3):
        assert stribeck(v, f_c, 0.0, v_s, v_eps) == coulomb(v, f_c, v_eps)


def test_the_twin_applies_the_stribeck_friction_to_the_carriage() -> None:
    twin = Twin(STRIBECK)
    m, d = twin.model, twin.data
    fr = STRIBECK.friction
    dof = m.joint("carriage_slide").dofadr[0]
    for physics in callbacks.PHYSICS:
        for v in (0.002, 0.01, 0.2):
            d.qvel[:] = 0.0
            d.qvel[dof] = v
            d.qfrc_passive[:] = 0.0
            with callbacks.installed(physics):
                mujoco.mj_fwdVelocity(m, d)  # passive forces: joint damping + the callback
            x = v / fr.stribeck_velocity
            coulomb_part = -(fr.carriage_coulomb + fr.carriage_stribeck * math.exp(-x * x)) * math.tanh(
                v / fr.carriage_smoothing
            )
            assert d.qfrc_passive[dof] == pytest.approx(coulomb_part - fr.carriage_viscous * v, rel=1e-12)


# ----------------------------------------------------------------------------- native against Python
@pytest.mark.parametrize("case", sorted(OPTIONS))
def test_native_equals_python_on_a_short_run(case: str) -> None:
    states = {}
    for physics in callbacks.PHYSICS:
        twin = Twin(OPTIONS[case], physics=physics)
        with twin:
            twin.reset(-0.05, 3.1e5, 2.9e5)  # venting passes p_e / p = 0.3 .. 0.45
            for k in range(60):
                twin.step((8.5, 2.0) if (k // 15) % 2 == 0 else (2.5, 9.0))
        states[physics] = twin.physics_state()
        if case == "dahl":
            assert min(abs(z) for z in twin.hysteresis_states()) > 0.1
    np.testing.assert_allclose(states["native"], states["python"], rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------------------------------- defaults
def test_defaults_are_todays_structures() -> None:
    p = PlantParameters()
    assert p.muscle.hysteresis_model == "rate"
    assert p.valve.spool_model == "second_order"
    assert p.valve.vent_sonic_conductance is None and p.valve.vent_critical_ratio is None
    assert p.valve.vent_conductance == p.valve.sonic_conductance
    assert p.valve.vent_ratio == p.valve.critical_ratio
    assert p.friction.carriage_stribeck == 0.0
    blk = Twin().physics.block
    o = block.OFFSET
    assert blk[o["hysteresis_model"]] == block.HYSTERESIS_RATE
    assert blk[o["vent_sonic_conductance"]] == blk[o["sonic_conductance"]]
    assert blk[o["vent_critical_ratio"]] == blk[o["critical_ratio"]]
    assert blk[o["carriage_stribeck"]] == 0.0


# ------------------------------------------------------------------------------------- API and files
def test_the_api_refuses_bad_structures() -> None:
    refused = r"Muscle\.hysteresis_model = 'preisach' is not one of 'rate', 'dahl'"
    with pytest.raises(InputError, match=refused):
        Muscle(hysteresis_model="preisach")
    with pytest.raises(InputError, match=r"Valve\.spool_model"):
        Valve(spool_model="third_order")
    with pytest.raises(InputError, match=r"Valve\.vent_critical_ratio = 1\.2"):
        Valve(vent_critical_ratio=1.2)
    with pytest.raises(InputError, match=r"Friction\.stribeck_velocity = 0\.0"):
        Friction(stribeck_velocity=0.0)


def test_parameter_files_carry_the_structures(tmp_path: Path) -> None:
    nominal = dump_parameters(PlantParameters())
    assert "vent_sonic_conductance" not in nominal and "vent_critical_ratio" not in nominal
    assert 'hysteresis_model = "rate"' in nominal and 'spool_model = "second_order"' in nominal
    params = _with(
        muscle={"hysteresis_model": "dahl", "hysteresis_length": 0.003},
        valve={"spool_model": "first_order", "spool_time_constant": 0.003, "vent_sonic_conductance": 2e-8},
        friction={"carriage_stribeck": 5.0, "stribeck_velocity": 0.015},
    )
    path = tmp_path / "rig.toml"
    path.write_text(dump_parameters(params))
    assert "vent_critical_ratio" not in path.read_text()
    assert load_parameter_file(path) == params
    partial = tmp_path / "partial.toml"
    partial.write_text('[muscle]\nhysteresis_model = "dahl"\n[valve]\nvent_critical_ratio = 0.4\n')
    loaded = load_parameter_file(partial)
    assert loaded.muscle.hysteresis_model == "dahl" and loaded.valve.vent_ratio == 0.4
    assert loaded.valve.vent_conductance == loaded.valve.sonic_conductance
    keys = numeric_keys()  # what an identification may fit
    fitted = {"muscle.hysteresis_length", "valve.spool_time_constant", "friction.carriage_stribeck"}
    assert fitted <= set(keys)
    assert "muscle.hysteresis_model" not in keys and "valve.spool_model" not in keys


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('[muscle]\nhysteresis_model = "preisach"\n', "muscle.hysteresis_model = 'preisach' is not one of"),
        ("[muscle]\nhysteresis_model = 1\n", "muscle.hysteresis_model must be a string"),
        ("[muscle]\nhysteresis_length = 0.0\n", "muscle.hysteresis_length = 0.0 m is out of range"),
        ('[valve]\nspool_model = "first"\n', "valve.spool_model = 'first' is not one of"),
        ("[valve]\nspool_time_constant = -0.001\n", "valve.spool_time_constant = -0.001 s is out of range"),
        ("[valve]\nvent_sonic_conductance = 0.0\n", "valve.vent_sonic_conductance = 0.0 m^3/(s Pa) is out"),
        ("[valve]\nvent_critical_ratio = 1.0\n", "valve.vent_critical_ratio = 1.0 is out of range"),
        ('[valve]\nvent_critical_ratio = "same"\n', "valve.vent_critical_ratio"),
        ("[friction]\ncarriage_stribeck = -1.0\n", "friction.carriage_stribeck = -1.0 N is out of range"),
        ("[friction]\nstribeck_velocity = 0.0\n", "friction.stribeck_velocity = 0.0 m/s is out of range"),
    ],
)
def test_the_reader_refuses_bad_structures_with_one_line(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ParameterFileError) as err:
        load_parameter_file(path)
    line = str(err.value)
    assert "\n" not in line and line.startswith(f"{path}: ")
    assert message in line


def test_the_parameter_listing_shows_the_structures(capsys) -> None:
    """``pam-axis params`` lists a choice by name and an optional key that is not given as such."""
    assert cli.main(["params"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines() if line.strip()]
    lines = {row[0]: row[1] for row in rows}
    assert lines["muscle.hysteresis_model"] == "rate"
    assert lines["valve.spool_model"] == "second_order"
    assert lines["valve.vent_sonic_conductance"] == "not"  # "not given"
    assert float(lines["friction.stribeck_velocity"]) == 0.02


def test_a_batched_rollout_carries_the_dahl_state() -> None:
    """``rollout`` (native, two threads) against ``Twin.step``: the Dahl states of the last period agree."""
    params = _with(
        muscle={"hysteresis_model": "dahl", "hysteresis": 0.05},
        valve={"spool_model": "first_order", "vent_critical_ratio": 0.4},
        friction={"carriage_stribeck": 10.0},
    )
    twin = Twin(params)
    twin.reset(0.0, 4e5, 4e5)
    x0 = twin.physics_state()
    v = np.tile(np.array([[8.0, 2.5]] * 20 + [[2.5, 8.0]] * 20), (2, 1, 1))
    out = rollout(twin, x0, v, nthread=2)
    twin.set_physics_state(x0)
    with twin:
        for k in range(v.shape[1]):
            twin.step(v[0, k])
    a0 = int(twin.model.actuator_actadr[twin.model.actuator("muscle_left").id])
    z_adr = 1 + twin.model.nq + twin.model.nv + a0 + block.ACT_HYSTERESIS  # time, qpos, qvel, act
    assert out.state[0, -1, z_adr] == pytest.approx(twin.hysteresis_states()[0], rel=1e-12, abs=1e-12)
    assert out.state[1, -1, z_adr] == out.state[0, -1, z_adr]
    assert abs(twin.hysteresis_states()[0]) > 0.1
