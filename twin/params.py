"""The plant's parameter set, in one place.

Every value is SI, carries its unit and its provenance, and is validated on construction. The paper gives the
structure of the model but almost no numbers; the numbers are from the paper, from public FESTO DMSP-20 and
MPYE data, or engineering estimates (EST) checked for consistency with the results the paper reports.
``docs/parameters.md`` documents every number with its source and the reasoning behind each estimate.

Each concept is a frozen dataclass. Fields are declared with :func:`param` (:func:`pam_axis.fields.declare`),
which records the unit, the source and the accepted range; ``_Validated.__post_init__`` checks every field
against its declaration (:func:`pam_axis.fields.check_fields`) and raises a ``ValueError``
(:class:`pam_axis.errors.InputError`) that names the field, the bad value and the accepted range. Variations
are applied with :func:`dataclasses.replace` so that the nominal set is never mutated and a reset is exact.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from pam_axis.errors import InputError
from pam_axis.fields import Style, check_fields, declare, field_spec
from pam_axis.validation import Bounds

#: Standard atmosphere used to convert the datasheet's gauge pressures, Pa.
ATMOSPHERE_PA = 1.0e5
BAR = 1.0e5


def param(
    default: Any,
    unit: str,
    source: str,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    doc: str = "",
    optional: bool = False,
    fit: tuple[float, float] | None = None,
    fit_source: str = "",
) -> Any:
    """Declare a parameter field with its unit, provenance and accepted closed (or left-open) range.

    A thin form of :func:`pam_axis.fields.declare`: a number, or a vector of numbers if the default is one;
    ``optional``: ``None`` (not given) is accepted too. ``fit`` is the range a physical rig's value plausibly
    lies in where the accepted range is wider (what ``identify dynamics`` searches), ``fit_source`` where it
    comes from (``docs/parameters.md``, fit ranges).
    """
    kind = "floats" if isinstance(default, list | tuple) else "float"
    return declare(
        default,
        kind,
        Bounds(lo, hi, lo_open=lo_open, unit=unit),
        source=source,
        doc=doc,
        optional=optional,
        fit_range=fit,
        fit_source=fit_source,
    )


def choice(default: str, choices: tuple[str, ...], source: str, doc: str = "") -> Any:
    """Declare a parameter field that names one of ``choices`` (a structure of the plant model; unit "-")."""
    return declare(default, "str", Bounds(choices=choices, unit="-"), source=source, doc=doc)


#: How the plant's concepts report a bad value: ``Mechanics.carriage_mass = -1.0 kg is out of range: ...``;
#: the values are kept as given, and a vector is a tuple.
PLANT_STYLE = Style(show_unit=True, store=False, sequences=(tuple,))


class _Validated:
    """Mixin: validate every field against its declaration (:func:`param`)."""

    def __post_init__(self) -> None:
        check_fields(self, f"{type(self).__name__}.", PLANT_STYLE)
        self._check()

    def _check(self) -> None:
        """Cross-field checks; overridden where a concept has them."""


# ----------------------------------------------------------------------------------------------------
# Force maps of the DMSP-20, eq. (7), in relative contraction kappa and gauge pressure in bar.
# ----------------------------------------------------------------------------------------------------

#: Fit A: FESTO datasheet curves, 39 points, rms 7 N. The identified model (the controller's).
FORCE_MAP_DATASHEET = {
    "alpha": (253.505, -526.100, -2148.317, 5024.233),
    "beta": (4.857, 6533.02, -61804.95, 254147.5, -374344.1),
}
#: Fit B: measured map of a DMSP-20-300 (Martens & Boblan, Actuators 2017, 6(4):33), rms 2.8 N.
FORCE_MAP_MEASURED = {
    "alpha": (276.758, -1117.272, 1952.611, -4480.471),
    "beta": (2.526, 9572.35, -103092.0, 454327.0, -690984.0),
}
FORCE_MAPS = {"datasheet": FORCE_MAP_DATASHEET, "measured": FORCE_MAP_MEASURED}

#: The muscle force hysteresis models (``Muscle.hysteresis_model``): memoryless in the contraction rate, or
#: the rate-independent Dahl model with a state per muscle.
HYSTERESIS_MODELS = ("rate", "dahl")
#: The valve spool lags (``Valve.spool_model``).
SPOOL_MODELS = ("second_order", "first_order")


@dataclass(frozen=True)
class Mechanics(_Validated):
    """Rigid-body parameters of carriage, rocker and lateral connecting rods (paper, Fig. 2 and eq. 1)."""

    carriage_mass: float = param(
        18.0,
        "kg",
        "paper",
        0.0,
        500.0,
        lo_open=True,
        doc="m_C",
        fit=(2.0, 120.0),
        fit_source="an empty carriage plate to the heaviest load a pair of DMSP-20 moves at 1 m/s^2",
    )
    lever_length: float = param(
        0.75, "m", "EST: phi(+-0.33 m) = +-23.75 deg", 0.1, 5.0, doc="l, pivot to carriage guide at z_C = 0"
    )
    rocker_mass: float = param(3.0, "kg", "EST: aluminium profile + head bearing", 0.0, 100.0, lo_open=True)
    rocker_inertia: float = param(
        0.75,
        "kg m^2",
        "EST: about m_R l^2 / 3 + head bearing",
        0.0,
        100.0,
        lo_open=True,
        doc="J_R about pivot",
    )
    rod_mass: float = param(1.0, "kg", "EST", 0.0, 100.0, doc="m_A, lateral connecting rods lumped at l_A")
    mount_height: float = param(
        0.14, "m", "EST: transmission l / l_A = 5.4", 0.01, 2.0, doc="l_A, muscle mounts on the rocker"
    )
    rocker_mount_offset: float = param(
        0.06, "m", "EST", 0.0, 1.0, doc="b, lateral offset of the rocker mounts"
    )
    rest_contraction: float = param(
        0.10, "1", "EST: muscles horizontal at phi = 0", 0.0, 0.25, doc="kappa_0, contraction at phi = 0"
    )
    workspace: float = param(0.33, "m", "paper", 0.0, 2.0, lo_open=True, doc="task workspace +-z")
    end_stop: float = param(0.40, "m", "EST", 0.0, 2.0, lo_open=True, doc="carriage end stops +-z")
    gravity: float = param(9.81, "m/s^2", "standard", 0.0, 20.0)

    @property
    def rocker_com(self) -> float:
        """s_R = l / 2, the rocker's centre of gravity (eq. 1 uses m_R / 2 * l), m."""
        return 0.5 * self.lever_length

    def _check(self) -> None:
        if self.workspace > self.end_stop:
            raise InputError(
                f"Mechanics.workspace = {self.workspace} m must lie inside the end stops ({self.end_stop} m)"
            )
        com = self.rocker_com
        if self.rocker_inertia < self.rocker_mass * com * com:
            raise InputError(
                f"Mechanics.rocker_inertia = {self.rocker_inertia} kg m^2 is below m_R s_R^2 = "
                f"{self.rocker_mass * com * com:.4g} kg m^2 (no rigid body has that)"
            )


@dataclass(frozen=True)
class Muscle(_Validated):
    """FESTO DMSP-20 pneumatic muscle: force map eq. (7), volume eq. (5), thermodynamics eq. (6)."""

    length: float = param(0.80, "m", "EST: DMSP-20-800N", 0.05, 5.0, doc="l_M, uncontracted length")
    max_contraction: float = param(0.25, "1", "paper, FESTO", 0.0, 0.25, lo_open=True)
    max_force: float = param(
        1500.0, "N", "FESTO datasheet: 6 bar gauge, 0 % contraction", 0.0, 1e5, lo_open=True
    )
    force_alpha: tuple[float, ...] = param(
        FORCE_MAP_DATASHEET["alpha"], "N/bar", "fit A, FESTO datasheet", doc="alpha_m in kappa, p gauge [bar]"
    )
    force_beta: tuple[float, ...] = param(
        FORCE_MAP_DATASHEET["beta"], "N", "fit A, FESTO datasheet", doc="beta_n in kappa"
    )
    force_scale: float = param(
        1.0,
        "1",
        "nominal: the map as fitted",
        0.5,
        1.5,
        doc="s_F: eq. (7) force times s_F (a rig's muscles against the map)",
        fit=(0.6, 1.4),
        fit_source="muscles of one type differ by up to about 20 % in force; margin for an aged muscle",
    )
    volume_a: tuple[float, ...] = param(
        (2.7080e-4, 2.5903e-3, -4.5457e-3, -1.3762e-3),
        "m^3/m^j",
        "EST: consistent with fit A by virtual work, 20 cm^3 dead volume",
        doc="a_j of eq. (5) in dl [m]",
    )
    volume_b0: float = param(0.99, "1", "EST", 0.0, 10.0, lo_open=True, doc="b_0 of eq. (5)")
    volume_b1: float = param(1.0e-7, "1/Pa", "EST", 0.0, 1e-5, doc="b_1 of eq. (5), p absolute")
    polytropic_exponent: float = param(
        1.26,
        "1",
        "paper",
        1.0,
        1.4,
        doc="n",
        fit=(1.0, 1.4),
        fit_source="isothermal (1) to adiabatic (1.4 for air)",
    )
    hysteresis: float = param(
        0.03,
        "1",
        "EST: visco-elastic effect, +-3 % of the force",
        0.0,
        0.5,
        doc="plant only",
        fit=(0.0, 0.15),
        fit_source="PAM hysteresis papers measure 2 to 10 % of the force; margin",
    )
    hysteresis_rate: float = param(
        0.005,
        "m/s",
        "EST",
        0.0,
        1.0,
        lo_open=True,
        doc="contraction speed of the tanh smoothing (hysteresis_model 'rate'), plant only",
    )
    hysteresis_model: str = choice(
        "rate",
        HYSTERESIS_MODELS,
        "choice: the memoryless model",
        doc="'rate': H = 1 - h tanh(d(dl)/dt / v_h); 'dahl': H = 1 - h z, Dahl state z, plant only",
    )
    hysteresis_length: float = param(
        0.002,
        "m",
        "EST: the loop closes within a few mm of contraction",
        0.0,
        0.1,
        lo_open=True,
        doc="contraction over which the Dahl state saturates (hysteresis_model 'dahl'), plant only",
        fit=(2.0e-4, 0.02),
        fit_source="Dahl and Maxwell-slip models of PAMs close their loops within 1 to 10 mm of contraction",
    )

    def _check(self) -> None:
        if len(self.force_alpha) != 4 or len(self.force_beta) != 5:
            raise InputError(
                f"Muscle.force_alpha needs 4 and force_beta 5 coefficients, got "
                f"{len(self.force_alpha)} and {len(self.force_beta)}"
            )
        if len(self.volume_a) != 4:
            raise InputError(f"Muscle.volume_a needs 4 coefficients, got {len(self.volume_a)}")

    @classmethod
    def with_force_map(cls, name: str, **kwargs: Any) -> Muscle:
        """Build the muscle with a named force map: ``"datasheet"`` (fit A) or ``"measured"`` (fit B).

        Parameters
        ----------
        name : str
            ``"datasheet"`` or ``"measured"``.
        **kwargs : Any
            Further fields of the muscle, by name.
        """
        if name not in FORCE_MAPS:
            raise InputError(f"force_map = {name!r} is not one of {sorted(FORCE_MAPS)}")
        fm = FORCE_MAPS[name]
        return cls(force_alpha=fm["alpha"], force_beta=fm["beta"], **kwargs)


@dataclass(frozen=True)
class Supply(_Validated):
    """Compressed-air supply, exhaust and the gas (eq. 6)."""

    supply_pressure: float = param(7.0e5, "Pa", "paper: 7 bar absolute, held by accumulators", 1e5, 7e5)
    exhaust_pressure: float = param(1.0e5, "Pa", "paper: atmosphere", 1e5, 7e5)
    gas_constant: float = param(287.0, "J/(kg K)", "standard (R_L)", 0.0, 1e4, lo_open=True)
    temperature: float = param(
        293.15, "K", "paper: muscle at ambient temperature T_0", 0.0, 500.0, lo_open=True
    )

    def _check(self) -> None:
        if self.supply_pressure <= self.exhaust_pressure:
            raise InputError(
                f"Supply.supply_pressure = {self.supply_pressure} Pa must exceed the exhaust pressure "
                f"({self.exhaust_pressure} Pa)"
            )


@dataclass(frozen=True)
class Valve(_Validated):
    """FESTO MPYE-5-1/8-HF proportional valve, one per muscle, flow by ISO 6358."""

    sonic_conductance: float = param(
        2.75e-8,
        "m^3/(s Pa)",
        "EST from catalogue nominal flow (about 700 l/min)",
        0.0,
        1e-5,
        lo_open=True,
        fit=(3.0e-9, 1.2e-7),
        fit_source="FESTO MPYE sizes M5 to 3/8 (100 to 2000 l/min nominal flow), with a 50 % margin",
    )
    critical_ratio: float = param(
        0.30,
        "1",
        "EST: spool valves 0.25..0.4",
        0.0,
        0.99,
        fit=(0.05, 0.75),
        fit_source="ISO 6358 catalogue values of spool and poppet valves (0.1 to 0.6), with a margin",
    )
    reference_density: float = param(1.185, "kg/m^3", "ISO 6358 reference air", 0.0, 10.0, lo_open=True)
    reference_temperature: float = param(293.15, "K", "ISO 6358 reference", 0.0, 500.0, lo_open=True)
    closed_voltage: float = param(5.0, "V", "FESTO MPYE: closed at 5 V", 0.0, 10.0)
    max_voltage: float = param(10.0, "V", "FESTO MPYE: 0..10 V", 0.0, 24.0, lo_open=True)
    overlap: float = param(0.1, "V", "EST: spool overlap", 0.0, 1.0)
    leakage: float = param(
        0.01,
        "1",
        "EST: 1 % of C_max at 5 V, each port",
        0.0,
        0.2,
        fit=(0.0, 0.05),
        fit_source="a closed spool valve in use leaks below a few % of its nominal flow",
    )
    spool_frequency: float = param(
        90.0,
        "Hz",
        "EST: second-order spool",
        0.0,
        1e4,
        lo_open=True,
        fit=(10.0, 400.0),
        fit_source="FESTO MPYE datasheet: 65 to 125 Hz corner frequency by size; margin both sides",
    )
    spool_damping: float = param(0.7, "1", "EST", 0.0, 10.0, lo_open=True)
    spool_model: str = choice(
        "second_order",
        SPOOL_MODELS,
        "choice: the second-order spool",
        doc="'second_order' (spool_frequency, spool_damping) or 'first_order' (spool_time_constant)",
    )
    spool_time_constant: float = param(
        0.0025,
        "s",
        "EST: 2 zeta / omega of the default second-order spool",
        0.0,
        1.0,
        lo_open=True,
        doc="tau of the first-order spool lag (spool_model 'first_order')",
        fit=(5.0e-4, 0.02),
        fit_source="FESTO MPYE: 65 to 125 Hz corner frequency, tau 1.3 to 2.5 ms; margin for slower valves",
    )
    vent_sonic_conductance: float | None = param(
        None,
        "m^3/(s Pa)",
        "not given: the filling path's",
        0.0,
        1e-5,
        lo_open=True,
        optional=True,
        doc="C of the venting path (muscle to exhaust); None: sonic_conductance",
    )
    vent_critical_ratio: float | None = param(
        None,
        "1",
        "not given: the filling path's",
        0.0,
        0.99,
        optional=True,
        doc="b of the venting path; None: critical_ratio",
    )

    @property
    def vent_conductance(self) -> float:
        """The venting path's sonic conductance C_vent, m^3/(s Pa) (the filling path's if not given)."""
        c = self.vent_sonic_conductance
        return self.sonic_conductance if c is None else c

    @property
    def vent_ratio(self) -> float:
        """The venting path's critical pressure ratio b_vent (the filling path's if not given)."""
        b = self.vent_critical_ratio
        return self.critical_ratio if b is None else b

    def _check(self) -> None:
        if not 0.0 < self.closed_voltage < self.max_voltage:
            raise InputError(
                f"Valve.closed_voltage = {self.closed_voltage} V must lie inside 0..{self.max_voltage} V"
            )
        if self.overlap >= self.max_voltage - self.closed_voltage:
            raise InputError(f"Valve.overlap = {self.overlap} V leaves no stroke")


@dataclass(frozen=True)
class Friction(_Validated):
    """Friction of carriage and rocker pivot. The paper's controller model has none: the observer finds it."""

    carriage_coulomb: float = param(
        10.0,
        "N",
        "EST: roller guideways",
        0.0,
        1e4,
        fit=(0.0, 300.0),
        fit_source="roller to plain guideways under a 120 kg carriage (friction coefficient to 0.25)",
    )
    carriage_viscous: float = param(
        20.0,
        "N s/m",
        "EST",
        0.0,
        1e5,
        fit=(0.0, 1000.0),
        fit_source="1000 N at 1 m/s: two thirds of one muscle's maximum force, lost to the guideways",
    )
    carriage_smoothing: float = param(
        0.005,
        "m/s",
        "EST: tanh smoothing speed",
        0.0,
        1.0,
        lo_open=True,
        fit=(0.002, 0.05),
        fit_source="guideways whose friction builds up over 2 to 50 mm/s of the carriage's speed; below "
        "2 mm/s, 300 N of friction would be too steep a slope for the twin's 0.5 ms step",
    )
    carriage_stribeck: float = param(
        0.0,
        "N",
        "nominal: none (Coulomb only)",
        0.0,
        1e4,
        doc="F_s, the excess of the static friction over the Coulomb level (Stribeck term)",
        fit=(0.0, 200.0),
        fit_source="static friction of guideways up to about twice the kinetic level",
    )
    stribeck_velocity: float = param(
        0.02,
        "m/s",
        "EST: lubricated guideways (Armstrong-Helouvry et al. 1994), 4 v_eps",
        0.0,
        1.0,
        lo_open=True,
        doc="v_s, speed over which the static excess decays",
        fit=(1.0e-3, 0.1),
        fit_source="Armstrong-Helouvry 1994: Stribeck velocities 1e-3 to 1e-1 m/s",
    )
    pivot_coulomb: float = param(
        0.1,
        "N m",
        "EST",
        0.0,
        1e3,
        fit=(0.0, 5.0),
        fit_source="the rocker's ball bearings with their seals under the muscles' pull (friction torque)",
    )
    pivot_smoothing: float = param(0.005, "rad/s", "EST: tanh smoothing rate", 0.0, 1.0, lo_open=True)


@dataclass(frozen=True)
class Sensors(_Validated):
    """Encoder and pressure sensors of the rig."""

    encoder_resolution: float = param(1.0e-5, "m", "paper: 10 um linear incremental encoder", 0.0, 1e-2)
    pressure_noise: float = param(500.0, "Pa", "EST: piezo-resistive, 5 mbar rms", 0.0, 1e5)
    pressure_offset: float = param(0.0, "Pa", "EST: calibrated sensors", -1e5, 1e5)


@dataclass(frozen=True)
class Simulation(_Validated):
    """How the twin integrates."""

    timestep: float = param(
        5.0e-4,
        "s",
        "choice: 4 sub-steps per 2 ms period; meets the open-loop accuracy bars against the reduced model "
        "(mjcf/README.md)",
        1e-6,
        2e-3,
    )
    control_period: float = param(2.0e-3, "s", "paper: t_s = 2 ms", 1e-5, 1.0)

    def _check(self) -> None:
        ratio = self.control_period / self.timestep
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise InputError(
                f"Simulation.control_period = {self.control_period} s is not a whole number of "
                f"timesteps ({self.timestep} s)"
            )

    @property
    def substeps(self) -> int:
        """Plant steps per control period."""
        return round(self.control_period / self.timestep)


@dataclass(frozen=True)
class PlantParameters(_Validated):
    """The whole plant parameter set.

    Parameters
    ----------
    mechanics, muscle, supply, valve, friction, sensors, simulation
        The parameter classes (:class:`Mechanics`, :class:`Muscle`, ...); each defaults to its nominal set.
    """

    mechanics: Mechanics = field(default_factory=Mechanics)
    muscle: Muscle = field(default_factory=Muscle)
    supply: Supply = field(default_factory=Supply)
    valve: Valve = field(default_factory=Valve)
    friction: Friction = field(default_factory=Friction)
    sensors: Sensors = field(default_factory=Sensors)
    simulation: Simulation = field(default_factory=Simulation)

    @property
    def frame_mount_offset(self) -> float:
        """Frame-side mount offset a = b + l_M (1 - kappa_0): the muscles are horizontal at phi = 0, m."""
        m = self.mechanics
        return m.rocker_mount_offset + self.muscle.length * (1.0 - m.rest_contraction)

    def _check(self) -> None:
        if self.frame_mount_offset <= self.mechanics.rocker_mount_offset:
            raise InputError("PlantParameters: frame mounts must lie outside the rocker mounts")

    def with_carriage_mass(self, mass: float) -> PlantParameters:
        """Return the same plant with another carriage mass, kg.

        Parameters
        ----------
        mass : float
            The carriage mass, kg.
        """
        return dataclasses.replace(self, mechanics=dataclasses.replace(self.mechanics, carriage_mass=mass))

    def describe(self) -> dict[str, Any]:
        """Describe the parameter set as plain data: value (SI), unit, source and description per field."""
        return describe(self)


def describe(obj: Any) -> dict[str, Any]:
    """Nested plain-data description of a parameter dataclass (for ``pam-axis params --json``)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            out[f.name] = describe(value)
            continue
        spec = field_spec(f)
        entry: dict[str, Any] = {
            "value": list(value) if isinstance(value, tuple) else value,
            "unit": spec.unit if spec else "",
            "source": spec.source if spec else "",
        }
        if spec and spec.doc:
            entry["description"] = spec.doc
        out[f.name] = entry
    if isinstance(obj, PlantParameters):
        out["derived"] = {
            "frame_mount_offset": {
                "value": obj.frame_mount_offset,
                "unit": "m",
                "source": "derived: a = b + l_M (1 - kappa_0)",
            },
            "rocker_com": {"value": obj.mechanics.rocker_com, "unit": "m", "source": "derived: s_R = l / 2"},
        }
    return out
