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

from pam_axis.errors import InputError
from pam_axis.twin.params import PlantParameters
from pam_axis.twin.physics import kinematics
from pam_axis.twin.physics.muscle import dahl_step
from pam_axis.twin.physics.spool import Spool
from pam_axis.twin.plant import Twin
from pam_axis.twin.rollout import rollout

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
    positions : (W, M) the encoder's positions (m) of the M samples up to each window's start (the last is
        the start), the path that sets a Dahl hysteresis state at the start; None: the state starts at 0.
    """

    starts: np.ndarray
    history: np.ndarray
    voltages: np.ndarray
    positions: np.ndarray | None = None

    def __post_init__(self) -> None:
        w = self.starts.shape[0]
        if (
            self.starts.shape != (w, 4)
            or self.history.shape[::2] != (w, 2)
            or self.voltages.shape[::2] != (w, 2)
        ):
            raise InputError(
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
            WindowBatch(
                self.starts[a:b],
                self.history[a:b],
                self.voltages[a:b],
                None if self.positions is None else self.positions[a:b],
            )
            for a, b in itertools.pairwise(bounds.tolist())
            if b > a
        ]


def start_states(twin: Twin, batch: WindowBatch) -> np.ndarray:
    """Return the twin's physical states (W, nstate) at the starts of the windows of ``batch``.

    Carriage position and rate and the muscle pressures as measured; the spools where the H commands before
    the window put them (from rest at the first of them, advanced plant step by plant step with the twin's
    spool model; no plant motion is needed for that); with the Dahl hysteresis model and the batch's
    ``positions``, each muscle's Dahl state where the measured path before the window put it (from 0 at the
    first position, :func:`pam_axis.twin.physics.muscle.dahl_step` over each change of its contraction).
    """
    params = twin.params
    spools = (
        Spool(params.valve, params.simulation.timestep),
        Spool(params.valve, params.simulation.timestep),
    )
    substeps = twin.substeps
    dahl = None
    if params.muscle.hysteresis_model == "dahl" and batch.positions is not None:
        dahl = dahl_states(twin, batch.positions)
    states = []
    for w in range(len(batch)):
        z, z_dot, p_l, p_r = batch.starts[w].tolist()
        hist = batch.history[w]
        for spool, position in zip(spools, hist[0].tolist(), strict=True):
            spool.reset(position)
        for v_l, v_r in hist[1:].tolist():
            for _ in range(substeps):
                spools[0].advance(v_l)
                spools[1].advance(v_r)
        (x_l, r_l), (x_r, r_r) = ((s.position, s.velocity) for s in spools)
        hysteresis = None if dahl is None else (float(dahl[w, 0]), float(dahl[w, 1]))
        twin.reset(z, p_l, p_r, z_dot=z_dot, spools=((x_l, r_l), (x_r, r_r)), hysteresis=hysteresis)
        states.append(twin.physics_state())
    return np.stack(states)


def dahl_states(twin: Twin, positions: np.ndarray) -> np.ndarray:
    """Return the Dahl states (W, 2) (left, right) after each carriage path ``positions`` (W, M), from 0."""
    lever, length = twin.params.mechanics.lever_length, twin.params.muscle.hysteresis_length
    values, index = np.unique(positions, return_inverse=True)
    dl = np.array([twin.contractions(kinematics.rocker_angle(float(z), lever)) for z in values.tolist()])
    steps = np.diff(dl[index.reshape(positions.shape)], axis=1)  # (W, M - 1, 2)
    out = np.zeros((positions.shape[0], 2))
    for w in range(positions.shape[0]):
        moved = steps[w][np.any(steps[w] != 0.0, axis=1)].tolist()
        for side in (0, 1):
            y = 0.0
            for step in moved:
                y = dahl_step(y, step[side], length)
            out[w, side] = y
    return out


def simulate_windows(params: PlantParameters, batch: WindowBatch) -> np.ndarray:
    """Predictions (W, N, 3) of the twin with ``params`` over every window of ``batch``.

    Column order :data:`WINDOW_OUTPUTS`. All windows run as one batched rollout
    (:func:`pam_axis.twin.rollout.rollout`, on the calling thread: the sweep engines parallelise over
    pieces of the batch). A window whose carriage reaches an end stop or whose state becomes non-finite
    holds its last state before that from then on (as :meth:`pam_axis.twin.plant.Twin.step` would have
    stopped there): a large but finite prediction error.
    """
    twin = Twin(params)
    x0 = start_states(twin, batch)
    result = rollout(twin, x0, batch.voltages, nthread=1)
    out = np.stack([result.z, result.p_left, result.p_right], axis=-1)
    stop = params.mechanics.end_stop
    bad = ~np.isfinite(out).all(axis=-1) | ~(np.abs(result.z) < stop)
    for w in np.flatnonzero(bad.any(axis=1)).tolist():
        j = int(np.argmax(bad[w]))
        out[w, j:] = out[w, j - 1] if j > 0 else batch.starts[w, [0, 2, 3]]
    return out


def simulate_parameter_sets(param_sets: Sequence[PlantParameters], batch: WindowBatch) -> np.ndarray:
    """:func:`simulate_windows` for each parameter set: (P, W, N, 3). A task for the sweep engines."""
    return np.stack([simulate_windows(p, batch) for p in param_sets])
