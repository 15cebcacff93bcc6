"""The numbers written in the MJCF files are the ones the builder writes from the default parameters.

``mjcf/linear_axis.xml`` is a viewer-ready nominal model; :func:`pam_axis.twin.model.builder.build_spec`
overwrites every physical number (and the parameter-dependent visual geometry) from a
:class:`~pam_axis.twin.params.PlantParameters` set. Both are compiled and every numeric array of the
compiled models and of their options is compared, so a number edited in only one of the two places fails
here instead of drifting silently.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from pam_axis.twin.model.builder import build_model, compile_spec
from pam_axis.twin.model.mjcf_files import mjcf_path
from pam_axis.twin.params import PlantParameters


def _numeric_fields(obj: object) -> dict[str, np.ndarray]:
    out = {}
    for name in dir(obj):
        if name.startswith("_"):
            continue
        value = getattr(obj, name)
        if isinstance(value, np.ndarray) and value.dtype.kind in "fiub":
            out[name] = value
        elif isinstance(value, int | float) and not isinstance(value, bool):
            out[name] = np.asarray(value)
    return out


def _differences(built: mujoco.MjModel, plain: mujoco.MjModel) -> list[str]:
    diffs = []
    for owner, a_obj, b_obj in (("model", built, plain), ("option", built.opt, plain.opt)):
        a_fields, b_fields = _numeric_fields(a_obj), _numeric_fields(b_obj)
        assert a_fields.keys() == b_fields.keys()
        for name, a in a_fields.items():
            b = b_fields[name]
            if a.shape != b.shape or not np.allclose(a, b, rtol=1e-9, atol=1e-12):
                diffs.append(f"{owner}.{name}: builder {a.ravel()[:8]} file {b.ravel()[:8]}")
    return diffs


def _plain(filename: str) -> mujoco.MjModel:
    return compile_spec(mujoco.MjSpec.from_file(str(mjcf_path(filename))))


@pytest.mark.parametrize("filename", ["linear_axis.xml", "scene.xml"])
def test_file_numbers_equal_the_builder_from_the_default_parameters(filename: str) -> None:
    diffs = _differences(build_model(PlantParameters(), filename), _plain(filename))
    assert not diffs, "mjcf/" + filename + " differs from the builder:\n" + "\n".join(diffs)


@pytest.mark.parametrize(
    "params",
    [
        PlantParameters().with_carriage_mass(43.0),
        dataclasses.replace(
            PlantParameters(),
            mechanics=dataclasses.replace(PlantParameters().mechanics, mount_height=0.15),
        ),
        dataclasses.replace(
            PlantParameters(),
            simulation=dataclasses.replace(PlantParameters().simulation, timestep=2.5e-4),
        ),
    ],
    ids=["carriage_mass", "mount_height", "timestep"],
)
def test_the_comparison_sees_a_changed_number(params: PlantParameters) -> None:
    assert _differences(build_model(params), _plain("linear_axis.xml"))
