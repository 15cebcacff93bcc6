"""The series columns: one name per quantity, SI with the unit as suffix, and the column sets that use them.

A run's series (the ``series`` of :class:`pam_axis.scenarios.closed_loop.loop.LoopResult`, ``timeseries.csv``)
has the columns :data:`SERIES` in that order (true plant values); the metrics, the figure and the Rerun log
read subsets of them. A replay (``pam-axis replay``) reads :data:`REPLAY_INPUT` and writes
:data:`REPLAY_OUTPUT` (true plant values, then what the sensors read).
"""

from __future__ import annotations

T = "t_s"
Z = "z_m"
Z_DOT = "z_dot_m_s"
Z_REF = "z_ref_m"
PHI = "phi_rad"
PHI_DOT = "phi_dot_rad_s"
P_LEFT = "p_left_pa"
P_RIGHT = "p_right_pa"
P_MEAN = "p_mean_pa"
P_MEAN_REF = "p_mean_ref_pa"
VALVE_LEFT = "valve_left_v"
VALVE_RIGHT = "valve_right_v"
SPOOL_LEFT = "spool_left_v"
SPOOL_RIGHT = "spool_right_v"
FORCE_LEFT = "force_left_n"
FORCE_RIGHT = "force_right_n"
CONTRACTION_LEFT = "contraction_left_m"
CONTRACTION_RIGHT = "contraction_right_m"
TAU_U_HAT = "tau_u_hat_nm"
NMPC_TIME = "nmpc_time_s"
MASS_HAT = "carriage_mass_hat_kg"
Z_SENSOR = "z_sensor_m"
P_LEFT_SENSOR = "p_left_sensor_pa"
P_RIGHT_SENSOR = "p_right_sensor_pa"

#: The closed loop's series, in order.
SERIES = (
    T,
    Z,
    Z_REF,
    PHI,
    PHI_DOT,
    P_LEFT,
    P_RIGHT,
    P_MEAN,
    P_MEAN_REF,
    VALVE_LEFT,
    VALVE_RIGHT,
    FORCE_LEFT,
    FORCE_RIGHT,
    Z_SENSOR,
    P_LEFT_SENSOR,
    P_RIGHT_SENSOR,
    TAU_U_HAT,
    MASS_HAT,
    NMPC_TIME,
)
#: What ``pam-axis control`` records on a rig, in order: the controller's side of the loop (what it was given,
#: what it sent, its own estimates), no true plant value.
CONTROLLER_SIDE = (
    T,
    Z_REF,
    P_MEAN_REF,
    VALVE_LEFT,
    VALVE_RIGHT,
    Z_SENSOR,
    P_LEFT_SENSOR,
    P_RIGHT_SENSOR,
    TAU_U_HAT,
    MASS_HAT,
    NMPC_TIME,
)
#: The series columns that are not the true plant: the readings the controller was given (after faults).
SENSOR = (Z_SENSOR, P_LEFT_SENSOR, P_RIGHT_SENSOR)
#: What the tracking metrics read.
METRICS = (T, Z, Z_REF, P_MEAN, P_MEAN_REF, NMPC_TIME)
#: What the run figure reads.
FIGURE = (T, Z, Z_REF, P_MEAN, P_MEAN_REF)
#: What the Rerun log reads.
RERUN = (
    T,
    Z,
    Z_REF,
    PHI,
    P_LEFT,
    P_RIGHT,
    P_MEAN,
    P_MEAN_REF,
    VALVE_LEFT,
    VALVE_RIGHT,
    TAU_U_HAT,
    NMPC_TIME,
    FORCE_LEFT,
    FORCE_RIGHT,
)
#: What a replay input must have.
REPLAY_INPUT = (T, VALVE_LEFT, VALVE_RIGHT)
#: What a replay writes.
REPLAY_OUTPUT = (
    T,
    Z,
    Z_DOT,
    PHI,
    PHI_DOT,
    P_LEFT,
    P_RIGHT,
    FORCE_LEFT,
    FORCE_RIGHT,
    CONTRACTION_LEFT,
    CONTRACTION_RIGHT,
    VALVE_LEFT,
    VALVE_RIGHT,
    SPOOL_LEFT,
    SPOOL_RIGHT,
    Z_SENSOR,
    P_LEFT_SENSOR,
    P_RIGHT_SENSOR,
)
