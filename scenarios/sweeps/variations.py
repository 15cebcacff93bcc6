"""Plant and controller variations for robustness sweeps.

A variation is a named, explicit operation applied relative to the nominal parameter set: the nominal
:class:`~pam_axis.twin.params.PlantParameters` is never mutated, every change goes through
:func:`dataclasses.replace`, so the nominal set (and a reset to it) is exact. Plant variations change only
the plant; the controller keeps its own nominal model (in particular the valve inverse keeps the nominal
conductance and critical ratio). Controller variations are returned as overrides of the controller
configuration.

The names are the keys a sweep spec uses (SI, unit-suffixed where a unit applies):

======================================  ==========  ====================================================
name                                    target      operation
======================================  ==========  ====================================================
``carriage_mass_kg``                    plant       set m_C (absolute), kg
``carriage_mass_add_kg``                plant       m_C <- m_C + value (a payload), kg
``force_map``                           plant       ``"datasheet"`` (fit A) or ``"measured"`` (fit B)
``force_map_scale``                     plant       every force-map coefficient alpha_m, beta_n times value
``hysteresis_scale``                    plant       force-hysteresis amplitude times value
``friction_scale``                      plant       carriage Coulomb + viscous and pivot friction times value
``valve_conductance_scale``             plant       sonic conductance C_max times value
``valve_critical_ratio_scale``          plant       critical pressure ratio b times value
``supply_pressure_bar``                 plant       absolute supply pressure, bar
``pressure_noise_scale``                plant       pressure-sensor noise rms times value
``pressure_sensor_offset_bar``          plant       pressure-sensor offset + value, bar
``observer``                            controller  disturbance observer on/off
``observer_gain_n_m_s``                 controller  observer gain h_1, N m s
``horizon_steps``                       controller  prediction horizon M, samples
``method``                              controller  ``"paper"`` or ``"rti"`` (the NMPC method)
``mass_estimation``                     controller  online carriage-mass estimate on/off
======================================  ==========  ====================================================
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from pam_axis.control.config import file_keys
from pam_axis.errors import InputError
from pam_axis.fields import FieldSpec, Style, check_field
from pam_axis.scenarios.schema.scenario import Scenario
from pam_axis.twin.params import BAR, FORCE_MAPS, PlantParameters
from pam_axis.validation import Bounds

Value = float | int | bool | str
#: How a variation reports a bad value; an integer may be written as a whole float (``75.0``).
VARIATION_STYLE = Style(whole_floats=True)


@dataclass(frozen=True)
class Variation:
    """One named variation: its type, accepted range and the operation that applies it.

    Attributes
    ----------
    name : str
        The key in a sweep spec and the column name in the results.
    kind : type
        ``float``, ``int``, ``bool`` or ``str``.
    target : str
        ``"plant"`` (changes :class:`~pam_axis.twin.params.PlantParameters`) or ``"controller"`` (an
        override of the controller).
    doc : str
        What the variation does, with its unit.
    lo, hi : float or None
        Accepted closed range of a number.
    lo_open, hi_open : bool
        Make the bound ``lo`` / ``hi`` open.
    choices : tuple of str
        Accepted values of a ``str`` variation.
    apply : callable or None
        ``apply(plant, value) -> plant`` for a plant variation.
    field : str
        The scenario's controller key a controller variation overrides (same name, same range).
    """

    name: str
    kind: type
    target: str
    doc: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] = ()
    apply: Callable[[PlantParameters, Any], PlantParameters] | None = None
    field: str = ""

    @property
    def bounds(self) -> Bounds:
        """The accepted values."""
        return Bounds(self.lo, self.hi, self.lo_open, self.hi_open, choices=self.choices)

    @property
    def spec(self) -> FieldSpec:
        """The variation's value as a field declaration (:mod:`pam_axis.fields`)."""
        return FieldSpec(self.kind.__name__, self.bounds, doc=self.doc)

    def check(self, value: Any) -> Value:
        """Return the value in this variation's type; ``ValueError`` naming the variation if not valid."""
        return check_field(self.name, value, self.spec, VARIATION_STYLE)

    def range_text(self) -> str:
        """Describe the accepted range in words, for error messages."""
        return "true or false" if self.kind is bool else self.bounds.text()


# ----------------------------------------------------------------------------------------------------------
# The operations, each relative to the parameter set it is given.
# ----------------------------------------------------------------------------------------------------------


def _replace(plant: PlantParameters, part: str, **changes: Any) -> PlantParameters:
    return dataclasses.replace(plant, **{part: dataclasses.replace(getattr(plant, part), **changes)})


def _set_mass(plant: PlantParameters, kg: float) -> PlantParameters:
    return plant.with_carriage_mass(kg)


def _add_mass(plant: PlantParameters, kg: float) -> PlantParameters:
    return plant.with_carriage_mass(plant.mechanics.carriage_mass + kg)


def _force_map(plant: PlantParameters, name: str) -> PlantParameters:
    fm = FORCE_MAPS[name]
    return _replace(plant, "muscle", force_alpha=tuple(fm["alpha"]), force_beta=tuple(fm["beta"]))


def _force_map_scale(plant: PlantParameters, k: float) -> PlantParameters:
    m = plant.muscle
    return _replace(
        plant,
        "muscle",
        force_alpha=tuple(k * a for a in m.force_alpha),
        force_beta=tuple(k * b for b in m.force_beta),
    )


def _hysteresis_scale(plant: PlantParameters, k: float) -> PlantParameters:
    return _replace(plant, "muscle", hysteresis=k * plant.muscle.hysteresis)


def _friction_scale(plant: PlantParameters, k: float) -> PlantParameters:
    f = plant.friction
    return _replace(
        plant,
        "friction",
        carriage_coulomb=k * f.carriage_coulomb,
        carriage_viscous=k * f.carriage_viscous,
        pivot_coulomb=k * f.pivot_coulomb,
    )


def _conductance_scale(plant: PlantParameters, k: float) -> PlantParameters:
    return _replace(plant, "valve", sonic_conductance=k * plant.valve.sonic_conductance)


def _critical_ratio_scale(plant: PlantParameters, k: float) -> PlantParameters:
    return _replace(plant, "valve", critical_ratio=k * plant.valve.critical_ratio)


def _supply_pressure(plant: PlantParameters, bar: float) -> PlantParameters:
    return _replace(plant, "supply", supply_pressure=bar * BAR)


def _noise_scale(plant: PlantParameters, k: float) -> PlantParameters:
    return _replace(plant, "sensors", pressure_noise=k * plant.sensors.pressure_noise)


def _offset_add(plant: PlantParameters, bar: float) -> PlantParameters:
    return _replace(plant, "sensors", pressure_offset=plant.sensors.pressure_offset + bar * BAR)


def _controller_variations() -> list[Variation]:
    """Declare the controller settings that sweeps may vary (from :class:`ControllerConfig`), in order.

    The ranges are those of the scenario's ``[controller]`` keys.
    """
    variations = []
    for k in sorted((k for k in file_keys() if k.sweep), key=lambda k: k.sweep):
        b = k.bounds
        doc = f"controller.{k.key}: {k.doc}" + (f", {b.unit}" if b.unit else "")
        kind = {"float": float, "int": int, "bool": bool, "str": str}[k.kind]
        variations.append(
            Variation(k.key, kind, "controller", doc, b.lo, b.hi, choices=tuple(b.choices or ()), field=k.key)
        )
    return variations


#: Every variation, in the order they are applied (a force-map switch before its scale).
VARIATIONS: dict[str, Variation] = {
    v.name: v
    for v in (
        Variation(
            "carriage_mass_kg",
            float,
            "plant",
            "carriage mass m_C, kg (absolute)",
            0.0,
            500.0,
            lo_open=True,
            apply=_set_mass,
        ),
        Variation(
            "carriage_mass_add_kg", float, "plant", "payload added to m_C, kg", -500.0, 500.0, apply=_add_mass
        ),
        Variation(
            "force_map",
            str,
            "plant",
            "plant force map: datasheet (fit A) or measured (fit B)",
            choices=tuple(sorted(FORCE_MAPS)),
            apply=_force_map,
        ),
        Variation(
            "force_map_scale",
            float,
            "plant",
            "factor on every force-map coefficient",
            0.0,
            10.0,
            lo_open=True,
            apply=_force_map_scale,
        ),
        Variation(
            "hysteresis_scale",
            float,
            "plant",
            "factor on the force-hysteresis amplitude",
            0.0,
            10.0,
            apply=_hysteresis_scale,
        ),
        Variation(
            "friction_scale",
            float,
            "plant",
            "factor on carriage and pivot friction",
            0.0,
            100.0,
            apply=_friction_scale,
        ),
        Variation(
            "valve_conductance_scale",
            float,
            "plant",
            "factor on the valves' sonic conductance (plant only)",
            0.0,
            10.0,
            lo_open=True,
            apply=_conductance_scale,
        ),
        Variation(
            "valve_critical_ratio_scale",
            float,
            "plant",
            "factor on the valves' critical pressure ratio (plant only)",
            0.0,
            3.0,
            apply=_critical_ratio_scale,
        ),
        Variation(
            "supply_pressure_bar",
            float,
            "plant",
            "absolute supply pressure, bar",
            1.0,
            7.0,
            lo_open=True,
            apply=_supply_pressure,
        ),
        Variation(
            "pressure_noise_scale",
            float,
            "plant",
            "factor on the pressure-sensor noise rms",
            0.0,
            100.0,
            apply=_noise_scale,
        ),
        Variation(
            "pressure_sensor_offset_bar",
            float,
            "plant",
            "added pressure-sensor offset, bar",
            -1.0,
            1.0,
            apply=_offset_add,
        ),
        *_controller_variations(),
    )
}

#: Pairs that set the same quantity two ways.
EXCLUSIVE = (("carriage_mass_kg", "carriage_mass_add_kg"),)


def lookup(name: str) -> Variation:
    """Return the variation called ``name``; ``ValueError`` listing the known names if there is none."""
    try:
        return VARIATIONS[name]
    except KeyError:
        raise InputError(f"unknown variation {name!r}; known: {', '.join(VARIATIONS)}") from None


def check_values(values: Mapping[str, Any]) -> dict[str, Value]:
    """Return a validated, typed copy of ``{name: value}``.

    ``ValueError`` on an unknown name, a bad value or a clash of exclusive variations.
    """
    out = {name: lookup(name).check(value) for name, value in values.items()}
    for a, b in EXCLUSIVE:
        if a in out and b in out:
            raise InputError(f"{a} and {b} set the same quantity: use one of them")
    return out


@dataclass(frozen=True)
class Applied:
    """A set of variations applied to the nominal plant.

    Attributes
    ----------
    plant : PlantParameters
        The varied plant.
    controller : dict
        Overrides of the scenario's ``[controller]`` keys (name -> value).
    """

    plant: PlantParameters
    controller: dict[str, Value]


def apply_variations(values: Mapping[str, Any], nominal: PlantParameters | None = None) -> Applied:
    """Apply ``{name: value}`` to ``nominal`` (default: the nominal plant) in the order of :data:`VARIATIONS`.

    Raises
    ------
    ValueError
        For an unknown variation, a bad value, or a varied plant that fails the parameter set's validation
        (the message names the variation).
    """
    checked = check_values(values)
    plant = PlantParameters() if nominal is None else nominal
    controller: dict[str, Value] = {}
    for name, var in VARIATIONS.items():
        if name not in checked:
            continue
        value = checked[name]
        if var.target == "controller":
            controller[var.field] = value
            continue
        assert var.apply is not None
        try:
            plant = var.apply(plant, value)
        except ValueError as exc:
            raise InputError(f"{name} = {value!r} gives an invalid plant: {exc}") from None
    return Applied(plant=plant, controller=controller)


def apply_controller(scenario: Scenario, overrides: Mapping[str, Value]) -> Scenario:
    """Override the scenario's ``[controller]`` keys (checked again by the scenario itself)."""
    if not overrides:
        return scenario
    return dataclasses.replace(scenario, controller=dataclasses.replace(scenario.controller, **overrides))
