"""The twin over short windows started from measured states: the simulation behind ``identify dynamics``.

A window starts at a recorded sample k from the measured state (carriage position and rate, the two muscle
pressures) with the valve spools where the commands of the samples before k put them, and runs the twin with
the recorded commands of samples k .. k + N - 1, one control period each. Its output after period j is the
true position and pressures at t_(k+j), to be compared with the readings of sample k + j.

:func:`simulate_windows` is the single entry point that maps (parameter set, batch of windows) to
predictions, shaped like a batched rollout (windows x steps x outputs); :func:`simulate_parameter_sets` runs
it for several parameter sets (a finite-difference Jacobian) and is what the sweep engines execute.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pam_axis.twin.params import PlantParameters
from pam_axis.twin.physics.spool import Spool
from pam_axis.twin.plant import Twin, TwinError

#: The outputs of a window, per step (SI).
WINDOW_OUTPUTS = ("z_m", "p_left_pa", "p_right_pa")


@dataclass(frozen=True)
class WindowBatch:
    """Windows to simulate (SI).

    Attributes
    ----------
    starts : (W, 4) start states: z (m), z_dot (m/s), p_left, p_right (Pa absolute).
    history : (W, H, 2) the commands (V) of the H periods before each window (the spools' past).
    voltages : (W, N, 2) the commands (V) of the N periods of each window, held one period each.
    """

    starts: np.ndarray
    history: np.ndarray
    voltages: np.ndarray

    def __post_init__(self) -> None:
        w = self.starts.shape[0]
        if (
            self.starts.shape != (w, 4)
            or self.history.shape[::2] != (w, 2)
            or self.voltages.shape[::2] != (w, 2)
        ):
            raise ValueError(
                f"inconsistent window batch: starts {self.starts.shape}, history {self.history.shape}, "
                f"voltages {self.voltages.shape}"
            )

    def __len__(self) -> int:
        return self.starts.shape[0]

    @property
    def steps(self) -> int:
        """N, periods per window."""
        return self.voltages.shape[1]

    def split(self, parts: int) -> list[WindowBatch]:
        """Split the batch into up to ``parts`` contiguous pieces of nearly equal size."""
        bounds = np.linspace(0, len(self), min(parts, len(self)) + 1).round().astype(int)
        return [
            WindowBatch(self.starts[a:b], self.history[a:b], self.voltages[a:b])
            for a, b in itertools.pairwise(bounds.tolist())
            if b > a
        ]


def simulate_windows(params: PlantParameters, batch: WindowBatch) -> np.ndarray:
    """Predictions (W, N, 3) of the twin with ``params`` over every window of ``batch``.

    Column order :data:`WINDOW_OUTPUTS`. A window in which the twin fails (past an end stop, non-finite)
    holds its last state from then on: a large but finite prediction error.
    """
    twin = Twin(params)
    out = np.empty((len(batch), batch.steps, len(WINDOW_OUTPUTS)))
    substeps = twin.substeps
    spools = (
        Spool(params.valve, params.simulation.timestep),
        Spool(params.valve, params.simulation.timestep),
    )
    with twin:
        for w in range(len(batch)):
            z, z_dot, p_l, p_r = batch.starts[w].tolist()
            hist = batch.history[w]
            for spool, position in zip(spools, hist[0].tolist(), strict=True):
                spool.reset(position)
            for v_l, v_r in hist[1:].tolist():  # the spools' recent past (no plant motion needed)
                for _ in range(substeps):
                    spools[0].advance(v_l)
                    spools[1].advance(v_r)
            twin.reset(
                z,
                p_l,
                p_r,
                z_dot=z_dot,
                spools=tuple((s.position, s.velocity) for s in spools),  # type: ignore[arg-type]
            )
            row = out[w]
            last = (z, p_l, p_r)
            for j, (v_l, v_r) in enumerate(batch.voltages[w].tolist()):
                try:
                    twin.step((v_l, v_r))
                except TwinError:
                    row[j:] = last
                    break
                last = twin.measured_state()
                row[j] = last
    return out


def simulate_parameter_sets(param_sets: Sequence[PlantParameters], batch: WindowBatch) -> np.ndarray:
    """:func:`simulate_windows` for each parameter set: (P, W, N, 3). A task for the sweep engines."""
    return np.stack([simulate_windows(p, batch) for p in param_sets])
