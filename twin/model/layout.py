"""Where compiled code finds MuJoCo's arrays: byte offsets of fields in the ``mjModel`` / ``mjData`` structs.

A native callback gets raw ``mjModel*`` / ``mjData*`` pointers. The arrays it reads (``act``, ``qvel``,
``actuator_dynprm``, ...) are pointer fields of those structs; their offsets depend on the MuJoCo build.
They are found here at run time, by name, from the Python bindings: each array's data address is looked up
among the pointer-sized words of its struct, at the one place where the neighbouring pointer fields (in the
order of MuJoCo's own struct declaration, :mod:`mujoco.introspect`) hold their arrays' addresses too. The
actuator count is an integer field, found as the one word that equals it in three probe models with
different counts.
"""

from __future__ import annotations

import ctypes
import functools

import mujoco
import numpy as np
from mujoco.introspect.structs import STRUCTS

from pam_axis.errors import RunError

#: mjData pointer fields the native callbacks read or write.
DATA_FIELDS = ("act", "act_dot", "actuator_length", "actuator_velocity", "ctrl", "qvel", "qfrc_passive")
#: mjModel pointer fields the native callbacks read.
MODEL_FIELDS = ("actuator_dynprm",)
#: Bytes scanned per read when looking for a field (reads grow until every field is found).
_CHUNK = 4096
#: Pointer fields on each side of a field whose addresses must match too (arena pointers further away are
#: only set while MuJoCo steps).
_WINDOW = 4
#: Most bytes scanned (mjData carries large solver statistics before its pointers).
_MAX_SCAN = 1 << 22


class LayoutError(RunError):
    """The struct offsets could not be found unambiguously in this MuJoCo build."""


def _pointer_runs(struct: str) -> dict[str, tuple[tuple[str, ...], int]]:
    """For each pointer field of ``struct``: (the run of consecutive pointer fields it is in, its index)."""
    runs: list[list[str]] = [[]]
    for f in STRUCTS[struct].fields:
        if type(f.type).__name__ == "PointerType":
            runs[-1].append(f.name)
        elif runs[-1]:
            runs.append([])
    out = {}
    for run in runs:
        for k, name in enumerate(run):
            out[name] = (tuple(run), k)
    return out


def _address_of(obj: object, name: str) -> int | None:
    value = getattr(obj, name, None)
    if isinstance(value, np.ndarray) and value.size > 0:
        return int(value.ctypes.data)
    return None


def _pointer_offsets(obj: object, struct: str, fields: tuple[str, ...]) -> dict[str, int]:
    """Offsets of ``fields``: the one place where the field's and its pointer neighbours' addresses sit."""
    base = obj._address  # type: ignore[attr-defined]
    runs = _pointer_runs(struct)
    size = _CHUNK
    while True:
        words = np.frombuffer(ctypes.string_at(base, size), dtype=np.uint64)
        found = {}
        for name in fields:
            run, k = runs[name]
            window = run[max(k - _WINDOW, 0) : k + _WINDOW + 1]
            first = max(k - _WINDOW, 0)
            neighbours = [
                (first + j - k, a) for j, n in enumerate(window) if (a := _address_of(obj, n)) is not None
            ]
            good = []
            for hit in np.flatnonzero(words == _address_of(obj, name)).tolist():
                if all(0 <= hit + dj < words.size and int(words[hit + dj]) == a for dj, a in neighbours):
                    good.append(hit * 8)
            if len(good) > 1:
                raise LayoutError(f"{struct}.{name} is ambiguous: candidate offsets {good}")
            if good:
                found[name] = good[0]
        if len(found) == len(fields):
            return found
        if size >= _MAX_SCAN:
            missing = sorted(set(fields) - set(found))
            raise LayoutError(f"{struct} fields not found: {', '.join(missing)}")
        size *= 2


def _probe_model(n_actuators: int) -> mujoco.MjModel:
    motors = "".join(f'<general joint="j{i}" dyntype="integrator"/>' for i in range(n_actuators))
    bodies = "".join(
        f'<body><joint name="j{i}" type="slide"/><geom size="0.1" mass="1"/></body>'
        for i in range(n_actuators)
    )
    xml = f"<mujoco><worldbody>{bodies}</worldbody><actuator>{motors}</actuator></mujoco>"
    return mujoco.MjModel.from_xml_string(xml)


def _count_offset() -> int:
    """Offset of the actuator count (``mjtSize``, 8 bytes) in mjModel."""
    candidates: set[int] | None = None
    for n in (3, 5, 11):
        motors = '<motor joint="j"/>' * n
        model = mujoco.MjModel.from_xml_string(
            '<mujoco><worldbody><body><joint name="j" type="slide"/><geom size="0.1" mass="1"/></body>'
            f"</worldbody><actuator>{motors}</actuator></mujoco>"
        )
        assert model.nu == n
        words = np.frombuffer(ctypes.string_at(model._address, 512), dtype=np.int64)
        hits = set((np.flatnonzero(words == n) * 8).tolist())
        candidates = hits if candidates is None else candidates & hits
    if not candidates:
        raise LayoutError("the actuator count of mjModel was not found")
    return min(candidates)  # nu and nactuator agree here; either one serves


@functools.cache
def offsets() -> dict[str, int]:
    """Byte offsets ``{"data.act": ..., "model.actuator_dynprm": ..., "model.nu": ...}`` in this build."""
    model = _probe_model(2)
    data = mujoco.MjData(model)
    out = {f"data.{k}": v for k, v in _pointer_offsets(data, "mjData", DATA_FIELDS).items()}
    out.update({f"model.{k}": v for k, v in _pointer_offsets(model, "mjModel", MODEL_FIELDS).items()})
    out["model.nu"] = _count_offset()
    return out


def fingerprint() -> str:
    """Return a string that changes with the offsets and MuJoCo version (part of the compiled cache's key)."""
    items = ",".join(f"{k}={v}" for k, v in sorted(offsets().items()))
    return f"mujoco {mujoco.__version__}; mjNDYN {mujoco.mjNDYN}; {items}"
