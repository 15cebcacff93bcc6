"""The rig's sensors as the controller sees them.

- carriage position: incremental linear encoder with 10 um resolution: the true position rounded to the
  nearest count;
- muscle pressures: true absolute pressure + offset + Gaussian noise (5 mbar rms), drawn from a
  :class:`numpy.random.Generator` seeded explicitly, so that one seed gives identical readings.
"""

from __future__ import annotations

import math

import numpy as np

from pam_axis.errors import InputError
from pam_axis.twin.params import Sensors
from pam_axis.twin.readings import SensorReading


def quantise(value: float, resolution: float) -> float:
    """``value`` rounded to the nearest multiple of ``resolution`` (unchanged if the resolution is 0)."""
    if resolution == 0.0:
        return value
    return round(value / resolution) * resolution


#: Readings whose pressure noise is drawn at once.
_NOISE_BLOCK = 512


class SensorModel:
    """Encoder quantisation and seeded pressure noise.

    Parameters
    ----------
    sensors : Sensors
        The sensor parameters.
    seed : int, optional
        Seed of the noise generator.
    """

    def __init__(self, sensors: Sensors, seed: int = 0) -> None:
        self.resolution = sensors.encoder_resolution
        self.noise = sensors.pressure_noise
        self.offset = sensors.pressure_offset
        self._rng = np.random.default_rng(seed)
        self._drawn: list[float] = []
        self._next = 0

    def set_offset(self, offset: float) -> None:
        """Pressure sensor offset (both sensors), Pa.

        Parameters
        ----------
        offset : float
            The offset added to both readings, Pa.
        """
        if not math.isfinite(offset):
            raise InputError(f"pressure sensor offset must be finite, got {offset!r}")
        self.offset = float(offset)

    def read(self, t: float, z: float, p_left: float, p_right: float) -> SensorReading:
        """Read the true carriage position ``z`` (m) and pressures (Pa) at time ``t``.

        Parameters
        ----------
        t : float
            Time, s.
        z : float
            True carriage position, m.
        p_left, p_right : float
            True absolute muscle pressures, Pa.
        """
        if self.noise > 0.0:
            # Drawn in blocks: the same sequence as one draw of two per reading, without its per-call cost.
            i = self._next
            if i >= len(self._drawn):
                self._drawn = self._rng.normal(0.0, self.noise, 2 * _NOISE_BLOCK).tolist()
                i = 0
            n_left, n_right = self._drawn[i], self._drawn[i + 1]
            self._next = i + 2
        else:
            n_left = n_right = 0.0
        offset = self.offset
        return SensorReading(  # positional: a keyword call costs a frozen dataclass about twice as much
            t, quantise(z, self.resolution), p_left + offset + n_left, p_right + offset + n_right
        )
