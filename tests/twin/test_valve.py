"""Valve: ISO 6358 flow with overlap and leakage, and the spool's second-order lag."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import paper_model
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from pam_axis.twin.actuators.block import ACT_PRESSURE, ACT_SPOOL
from pam_axis.twin.params import PlantParameters, Valve
from pam_axis.twin.physics import spool as spool_module
from pam_axis.twin.physics.muscle import pressure_rate
from pam_axis.twin.physics.spool import Spool
from pam_axis.twin.physics.valve import conductances, flow_function, iso6358_flow, muscle_mass_flow, opening
from pam_axis.twin.plant import Twin

P = PlantParameters()
V, S = P.valve, P.supply


def flow(voltage: float, p: float, supply: float = S.supply_pressure) -> float:
    c_fill, c_vent = conductances(
        voltage, V.sonic_conductance, V.closed_voltage, V.max_voltage, V.overlap, V.leakage
    )
    return muscle_mass_flow(
        c_fill,
        c_vent,
        V.critical_ratio,
        V.reference_density,
        V.reference_temperature,
        p,
        supply,
        S.exhaust_pressure,
        S.temperature,
    )


def choked(conductance: float, p_up: float) -> float:
    """ISO 6358 choked flow: C rho_0 p_up sqrt(T_0 / T_up)."""
    return conductance * V.reference_density * p_up * math.sqrt(V.reference_temperature / S.temperature)


@pytest.mark.parametrize("p", [1.5e5, 4e5, 6.5e5])
def test_closed_valve_only_leaks(p: float) -> None:
    """5 V (and anywhere inside the overlap): both ports at the 1 % leakage conductance, nothing more."""
    leak = V.leakage * V.sonic_conductance
    for u in (5.0, 5.05, 4.95):
        assert conductances(
            u, V.sonic_conductance, V.closed_voltage, V.max_voltage, V.overlap, V.leakage
        ) == (leak, leak)
    expected = iso6358_flow(
        leak,
        V.critical_ratio,
        V.reference_density,
        V.reference_temperature,
        S.supply_pressure,
        p,
        S.temperature,
    ) - iso6358_flow(
        leak,
        V.critical_ratio,
        V.reference_density,
        V.reference_temperature,
        p,
        S.exhaust_pressure,
        S.temperature,
    )
    assert flow(5.0, p) == pytest.approx(expected, rel=1e-12)
    assert abs(flow(5.0, p)) < 0.02 * choked(V.sonic_conductance, S.supply_pressure)


def test_full_open_at_1_bar_is_choked_formula() -> None:
    """10 V with the muscle at 1 bar: choked fill, 22.8 g/s (docs/parameters.md).

    r = 1/7 < b, so the fill is C rho_0 p_s sqrt(T_0/T); the vent leak carries nothing at 1 bar against 1 bar.
    """
    mdot = flow(10.0, 1.0e5)
    assert mdot == pytest.approx(choked(V.sonic_conductance, S.supply_pressure), rel=1e-12)
    assert mdot == pytest.approx(22.8e-3, rel=0.01)


def test_twin_pressure_rate_uses_the_valve_flow() -> None:
    """Inside the twin: spool at 10 V, muscle at 1 bar, at rest: dp/dt = eq. (6), u = R T * choked flow."""
    twin = Twin()
    with twin:
        twin.reset(0.0, 1.0e5, 4e5)
        left = twin.model.actuator("muscle_left").id
        adr = twin.model.actuator_actadr[left]
        twin.data.act[adr + ACT_SPOOL] = 10.0  # spool open and held there
        twin.data.ctrl[left] = 10.0
        mujoco.mj_forward(twin.model, twin.data)
        mus = P.muscle
        dl = twin.state().contraction_left
        u = S.gas_constant * S.temperature * choked(V.sonic_conductance, S.supply_pressure)
        expected = pressure_rate(
            mus.volume_a, mus.volume_b0, mus.volume_b1, mus.polytropic_exponent, dl, 0.0, 1.0e5, u
        )
        assert twin.data.act_dot[adr + ACT_PRESSURE] == pytest.approx(expected, rel=1e-9)


def test_vent_at_4_bar() -> None:
    """0 V at 4 bar: choked vent, 13.0 g/s (docs/parameters.md), less the (subsonic) fill leak."""
    leak_in = iso6358_flow(
        V.leakage * V.sonic_conductance,
        V.critical_ratio,
        V.reference_density,
        V.reference_temperature,
        S.supply_pressure,
        4e5,
        S.temperature,
    )
    assert -flow(0.0, 4e5) == pytest.approx(choked(V.sonic_conductance, 4e5) - leak_in, rel=1e-12)
    assert choked(V.sonic_conductance, 4e5) == pytest.approx(13.0e-3, rel=0.01)


def test_flow_continuous_at_critical_ratio() -> None:
    b = V.critical_ratio
    eps = 1e-9
    assert flow_function(b - eps, b) == 1.0  # exact: the choked branch
    assert flow_function(b + eps, b) == pytest.approx(1.0, abs=1e-8)
    p_up = 6e5
    below = iso6358_flow(
        V.sonic_conductance,
        b,
        V.reference_density,
        V.reference_temperature,
        p_up,
        (b - eps) * p_up,
        S.temperature,
    )
    above = iso6358_flow(
        V.sonic_conductance,
        b,
        V.reference_density,
        V.reference_temperature,
        p_up,
        (b + eps) * p_up,
        S.temperature,
    )
    assert above == pytest.approx(below, rel=1e-8)
    # and continuous (monotone, zero at equal pressures) over the whole range of the fill port
    ps = np.linspace(1e5, S.supply_pressure, 2001)
    mdots = np.array([flow(10.0, p) for p in ps])
    assert np.all(np.diff(mdots) <= 1e-12)
    assert np.abs(np.diff(mdots)).max() < 0.05 * mdots[0]
    assert flow(10.0, S.supply_pressure) == pytest.approx(
        -iso6358_flow(
            V.leakage * V.sonic_conductance,
            b,
            V.reference_density,
            V.reference_temperature,
            S.supply_pressure,
            S.exhaust_pressure,
            S.temperature,
        ),
        rel=1e-12,
    )


def test_opening_is_linear_past_the_overlap() -> None:
    c = [conductances(u, 1.0, 5.0, 10.0, 0.1, 0.0)[0] for u in (5.1, 7.55, 10.0)]
    assert c == pytest.approx([0.0, 0.5, 1.0])
    c = [conductances(u, 1.0, 5.0, 10.0, 0.1, 0.0)[1] for u in (4.9, 2.45, 0.0)]
    assert c == pytest.approx([0.0, 0.5, 1.0])


def test_opening_saturates_beyond_the_stroke_and_the_idle_side_is_shut() -> None:
    """Past the end of the stroke (a spool beyond 10 V or 0 V) the port is fully open, never more."""
    assert opening(11.0, 5.0, 10.0, 0.1) == (1.0, 0.0)
    assert opening(-1.0, 5.0, 10.0, 0.1) == (0.0, 1.0)
    assert opening(7.55, 5.0, 10.0, 0.1) == (pytest.approx(0.5), 0.0)
    assert opening(2.45, 5.0, 10.0, 0.1) == (0.0, pytest.approx(0.5))
    assert opening(5.05, 5.0, 10.0, 0.1) == (0.0, 0.0)  # inside the overlap: shut, not negative


@pytest.mark.parametrize("temperature", [253.15, 333.15])
def test_flow_scales_with_the_root_of_the_temperature_ratio(temperature: float) -> None:
    """The flow goes with sqrt(T_0 / T_up): at air temperatures other than the reference, both ways."""
    params = dataclasses.replace(P, supply=dataclasses.replace(S, temperature=temperature))
    for p1, p2 in ((7e5, 1.4e5), (7e5, 5e5), (2e5, 6e5)):
        got = iso6358_flow(
            2e-8, V.critical_ratio, V.reference_density, V.reference_temperature, p1, p2, temperature
        )
        want = paper_model.iso6358(params, 2e-8, max(p1, p2), min(p1, p2)) * (1.0 if p1 >= p2 else -1.0)
        assert got == pytest.approx(want, rel=1e-12)
    assert math.sqrt(V.reference_temperature / temperature) != pytest.approx(1.0, abs=0.05)


def test_spool_exact_discretisation_matches_the_ode() -> None:
    """Held command over one plant step: the exact discretisation equals the continuous 2nd-order response."""
    valve = Valve()
    dt = P.simulation.timestep
    spool = Spool(valve, dt)
    w, z = 2 * math.pi * valve.spool_frequency, valve.spool_damping

    def rhs(_t: float, y: np.ndarray, u: float) -> list[float]:
        return [y[1], w * w * (u - y[0]) - 2 * z * w * y[1]]

    y = np.array([5.0, 0.0])
    commands = [8.0] * 10 + [3.0] * 10 + [5.5] * 10
    for u in commands:
        mid_ref = solve_ivp(rhs, (0, dt / 2), y, args=(u,), rtol=1e-12, atol=1e-12).y[:, -1]
        y = solve_ivp(rhs, (0, dt), y, args=(u,), rtol=1e-12, atol=1e-12).y[:, -1]
        mid = spool.advance(u)
        assert mid == pytest.approx(mid_ref[0], abs=1e-9)
        assert spool.position == pytest.approx(y[0], abs=1e-9)
        assert spool.velocity == pytest.approx(y[1], abs=1e-6)


def test_spool_step_response_90_hz() -> None:
    """Second order, 90 Hz, damping 0.7: overshoot exp(-pi zeta / sqrt(1 - zeta^2)) = 4.6 %, settles."""
    spool = Spool(Valve(), 1e-5)
    xs = []
    for _ in range(3000):
        spool.advance(7.0)
        xs.append(spool.position)
    xs = np.array(xs)
    zeta = 0.7
    overshoot = math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    assert (xs.max() - 7.0) / 2.0 == pytest.approx(overshoot, rel=1e-3)
    assert xs[-1] == pytest.approx(7.0, abs=1e-4)


def test_spool_travel_is_physical() -> None:
    spool = Spool(Valve(), 5e-4)
    for _ in range(100):
        spool.advance(10.0)
    # overshoot stopped at the end of travel; exact: the stop sets the position and a zero velocity
    assert spool.position == 10.0 and spool.velocity == 0.0
    for _ in range(100):
        spool.advance(0.0)
    assert spool.position == 0.0 and spool.velocity == 0.0


def _expm_off_by(ulps: int):
    """Give scipy's expm with every entry moved by ``ulps`` units in the last place (another build)."""

    def off(a: np.ndarray) -> np.ndarray:
        m = expm(a)
        for _ in range(abs(ulps)):
            m = np.nextafter(m, np.sign(ulps) * np.inf)
        return m

    return off


@pytest.mark.parametrize("ulps", [-4, -1, 0, 1, 4])
def test_spool_at_rest_is_exact_whatever_the_rounding_of_the_discretisation(monkeypatch, ulps) -> None:
    """At rest at the end of travel is at the stop, at rest at a command is there, also a few ulps off.

    At the end of travel the spool sits at the stop with zero velocity, and at rest at a command it is there,
    also when the discretisation's coefficients are a few ulps off (other numpy / scipy builds).
    """
    monkeypatch.setattr(spool_module, "expm", _expm_off_by(ulps))
    valve = Valve()
    for dt in (5e-4, 1e-5):
        spool = Spool(valve, dt)
        for _ in range(round(0.1 / dt)):  # 0.1 s: nine periods of the 90 Hz lag
            spool.advance(valve.max_voltage)
        assert (spool.position, spool.velocity) == (valve.max_voltage, 0.0)  # the stop's values, assigned
        spool.advance(12.0)  # a command beyond the travel holds the spool at the stop
        assert (spool.position, spool.velocity) == (valve.max_voltage, 0.0)
        spool.reset(6.3)
        for _ in range(1000):
            spool.advance(6.3)
        assert (spool.position, spool.velocity) == (6.3, 0.0)  # exact: zero error stays zero


def test_spool_leaves_a_stop_for_a_command_just_inside_the_travel() -> None:
    """The end-of-travel tolerance holds only a spool that is not moving away.

    A command 1 uV below the stop moves the spool off it even when one plant step moves it less than the
    tolerance.
    """
    valve = Valve()
    target = valve.max_voltage - 1e-6
    for dt in (5e-4, 1e-5):
        spool = Spool(valve, dt)
        spool.reset(valve.max_voltage)
        spool.advance(target)
        assert spool.position < valve.max_voltage and spool.velocity < 0.0
        for _ in range(round(0.1 / dt)):
            spool.advance(target)
        assert spool.position == pytest.approx(target, abs=1e-9)
