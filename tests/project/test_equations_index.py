"""docs/equations.md indexes every equation of the paper, and every function and test it names exists."""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[2]
INDEX = (ROOT / "docs" / "equations.md").read_text(encoding="utf-8")
ROWS = {int(m.group(1)): m.group(2) for m in re.finditer(r"^\| \((\d+)\) \|(.*)$", INDEX, flags=re.M)}
FUNCTIONS = sorted(set(re.findall(r"`(pam_axis(?:\.\w+)+)`", INDEX)))
TESTS = sorted(set(re.findall(r"`(tests/[\w/]+\.py)::(\w+)`", INDEX)))


def _resolve(dotted: str) -> object:
    """Import the longest module prefix of ``dotted`` and get the rest as attributes."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj: object = importlib.import_module(".".join(parts[:cut]))
        except ModuleNotFoundError:
            continue
        for attr in parts[cut:]:
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(dotted)


def test_every_equation_has_a_row_with_an_implementation_and_a_test() -> None:
    assert sorted(ROWS) == list(range(1, 36))
    for eq, row in ROWS.items():
        cells = [c.strip() for c in row.strip().strip("|").split("|")]
        assert len(cells) == 3, f"eq. ({eq}): expected what | implemented by | checked by"
        assert "`pam_axis." in cells[1], f"eq. ({eq}) names no function"
        assert "`tests/" in cells[2], f"eq. ({eq}) names no test"


@pytest.mark.parametrize("dotted", FUNCTIONS)
def test_named_function_exists(dotted: str) -> None:
    obj = _resolve(dotted)
    assert callable(obj) or isinstance(obj, property | ModuleType), f"{dotted} is not a function"


def _test_names(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef) and n.name.startswith("test")}


@pytest.mark.parametrize(("path", "name"), TESTS, ids=[f"{p}::{n}" for p, n in TESTS])
def test_named_test_exists(path: str, name: str) -> None:
    file = ROOT / path
    assert file.is_file(), f"{path} does not exist"
    assert name in _test_names(file), f"{path} has no test {name}"


def test_the_index_names_enough() -> None:
    assert len(FUNCTIONS) >= 30 and len(TESTS) >= 30
