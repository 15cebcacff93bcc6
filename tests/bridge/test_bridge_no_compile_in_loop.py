"""A built controller compiles nothing more: its first reset and samples only call kernels it has loaded.

``pam-axis control`` builds the controller before the first datagram; a kernel that is first called inside
the loop would be compiled (or loaded from the cache) there, costing its first sample up to seconds.
"""

from __future__ import annotations

import sys

import numba
import pytest
from numba.core.registry import CPUDispatcher

from pam_axis.control.methods import make_controller
from pam_axis.scenarios.closed_loop.runner import prepare
from pam_axis.scenarios.schema.scenario import load_builtin
from pam_axis.twin.readings import SensorReading


def _overloads() -> dict[str, int]:
    """Compiled (or cache-loaded) signatures of every numba kernel of the package, by qualified name."""
    out = {}
    for name, module in list(sys.modules.items()):
        if not name.startswith("pam_axis.") or module is None:
            continue
        for attr, value in vars(module).items():
            if isinstance(value, CPUDispatcher):
                out[f"{name}.{attr}"] = len(value.overloads)
    return out


@pytest.mark.parametrize(
    "overrides",
    [{}, {"method": "rti"}, {"mass_estimation": True}, {"method": "rti", "mass_estimation": True}],
    ids=["paper", "rti", "paper_mass", "rti_mass"],
)
def test_first_samples_compile_nothing(overrides):
    assert numba.config.DISABLE_JIT == 0
    scenario = load_builtin("nominal").with_overrides(**overrides) if overrides else load_builtin("nominal")
    prepared = prepare(scenario)
    controller = make_controller(prepared.config, prepared.reference, prepared.model)
    before = _overloads()
    reading = SensorReading(0.0, -0.33, 2.6e5, 5.4e5)
    controller.reset(reading)
    for k in range(5):
        controller.step(SensorReading(0.002 * k, -0.33 + 1e-5 * k, 2.6e5 + 100 * k, 5.4e5 - 100 * k))
    after = _overloads()
    grown = {k: (before.get(k, 0), n) for k, n in after.items() if n != before.get(k, 0)}
    assert not grown, f"kernels first called inside the loop: {grown}"
