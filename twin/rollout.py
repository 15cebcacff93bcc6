"""Batched open-loop simulation: many valve-voltage sequences and plants at once, on several threads.

For identification windows, replays and sensitivity studies: the twin driven by given voltages (no
controller), from given initial states, through :func:`mujoco.rollout.rollout` with the compiled callbacks
(:mod:`pam_axis.twin.actuators.native`: no GIL, so the trajectories run on native threads in parallel)::

    plants = [Twin(p) for p in parameter_sets]           # one model per plant (or a single twin for all)
    x0 = plants[0].physics_state()                        # after a reset; or one row per trajectory
    out = rollout(plants, x0, voltages, nthread=2)        # voltages: (trajectories, periods, 2), V
    out.z[i, k]                                           # carriage position at the end of period k, m

Each control period holds its voltages over ``Simulation.substeps`` plant steps, exactly as
:meth:`pam_axis.twin.plant.Twin.step` does (same clipping to the valve range, same callbacks): a rollout
gives the states of sequential ``Twin.step`` calls. Unlike ``Twin.step`` it does not stop at a fault; a
trajectory whose state became non-finite is flagged in ``RolloutResult.finite``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import mujoco.rollout
import numpy as np

from pam_axis.errors import InputError
from pam_axis.twin.actuators import block, callbacks
from pam_axis.twin.plant import STATE_SPEC, Twin


@dataclass
class RolloutResult:
    """States at the end of every control period (arrays of shape (trajectories, periods), SI).

    Attributes
    ----------
    t : sim time, s.
    z, phi, phi_dot : carriage position (m), rocker angle (rad) and rate (rad/s).
    p_left, p_right : absolute muscle pressures, Pa.
    spool_left, spool_right : valve spool positions, V.
    state : the full MuJoCo states (``mjSTATE_FULLPHYSICS``), (trajectories, periods, nstate): the
        initial state of a further rollout or of :meth:`pam_axis.twin.plant.Twin.set_physics_state`.
    finite : (trajectories,) True where the whole trajectory stayed finite.
    """

    t: np.ndarray
    z: np.ndarray
    phi: np.ndarray
    phi_dot: np.ndarray
    p_left: np.ndarray
    p_right: np.ndarray
    spool_left: np.ndarray
    spool_right: np.ndarray
    state: np.ndarray
    finite: np.ndarray


def default_threads() -> int:
    """One thread per core available to this process."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # pragma: no cover - platforms without sched_getaffinity
        return max(os.cpu_count() or 1, 1)


def rollout(
    twins: Twin | Sequence[Twin],
    initial_state: np.ndarray,
    voltages: np.ndarray,
    *,
    nthread: int | None = None,
) -> RolloutResult:
    """Simulate open-loop trajectories of the twin(s) under held valve voltages, in parallel.

    Parameters
    ----------
    twins : one twin for every trajectory, or a single twin for all (its model and parameters are used; its
        own data is not touched). Their models must have the same structure (any parameter values).
    initial_state : ``mjSTATE_FULLPHYSICS`` state(s), (nstate,) or (trajectories, nstate), e.g.
        :meth:`pam_axis.twin.plant.Twin.physics_state` after :meth:`pam_axis.twin.plant.Twin.reset`.
    voltages : valve voltages (left, right) per control period, V: (periods, 2) for every trajectory or
        (trajectories, periods, 2); clipped to the valve range like :meth:`pam_axis.twin.plant.Twin.step`.
    nthread : native threads (default: one per core; 1 runs on the calling thread's pool of one).

    Raises
    ------
    InputError
        On inconsistent shapes, non-finite inputs, or twins of different structure or plant step.
    """
    twin_list = [twins] if isinstance(twins, Twin) else list(twins)
    if not twin_list:
        raise InputError("rollout needs at least one twin")
    v = np.asarray(voltages, dtype=float)
    if v.ndim == 2:
        v = v[None]
    if v.ndim != 3 or v.shape[2] != 2 or v.shape[1] < 1:
        raise InputError(
            f"voltages must have the shape (periods, 2) or (trajectories, periods, 2), got {v.shape}"
        )
    x0 = np.asarray(initial_state, dtype=float)
    if x0.ndim == 1:
        x0 = x0[None]
    first = twin_list[0]
    nstate = mujoco.mj_stateSize(first.model, STATE_SPEC)
    if x0.ndim != 2 or x0.shape[1] != nstate:
        raise InputError(f"initial_state must have {nstate} entries per trajectory, got shape {x0.shape}")
    nbatch = max(len(twin_list), v.shape[0], x0.shape[0])
    for name, size in (("twins", len(twin_list)), ("voltages", v.shape[0]), ("initial_state", x0.shape[0])):
        if size not in (1, nbatch):
            raise InputError(f"{name} gives {size} trajectories, others {nbatch}")
    if not (np.isfinite(v).all() and np.isfinite(x0).all()):
        raise InputError("voltages and initial states must be finite")
    substeps = first.substeps
    for tw in twin_list[1:]:
        if tw.substeps != substeps or tw.model.opt.timestep != first.model.opt.timestep:
            raise InputError("all twins of a rollout need the same plant step and control period")
        if (tw.model.nq, tw.model.nv, tw.model.na, tw.model.nu) != (
            first.model.nq,
            first.model.nv,
            first.model.na,
            first.model.nu,
        ):
            raise InputError("all twins of a rollout need models of the same structure")
    periods = v.shape[1]
    vmax = np.array([tw.params.valve.max_voltage for tw in twin_list])[:, None, None]
    v = np.clip(np.broadcast_to(v, (nbatch, periods, 2)), 0.0, np.broadcast_to(vmax, (nbatch, 1, 1)))
    ids = first._act_ids
    control = np.zeros((nbatch, periods, first.model.nu))
    control[:, :, ids[0]] = v[:, :, 0]
    control[:, :, ids[1]] = v[:, :, 1]
    control = np.repeat(control, substeps, axis=1)  # held over the period's plant steps

    models = [tw.model for tw in twin_list]
    threads = max(1, min(nthread if nthread is not None else default_threads(), nbatch))
    datas = [mujoco.MjData(first.model) for _ in range(threads)]
    with callbacks.installed("native"), mujoco.rollout.Rollout(nthread=threads) as runner:
        state, _ = runner.rollout(
            models if len(models) > 1 else models[0],
            datas,
            x0,
            control,
            control_spec=mujoco.mjtState.mjSTATE_CTRL,
            nstep=periods * substeps,
        )
    ends = state[:, substeps - 1 :: substeps, :]
    return _unpack(first, ends)


def _unpack(twin: Twin, state: np.ndarray) -> RolloutResult:
    m = twin.model
    size = mujoco.mj_stateSize
    # FULLPHYSICS in MuJoCo's order of the state components: time, qpos, qvel, act, ...
    q0 = size(m, mujoco.mjtState.mjSTATE_TIME)
    v0 = q0 + size(m, mujoco.mjtState.mjSTATE_QPOS)
    a0 = v0 + size(m, mujoco.mjtState.mjSTATE_QVEL)
    adr = [int(m.actuator_actadr[i]) for i in twin._act_ids]
    finite = np.isfinite(state[:, :, : a0 + m.na]).all(axis=(1, 2))
    return RolloutResult(
        t=state[:, :, 0].copy(),
        z=state[:, :, q0 + twin._cart_q].copy(),
        phi=state[:, :, q0 + twin._hinge_q].copy(),
        phi_dot=state[:, :, v0 + twin._hinge_v].copy(),
        p_left=state[:, :, a0 + adr[0] + block.ACT_PRESSURE].copy(),
        p_right=state[:, :, a0 + adr[1] + block.ACT_PRESSURE].copy(),
        spool_left=state[:, :, a0 + adr[0] + block.ACT_SPOOL].copy(),
        spool_right=state[:, :, a0 + adr[1] + block.ACT_SPOOL].copy(),
        state=state,
        finite=finite,
    )
