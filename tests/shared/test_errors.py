"""One exception base: every error of the packages is an InputError (exit 2) or a RunError (exit 1)."""

from __future__ import annotations

import ast
import importlib
import math
import pkgutil
import tomllib
from pathlib import Path

import pytest

from pam_axis.control.trajectory import PlanningError
from pam_axis.errors import InputError, PamAxisError, RunError, input_context
from pam_axis.scenarios.cli.main import BadInput
from pam_axis.scenarios.engines import EngineError
from pam_axis.scenarios.outputs.results import OutputError
from pam_axis.scenarios.replay import ReplayInputError
from pam_axis.scenarios.schema.keys import ScenarioError
from pam_axis.scenarios.sweeps.run import SweepInterrupted
from pam_axis.scenarios.sweeps.spec import SpecError
from pam_axis.scenarios.sweeps.store import StoreError
from pam_axis.tables import TableError
from pam_axis.toml_files import TomlFileError
from pam_axis.twin.actuators.callbacks import UnregisteredModelError
from pam_axis.twin.actuators.layout import LayoutError
from pam_axis.twin.plant import TwinError
from pam_axis.twin.recording import RecordingError

REPO = Path(__file__).resolve().parents[2]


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


# ----------------------------------------------------------------------------------------------------------
# The whole package: every exception class is in the tree, and the command line re-wraps nothing.
# ----------------------------------------------------------------------------------------------------------

#: Exception classes of the package that are deliberately outside the tree, with the reason.
OUTSIDE_THE_TREE = {
    # SIGTERM is turned into this so that it unwinds exactly like Ctrl-C (every 'except KeyboardInterrupt'
    # and 'finally' on the way cleans up); it is a signal, not an error, and must not be caught as one.
    "pam_axis.scenarios.cli.main.Terminated": KeyboardInterrupt,
}


def _package_modules() -> list[str]:
    """Every module of the pam_axis package, walked from each package pyproject.toml declares.

    twin/, control/ and scenarios/ are mapped into pam_axis (``package-dir``), so they are not below
    ``pam_axis.__path__``: each declared package is walked from its own path. ``__main__`` modules are left
    out: importing one runs the command line (they define no class).
    """
    declared = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]
    names = set()
    for package in declared["packages"]:
        names.add(package)
        path = importlib.import_module(package).__path__
        names.update(info.name for info in pkgutil.walk_packages(path, prefix=f"{package}."))
    return sorted(n for n in names if n.rsplit(".", 1)[-1] != "__main__")


def _exception_classes() -> dict[str, type[BaseException]]:
    """``{qualified name: class}`` of every exception class defined at the top level of a package module."""
    found = {}
    for name in _package_modules():
        module = importlib.import_module(name)
        for obj in vars(module).values():
            if isinstance(obj, type) and issubclass(obj, BaseException) and obj.__module__ == name:
                found[f"{name}.{obj.__qualname__}"] = obj
    return found


def test_the_walk_sees_every_subpackage() -> None:
    """The walk reaches the folders mapped into pam_axis (else the tree test below would check nothing)."""
    names = set(_package_modules())
    for expected in (
        "pam_axis.twin.actuators.layout",
        "pam_axis.twin.recording",
        "pam_axis.control.trajectory",
        "pam_axis.scenarios.cli.main",
        "pam_axis.scenarios.outputs.compare",
        "pam_axis.twin.identification.dynamics",
    ):
        assert expected in names


def test_every_exception_class_of_the_package_is_in_the_tree() -> None:
    """Each exception class is an InputError (a ValueError) or a RunError (a RuntimeError), nothing else."""
    classes = _exception_classes()
    assert len(classes) >= 20, sorted(classes)  # the walk found the package's errors
    outside = []
    for qualname, cls in sorted(classes.items()):
        if qualname in OUTSIDE_THE_TREE:
            assert issubclass(cls, OUTSIDE_THE_TREE[qualname]) and not issubclass(cls, PamAxisError)
            continue
        if cls in (PamAxisError, InputError, RunError):
            continue
        in_tree = issubclass(cls, InputError) != issubclass(cls, RunError)  # exactly one branch
        if not in_tree:
            outside.append(f"{qualname} ({', '.join(b.__name__ for b in cls.__mro__[1:-1])})")
    assert not outside, "exception classes outside pam_axis.errors' tree: " + "; ".join(outside)
    assert set(OUTSIDE_THE_TREE) <= set(classes)  # a justified exception that is gone is dropped here too


@pytest.mark.parametrize(
    ("qualname", "branch"),
    [
        ("pam_axis.twin.recording.RecordingError", InputError),
        ("pam_axis.twin.identification.dynamics.IdentificationError", InputError),
        ("pam_axis.scenarios.outputs.compare.CompareError", InputError),
        ("pam_axis.twin.actuators.layout.LayoutError", RunError),
    ],
)
def test_the_former_outsiders_are_in_their_branch(qualname: str, branch: type[Exception]) -> None:
    assert issubclass(_exception_classes()[qualname], branch)


def _rewraps(path: Path) -> list[str]:
    """Find ``raise X(...)`` inside ``except ... as exc:`` whose arguments carry ``exc`` (a re-wrap)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found = []
    for handler in ast.walk(tree):
        if not isinstance(handler, ast.ExceptHandler) or handler.name is None:
            continue
        for node in ast.walk(handler):
            if isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call):
                args = [*node.exc.args, *(k.value for k in node.exc.keywords)]
                if any(isinstance(n, ast.Name) and n.id == handler.name for a in args for n in ast.walk(a)):
                    found.append(f"{path.name}:{node.lineno}: {ast.unparse(node)}")
    return found


def test_the_rewrap_check_finds_a_rewrap(tmp_path: Path) -> None:
    """The check below recognises ``raise BadInput(str(exc))`` and ``f"...{exc}"`` (and nothing else)."""
    sample = tmp_path / "sample.py"
    sample.write_text(
        "try:\n    f()\nexcept ValueError as exc:\n    raise BadInput(str(exc)) from None\n"
        "try:\n    f()\nexcept ValueError as e:\n    raise BadInput(f'--x: {e}')\n"
        "try:\n    f()\nexcept ValueError:\n    raise BadInput('no exc in it')\n"
        "try:\n    f()\nexcept ValueError as e:\n    raise\n",
        encoding="utf-8",
    )
    assert [line.split(":")[1] for line in _rewraps(sample)] == ["4", "8"]


def test_the_command_line_rewraps_no_error() -> None:
    """No ``raise ...(str(exc))`` in scenarios/cli: an error reaches main as it was raised."""
    cli = REPO / "scenarios" / "cli"
    files = sorted(cli.glob("*.py"))
    assert len(files) >= 8
    found = [hit for f in files for hit in _rewraps(f)]
    assert not found, "re-wrapped errors in scenarios/cli:\n" + "\n".join(found)


def test_main_reports_each_branch_with_its_exit_code(monkeypatch, capsys) -> None:
    """The CLI's main catches the base once: InputError exit 2 with 'error:', RunError exit 1 without."""
    from pam_axis.scenarios.cli import listing, main

    for exc, code, line in (
        (RecordingError("rec.csv: no file"), main.EXIT_BAD_INPUT, "pam-axis: error: rec.csv: no file"),
        (TwinError("t = 1.0000 s: diverged"), main.EXIT_FAILED, "pam-axis: t = 1.0000 s: diverged"),
        (LayoutError("mjModel.nu: read 7"), main.EXIT_FAILED, "pam-axis: mjModel.nu: read 7"),
    ):  # fmt: skip

        def boom(args, exc=exc):
            raise exc

        monkeypatch.setattr(listing, "run", boom)
        assert main.main(["list"]) == code
        assert capsys.readouterr().err.strip() == line


# ----------------------------------------------------------------------------------------------------------
# The public classes refuse bad arguments with the tree's InputError (still a ValueError), same messages.
# ----------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def twin():
    from pam_axis.twin.plant import Twin

    with Twin() as t:
        yield t


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda t: t.reset(z=9.0), r"^carriage position z = 9\.0 m must lie inside the end stops"),
        (lambda t: t.reset(z=0.0, p_left=-1.0, p_right=3e5), r"^p_left = -1\.0 Pa must be a finite absolute"),
        (lambda t: t.reset(z=0.0, z_dot=math.inf), r"^z_dot = inf m/s must be finite$"),
        (
            lambda t: t.equilibrium_pressures(0.0, 50e5),
            r"^holding z = 0\.0 m .* p_left = 5e\+06 Pa, outside ",
        ),
        (lambda t: t.step((math.nan, 5.0)), r"^valve voltages must be finite, got \(nan, 5\.0\)$"),
        (lambda t: t.set_pressure_sensor_offset(math.nan), r"^pressure sensor offset must be finite"),
    ],
)
def test_twin_refuses_bad_arguments_with_an_input_error(twin, call, message: str) -> None:
    with pytest.raises(InputError, match=message) as info:
        call(twin)
    assert isinstance(info.value, ValueError)


def test_other_public_classes_refuse_bad_arguments_with_an_input_error() -> None:
    from pam_axis.control.estimator import VelocityEstimator
    from pam_axis.control.model import NominalModel
    from pam_axis.control.observer import DisturbanceObserver
    from pam_axis.twin.params import Muscle, Supply

    with pytest.raises(InputError, match=r"^force_map = 'nope' is not one of \['datasheet', 'measured'\]$"):
        Muscle.with_force_map("nope")
    with pytest.raises(InputError, match=r"^Supply\.supply_pressure = "):
        Supply(supply_pressure=1.0e5, exhaust_pressure=2.0e5)
    with pytest.raises(InputError, match=r"^velocity filter alpha = 2\.0 must lie in \(0, 1\]$"):
        VelocityEstimator(1.0, 0.002, alpha=2.0)
    with pytest.raises(InputError, match=r"^observer gain h_1 = 1\.0 N m s must be negative"):
        DisturbanceObserver(NominalModel.nominal().theta, 0.002, gain=1.0)
