"""The plant: the pneumatic-muscle axis as physics formulas and as a MuJoCo digital twin.

- :mod:`~pam_axis.twin.params` - the plant parameter set (frozen dataclasses, SI, unit and source per field);
- :mod:`~pam_axis.twin.physics` - the paper's formulas: kinematics (eq. 2-4), muscle force and volume (eq.
  5-7), pressure dynamics (eq. 6), ISO 6358 valve flow, spool, friction;
- :mod:`~pam_axis.twin.model` - the MJCF builder and the MuJoCo callbacks that make tendon actuators of the
  muscles;
- :mod:`~pam_axis.twin.plant` - :class:`~pam_axis.twin.plant.Twin`, the plant a controller is closed around;
- :mod:`~pam_axis.twin.sensors` / :mod:`~pam_axis.twin.readings` - what the rig's sensors report;
- :mod:`~pam_axis.twin.identification` - fitting the characteristics to a rig's bench data.

Data path: valve voltages -> spool -> valve mass flow -> muscle pressure (actuator state) -> tendon force ->
MuJoCo's closed chain (rocker, rods, carriage) -> sensor readings.

Examples
--------
>>> from pam_axis.twin import PlantParameters, Twin
>>> twin = Twin(PlantParameters())  # doctest: +SKIP
"""

from pam_axis._lazy import lazy_exports

_EXPORTS = {
    "PlantParameters": "params",
    "Mechanics": "params",
    "Muscle": "params",
    "Valve": "params",
    "Supply": "params",
    "Friction": "params",
    "Sensors": "params",
    "Simulation": "params",
    "Twin": "plant",
    "TwinError": "plant",
    "SensorReading": "readings",
    "TrueState": "readings",
    "SensorModel": "sensors",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
