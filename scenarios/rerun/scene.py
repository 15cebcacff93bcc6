"""The twin's MuJoCo model drawn as static Rerun primitives, one entity per named body, geom and site.

Every body of the axis has an entity (:data:`BODY_ENTITIES`); its geoms and sites are logged once, statically,
in the body's frame under ``<body entity>/<geom or site name>``. Bodies fixed to the world or to their parent
get a static transform from the model; the moving frames (rocker, head slider, carriage) get their transforms
per sample from :func:`pam_axis.scenarios.rerun.log.log_series`. The carriage's geoms are drawn once more, as
a translucent wireframe, under the reference ghost.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
import rerun as rr

from pam_axis.errors import InputError
from pam_axis.scenarios.rerun import blueprint as bp

#: Entity of each body of the MJCF (names from the twin's contract).
BODY_ENTITIES = {
    "base": bp.BASE,
    "guideway_front": bp.GUIDEWAY_FRONT,
    "guideway_back": bp.GUIDEWAY_BACK,
    "carriage": bp.CARRIAGE,
    "rocker": bp.ROCKER,
    "connecting_rods": bp.CONNECTING_RODS,
    "head_slider": bp.HEAD_SLIDER,
}
#: Bodies whose transform is logged per sample.
MOVING_BODIES = ("carriage", "rocker", "head_slider")
GHOST_RGBA = (80, 220, 120, 150)
END_STOP_RGBA = (200, 60, 60, 255)


def xyzw(wxyz: Any) -> np.ndarray:
    """Reorder a MuJoCo quaternion (w, x, y, z) into Rerun's order (x, y, z, w)."""
    w, x, y, z = np.asarray(wxyz, dtype=float)
    return np.array([x, y, z, w])


def _rgba(model: mujoco.MjModel, geom_id: int) -> tuple[int, ...]:
    return tuple(round(255 * float(c)) for c in np.clip(model.geom_rgba[geom_id], 0.0, 1.0))


def geom_archetype(
    model: mujoco.MjModel, geom_id: int, *, rgba: tuple[int, ...] | None = None, wireframe: bool = False
) -> Any:
    """Return the Rerun primitive of one geom in its body's frame; ``None`` for planes and meshes."""
    gtype = mujoco.mjtGeom(model.geom_type[geom_id])
    size, pos = model.geom_size[geom_id], model.geom_pos[geom_id]
    quat = xyzw(model.geom_quat[geom_id])
    colour = rgba if rgba is not None else _rgba(model, geom_id)
    fill = "majorwireframe" if wireframe else "solid"
    if gtype == mujoco.mjtGeom.mjGEOM_BOX:
        return rr.Boxes3D(
            centers=[pos], half_sizes=[size], quaternions=[quat], colors=[colour], fill_mode=fill
        )
    if gtype == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return rr.Cylinders3D(
            lengths=[2.0 * size[1]],
            radii=[size[0]],
            centers=[pos],
            quaternions=[quat],
            colors=[colour],
            fill_mode=fill,
        )
    if gtype == mujoco.mjtGeom.mjGEOM_SPHERE:
        return rr.Ellipsoids3D(
            centers=[pos], half_sizes=[[size[0]] * 3], quaternions=[quat], colors=[colour], fill_mode=fill
        )
    if gtype == mujoco.mjtGeom.mjGEOM_CAPSULE:
        # Rerun's capsule runs from its origin along +z; MuJoCo's is centred on the geom frame.
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, model.geom_quat[geom_id])
        start = pos - size[1] * rot.reshape(3, 3)[:, 2]
        return rr.Capsules3D(
            lengths=[2.0 * size[1]],
            radii=[size[0]],
            translations=[start],
            quaternions=[quat],
            colors=[colour],
        )
    if gtype == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        return rr.Ellipsoids3D(
            centers=[pos], half_sizes=[size], quaternions=[quat], colors=[colour], fill_mode=fill
        )
    return None


def _name(model: mujoco.MjModel, obj: mujoco.mjtObj, index: int, kind: str) -> str:
    return mujoco.mj_id2name(model, obj, index) or f"{kind}_{index}"


def body_entity(model: mujoco.MjModel, body_id: int) -> str | None:
    """Entity of a body; ``None`` for the world body; raises for an unknown body that can move."""
    if body_id == 0:
        return None
    name = _name(model, mujoco.mjtObj.mjOBJ_BODY, body_id, "body")
    if name in BODY_ENTITIES:
        return BODY_ENTITIES[name]
    ancestor = body_id
    while ancestor != 0:
        if model.body_jntnum[ancestor] > 0:
            raise InputError(f"body {name!r} of the model moves but has no entity in the Rerun scene")
        ancestor = model.body_parentid[ancestor]
    return f"{bp.AXIS}/{name}"


def log_model_geometry(rec: rr.RecordingStream, model: mujoco.MjModel, end_stop: float) -> list[str]:
    """Log every geom and site of ``model`` statically in its body's frame, and the static body transforms.

    Parameters
    ----------
    rec
        The run's recording (with a sink set).
    model
        The twin's compiled model (``twin.model``, or :func:`pam_axis.twin.model.builder.build_model` of the
        run's parameters).
    end_stop
        Carriage end stops at +-end_stop, m (not part of the model: the twin checks them).

    Returns
    -------
    list of str
        The entity paths of the geoms drawn.
    """
    drawn: list[str] = []
    for body_id in range(1, model.nbody):
        name = _name(model, mujoco.mjtObj.mjOBJ_BODY, body_id, "body")
        path = body_entity(model, body_id)
        if path is None:
            continue
        if name not in MOVING_BODIES:
            rec.log(
                path,
                rr.Transform3D(
                    translation=model.body_pos[body_id], quaternion=xyzw(model.body_quat[body_id])
                ),
                static=True,
            )
    for geom_id in range(model.ngeom):
        archetype = geom_archetype(model, geom_id)
        body_id = int(model.geom_bodyid[geom_id])
        parent = body_entity(model, body_id) or bp.AXIS
        if archetype is None:
            continue
        path = f"{parent}/{_name(model, mujoco.mjtObj.mjOBJ_GEOM, geom_id, 'geom')}"
        rec.log(path, archetype, static=True)
        drawn.append(path)
        if body_id == model.body("carriage").id:
            ghost = geom_archetype(model, geom_id, rgba=GHOST_RGBA, wireframe=True)
            rec.log(f"{bp.CARRIAGE_REF}/{path.rsplit('/', 1)[1]}", ghost, static=True)
    for site_id in range(model.nsite):
        parent = body_entity(model, int(model.site_bodyid[site_id])) or bp.AXIS
        name = _name(model, mujoco.mjtObj.mjOBJ_SITE, site_id, "site")
        colour = tuple(round(255 * float(c)) for c in np.clip(model.site_rgba[site_id], 0.0, 1.0))
        rec.log(
            f"{parent}/{name}",
            rr.Points3D([model.site_pos[site_id]], radii=float(model.site_size[site_id][0]), colors=[colour]),
            static=True,
        )
    _log_end_stops(rec, model, end_stop)
    return drawn


def _log_end_stops(rec: rr.RecordingStream, model: mujoco.MjModel, end_stop: float) -> None:
    """Two thin red plates at the carriage positions +-end_stop, at the carriage height."""
    height = float(model.body("carriage").pos[2])
    centers = [(side * end_stop, 0.0, height) for side in (1.0, -1.0)]
    rec.log(
        bp.END_STOPS,
        rr.Boxes3D(
            centers=centers,
            half_sizes=[(0.004, 0.07, 0.04)] * 2,
            colors=[END_STOP_RGBA],
            fill_mode="solid",
            labels=["end stop"] * 2,
            show_labels=False,  # the labels would cover the carriage at the ends; hover shows them
        ),
        static=True,
    )
