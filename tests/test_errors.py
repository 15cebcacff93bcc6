"""One exception base: every error of the packages is an InputError (exit 2) or a RunError (exit 1)."""

from __future__ import annotations

import pytest

from pam_axis.control.trajectory import PlanningError
from pam_axis.errors import InputError, PamAxisError, RunError, input_context
from pam_axis.scenarios.cli.main import BadInput
from pam_axis.scenarios.outputs.results import OutputError
from pam_axis.scenarios.replay import ReplayInputError
from pam_axis.scenarios.schema.keys import ScenarioError
from pam_axis.scenarios.sweeps.engines import EngineError
from pam_axis.scenarios.sweeps.run import SweepInterrupted
from pam_axis.scenarios.sweeps.spec import SpecError
from pam_axis.scenarios.sweeps.store import StoreError
from pam_axis.tables import TableError
from pam_axis.toml_files import TomlFileError
from pam_axis.twin.model.callbacks import UnregisteredModelError
from pam_axis.twin.plant import TwinError


@pytest.mark.parametrize(
    "cls",
    [
        BadInput,
        OutputError,
        ReplayInputError,
        ScenarioError,
        SpecError,
        StoreError,
        EngineError,
        TableError,
        TomlFileError,
        PlanningError,
    ],
)
def test_bad_input_errors_are_input_errors_and_value_errors(cls: type[Exception]) -> None:
    assert issubclass(cls, InputError) and issubclass(cls, ValueError) and issubclass(cls, PamAxisError)


def test_engine_error_stays_a_runtime_error() -> None:
    assert issubclass(EngineError, RuntimeError)


@pytest.mark.parametrize("cls", [TwinError, UnregisteredModelError, SweepInterrupted])
def test_run_failures_are_run_errors_and_runtime_errors(cls: type[Exception]) -> None:
    assert issubclass(cls, RunError) and issubclass(cls, RuntimeError) and not issubclass(cls, InputError)


def test_input_context_prefixes_the_message_and_keeps_the_type() -> None:
    with pytest.raises(SpecError, match=r"^sweep\.toml: grid is empty$"), input_context("sweep.toml"):
        raise SpecError("grid is empty")
    with pytest.raises(KeyError), input_context("x"):
        raise KeyError("not an input error")
