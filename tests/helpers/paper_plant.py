"""A whole axis simulated from the paper's equations, independent of the twin: a "rig" that is not the twin.

Nothing here imports the twin's physics, model or integrator: the mechanics are eq. (1)-(2) written out
again (J(phi) phi_ddot + k(phi, phi_dot) = tau - tau_U, the drive torque by virtual work,
tau = sum F_i d(dl_i)/dphi, which is eq. (2) for muscles pulling along d_Mi), the kinematics z = l tan(phi),
the muscles and valves those of :mod:`paper_model` (eq. (3)-(7), ISO 6358), integrated by a fixed-step
classical Runge-Kutta of its own. Only
parameter values (:class:`pam_axis.twin.params.PlantParameters`) and the controller's sensor-reading type are
shared.

Its structure differs from the twin's where real rigs differ from it (:class:`Structure`):

- muscle hysteresis of the Dahl form, rate independent and with memory: a state y per muscle,
  dy/dt = (d(dl)/dt / L_h) (1 - y sgn(d(dl)/dt)), the force F (1 - h y) (the twin: memoryless,
  1 - h tanh(d(dl)/dt / v_h));
- a first-order valve lag, the spool's effective voltage x with dx/dt = (v - x) / T_v (the twin: a 90 Hz
  second-order spool);
- its own leakage of a closed port, a fraction of C_max;
- friction smoothed by (2 / pi) atan(v / v_s) (the twin: tanh).

:func:`record` closes it with the project's :class:`~pam_axis.control.controller.Controller` (which sees only
the sensor readings: a quantised encoder, noisy pressures) on a built-in scenario and returns the series in
the columns ``identify dynamics`` reads and the position metrics of the run compute from.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import paper_model as pm

from pam_axis.twin.params import PlantParameters
from pam_axis.twin.readings import SensorReading


@dataclass(frozen=True)
class Structure:
    """What the independent plant has that the twin does not (SI).

    Attributes
    ----------
    hysteresis : Dahl hysteresis size h, fraction of the force.
    hysteresis_length : contraction L_h over which the Dahl state approaches its envelope, m.
    valve_lag_s : first-order time constant of the valve, s.
    leakage : flow of a closed port, fraction of C_max.
    friction_velocity : carriage speed v_s of the atan smoothing of its Coulomb friction, m/s.
    pivot_rate : rocker rate of the atan smoothing of the pivot friction, rad/s.
    """

    hysteresis: float = 0.02
    hysteresis_length: float = 1.0e-3
    valve_lag_s: float = 3.0e-3
    leakage: float = 0.005
    friction_velocity: float = 0.01
    pivot_rate: float = 0.01


def _sgn_smooth(v: float, scale: float) -> float:
    return (2.0 / math.pi) * math.atan(v / scale)


class PaperPlant:
    """The paper's axis with :class:`Structure`; state (phi, phi_dot, p_l, p_r, x_l, x_r, y_l, y_r).

    Parameters
    ----------
    params : the plant's parameter values (its own leakage is ``structure.leakage``, not the valve's).
    structure : what differs from the twin.
    seed : seed of the pressure sensors' noise.
    substeps : Runge-Kutta steps per control period.
    """

    def __init__(
        self, params: PlantParameters, structure: Structure, seed: int = 0, substeps: int = 4
    ) -> None:
        self.params = dataclasses.replace(
            params, valve=dataclasses.replace(params.valve, leakage=structure.leakage)
        )
        self.structure = structure
        self.rng = np.random.default_rng(seed)
        self.period = params.simulation.control_period
        self.h = self.period / substeps
        self.substeps = substeps
        self.time = 0.0
        self.state = np.zeros(8)
        m = params.mechanics
        self._gravity = (0.5 * m.rocker_mass * m.lever_length + m.rod_mass * m.mount_height) * m.gravity
        self.voltages = (params.valve.closed_voltage, params.valve.closed_voltage)

    # -- kinematics z = l tan(phi) --------------------------------------------------------------------------

    def z_of(self, phi: float) -> float:
        """Carriage position, m."""
        return self.params.mechanics.lever_length * math.tan(phi)

    def phi_of(self, z: float) -> float:
        """Rocker angle of a carriage position, rad."""
        return math.atan(z / self.params.mechanics.lever_length)

    # -- forces ---------------------------------------------------------------------------------------------

    def muscle_forces(
        self, phi: float, p_l: float, p_r: float, y_l: float, y_r: float
    ) -> tuple[float, float]:
        """Tension of each muscle, N: eq. (7) times s_F times the Dahl factor, never pushing."""
        p = self.params
        s_f, h = p.muscle.force_scale, self.structure.hysteresis
        out = []
        for left, pa, y in ((True, p_l, y_l), (False, p_r, y_r)):
            dl = pm.contraction(p, phi, left)
            out.append(max(0.0, s_f * pm.force(p, dl, pa) * (1.0 - h * y)))
        return out[0], out[1]

    def equilibrium(self, z: float, p_mean: float) -> tuple[float, float]:
        """Pressures (p_l, p_r) with mean ``p_mean`` that hold the plant at rest at ``z`` (no friction)."""
        phi = self.phi_of(z)
        p = self.params
        r = [pm.contraction_rate(p, phi, left) for left in (True, False)]

        def torque(dp: float) -> float:
            f_l, f_r = self.muscle_forces(phi, p_mean + dp, p_mean - dp, 0.0, 0.0)
            return f_l * r[0] + f_r * r[1] + self._gravity * math.sin(phi)

        lo, hi = -(p_mean - 1.0e5), p.supply.supply_pressure - p_mean
        t_lo = torque(lo)
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            t_mid = torque(mid)
            if (t_mid > 0.0) == (t_lo > 0.0):
                lo, t_lo = mid, t_mid
            else:
                hi = mid
        dp = 0.5 * (lo + hi)
        return p_mean + dp, p_mean - dp

    def derivative(self, s: np.ndarray, v_l: float, v_r: float) -> np.ndarray:
        """d/dt of the state at the held valve voltages."""
        phi, w, p_l, p_r, x_l, x_r, y_l, y_r = s.tolist()
        p, st = self.params, self.structure
        m, fr = p.mechanics, p.friction
        lever = m.lever_length
        t = math.tan(phi)
        sec2 = 1.0 + t * t
        r_l, r_r = pm.contraction_rate(p, phi, True), pm.contraction_rate(p, phi, False)
        f_l, f_r = self.muscle_forces(phi, p_l, p_r, y_l, y_r)
        tau = f_l * r_l + f_r * r_r
        # eq. (1): J(phi) = m_C l^2 (1 + tan^2)^2 + J_R + m_A l_A^2, k = 2 m_C l^2 (1 + tan^2)^2 tan phi_dot^2
        #          - (m_R / 2 l + m_A l_A) g sin(phi); tau_U: the guideways' and the pivot's friction
        j = m.carriage_mass * lever**2 * sec2**2 + m.rocker_inertia + m.rod_mass * m.mount_height**2
        k = 2.0 * m.carriage_mass * lever**2 * sec2**2 * t * w * w - self._gravity * math.sin(phi)
        dz_dphi = lever * sec2
        z_dot = dz_dphi * w
        f_c = fr.carriage_coulomb * _sgn_smooth(z_dot, st.friction_velocity) + fr.carriage_viscous * z_dot
        tau_u = f_c * dz_dphi + fr.pivot_coulomb * _sgn_smooth(w, st.pivot_rate)
        w_dot = (tau - tau_u - k) / j
        rl_t = p.supply.gas_constant * p.supply.temperature
        dp_l = pm.pressure_rate(p, phi, w, p_l, rl_t * pm.valve_mass_flow(p, x_l, p_l), True)
        dp_r = pm.pressure_rate(p, phi, w, p_r, rl_t * pm.valve_mass_flow(p, x_r, p_r), False)
        lag = st.valve_lag_s
        out = [w, w_dot, dp_l, dp_r, (v_l - x_l) / lag, (v_r - x_r) / lag]
        for y, r in ((y_l, r_l), (y_r, r_r)):
            rate = r * w  # d(dl)/dt
            out.append(rate / st.hysteresis_length * (1.0 - y * math.copysign(1.0, rate)))
        return np.array(out)

    # -- the rig's interface --------------------------------------------------------------------------------

    def reset(self, z: float, p_left: float, p_right: float) -> None:
        """Put the plant at rest at ``z`` with these pressures, valves closed, hysteresis states 0."""
        v0 = self.params.valve.closed_voltage
        self.state = np.array([self.phi_of(z), 0.0, p_left, p_right, v0, v0, 0.0, 0.0])
        self.time = 0.0

    def sensors(self) -> SensorReading:
        """Read the encoder (quantised) and the pressure sensors (noisy) now."""
        sen = self.params.sensors
        z = self.z_of(self.state[0])
        if sen.encoder_resolution > 0.0:
            z = sen.encoder_resolution * round(z / sen.encoder_resolution)
        noise = sen.pressure_noise * self.rng.standard_normal(2)
        return SensorReading(
            t=self.time,
            z=float(z),
            p_left=float(self.state[2] + noise[0] + sen.pressure_offset),
            p_right=float(self.state[3] + noise[1] + sen.pressure_offset),
        )

    def step(self, v_left: float, v_right: float) -> None:
        """Advance one control period with the voltages held (classical Runge-Kutta, fixed step).

        Raises
        ------
        RuntimeError
            The carriage beyond its end stops, a non-finite state, or a pressure outside the supply range.
        """
        h, s = self.h, self.state
        for _ in range(self.substeps):
            k1 = self.derivative(s, v_left, v_right)
            k2 = self.derivative(s + 0.5 * h * k1, v_left, v_right)
            k3 = self.derivative(s + 0.5 * h * k2, v_left, v_right)
            k4 = self.derivative(s + h * k3, v_left, v_right)
            s = s + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            s[6:] = np.clip(s[6:], -1.0, 1.0)
        self.state = s
        self.time = round(self.time + self.period, 12)
        z = self.z_of(s[0])
        if not (np.all(np.isfinite(s)) and abs(z) < self.params.mechanics.end_stop):
            raise RuntimeError(f"t = {self.time:.4f} s: the plant left its range (z = {z:.4g} m)")


def record(
    params: PlantParameters,
    structure: Structure,
    scenario: str = "identification",
    duration_s: float | None = None,
    seed: int = 0,
    model_file: str | None = None,
) -> dict[str, np.ndarray]:
    """Close the plant with the project's controller on a built-in scenario; return the run's series.

    Parameters
    ----------
    params, structure : the plant.
    scenario : the built-in scenario (its trajectory and controller settings).
    duration_s : simulated time (None: the scenario's).
    seed : the pressure sensors' noise seed.
    model_file : a partial parameter file for the controller's model (``identified.toml``); None: the default.

    Returns
    -------
    dict
        ``t_s``, ``valve_left_v``, ``valve_right_v``, ``z_m`` / ``p_left_pa`` / ``p_right_pa`` (what the
        sensors read), ``z_true_m``, ``z_ref_m``, ``p_mean_pa`` (true) and ``p_mean_ref_pa``: the recording
        columns of ``identify dynamics`` (:func:`recording`) and the columns of
        :func:`pam_axis.scenarios.outputs.metrics.compute_metrics` (:func:`metrics`).
    """
    from pam_axis.control.methods import make_controller
    from pam_axis.scenarios.closed_loop.runner import prepare
    from pam_axis.scenarios.schema.scenario import ParameterFiles, load_builtin

    files = ParameterFiles(controller_model=model_file) if model_file else ParameterFiles()
    sc = load_builtin(scenario, files)
    if duration_s is not None:
        sc = sc.with_overrides(duration_s=duration_s)
    prepared = prepare(sc)
    controller = make_controller(prepared.config, prepared.reference, prepared.model)
    plant = PaperPlant(params, structure, seed=seed)
    start = prepared.reference.at(0.0)
    plant.reset(start.z, *plant.equilibrium(start.z, start.p_mean))
    n = round(prepared.scenario.duration_s / plant.period)
    rows = np.full((n, 8), np.nan)
    for k in range(n):
        reading = plant.sensors()
        if k == 0:
            controller.reset(reading)
        v_l, v_r = (float(v) for v in controller.step(reading))
        s = plant.state
        rows[k] = (reading.t, v_l, v_r, reading.z, reading.p_left, reading.p_right, plant.z_of(s[0]),
                   0.5 * (s[2] + s[3]))  # fmt: skip
        plant.step(v_l, v_r)
    ref = prepared.reference.sample(rows[:, 0])
    names = (
        "t_s",
        "valve_left_v",
        "valve_right_v",
        "z_m",
        "p_left_pa",
        "p_right_pa",
        "z_true_m",
        "p_mean_pa",
    )
    out = {c: rows[:, i].copy() for i, c in enumerate(names)}
    out["z_ref_m"] = np.asarray(ref["z"], float)
    out["p_mean_ref_pa"] = np.asarray(ref["p_mean"], float)
    return out


def recording(series: dict[str, np.ndarray]) -> str:
    """Format a series of :func:`record` as the CSV text ``identify dynamics`` reads."""
    from pam_axis.twin.recording import RECORDING_COLUMNS, recording_to_csv

    return recording_to_csv({c: series[c] for c in RECORDING_COLUMNS})


def metrics(series: dict[str, np.ndarray]) -> dict[str, float | bool]:
    """Position and mean-pressure metrics of a run of :func:`record` (on the true carriage position)."""
    from pam_axis.scenarios.outputs.metrics import REQUIRED_COLUMNS, compute_metrics

    cols = dict(series)
    cols["z_m"] = series["z_true_m"]
    cols.setdefault("nmpc_time_s", np.full(len(series["t_s"]), np.nan))
    return compute_metrics({c: cols[c] for c in REQUIRED_COLUMNS})


#: Seeded plants with varied numbers: (parameter changes by ``table.key``, structure, noise seed).
def plants(count: int = 4, seed: int = 2026) -> list[tuple[PlantParameters, Structure, int]]:
    """``count`` independent plants drawn from a seeded generator: parameters and structure varied."""
    from pam_axis.twin.param_files import apply_tables

    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        tables = {
            "muscle": {
                "polytropic_exponent": float(rng.uniform(1.15, 1.35)),
                "force_scale": float(rng.uniform(0.9, 1.08)),
            },
            "valve": {
                "sonic_conductance": float(2.75e-8 * rng.uniform(0.85, 1.15)),
                "critical_ratio": float(rng.uniform(0.25, 0.42)),
            },
            "friction": {
                "carriage_coulomb": float(rng.uniform(8.0, 40.0)),
                "carriage_viscous": float(rng.uniform(10.0, 60.0)),
                "pivot_coulomb": float(rng.uniform(0.05, 0.4)),
            },
            "mechanics": {"carriage_mass": float(rng.uniform(14.0, 30.0))},
        }
        structure = Structure(
            hysteresis=float(rng.uniform(0.01, 0.03)),
            hysteresis_length=float(rng.uniform(0.5e-3, 2e-3)),
            valve_lag_s=float(rng.uniform(2e-3, 5e-3)),
            leakage=float(rng.uniform(0.002, 0.01)),
            friction_velocity=float(rng.uniform(0.005, 0.02)),
            pivot_rate=float(rng.uniform(0.005, 0.02)),
        )
        out.append((apply_tables(PlantParameters(), tables), structure, 100 + i))
    return out
