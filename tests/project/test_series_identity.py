"""benchmarks/series_identity.py: the digests it writes are reproducible, and --check names what differs."""

from __future__ import annotations

import importlib
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def script():
    """``benchmarks.series_identity``, loaded from this checkout (the benchmarks are not installed)."""
    if "benchmarks" not in sys.modules:
        init = REPO / "benchmarks" / "__init__.py"
        spec = importlib.util.spec_from_file_location(
            "benchmarks", init, submodule_search_locations=[str(init.parent)]
        )
        package = importlib.util.module_from_spec(spec)
        sys.modules["benchmarks"] = package
        spec.loader.exec_module(package)
    return importlib.import_module("benchmarks.series_identity")


def test_a_digest_sees_every_bit_dtype_and_shape(script) -> None:
    a = np.linspace(0.0, 1.0, 11)
    assert script.column_digest(a) == script.column_digest(a.copy())
    b = a.copy()
    b[5] = np.nextafter(b[5], 2.0)  # one ulp
    assert script.column_digest(b) != script.column_digest(a)
    assert script.column_digest(a.astype(np.float32)) != script.column_digest(a)
    assert script.column_digest(a.reshape(1, 11)) != script.column_digest(a)
    assert "nmpc_time_s" not in script.series_digests({"t_s": a, "nmpc_time_s": a})


@pytest.mark.slow
def test_write_then_check_passes_and_a_changed_column_is_named(script, tmp_path: Path, capsys) -> None:
    ref = tmp_path / "identity.json"
    args = ["--quick", "--scenario", "valve_stuck"]
    assert script.main([*args, "--write", str(ref)]) == 0
    data = json.loads(ref.read_text())
    runs = data["results"]["valve_stuck"]
    assert sorted(runs) == ["paper", "rti+mass_estimation"]
    assert "nmpc_time_s" not in runs["paper"]["columns"] and "z_m" in runs["paper"]["columns"]
    assert runs["paper"]["columns"] != runs["rti+mass_estimation"]["columns"]  # the variants differ
    capsys.readouterr()
    assert script.main([*args, "--check", str(ref)]) == 0  # the same code gives the same bits
    assert "bit-identical" in capsys.readouterr().out
    runs["rti+mass_estimation"]["columns"]["z_m"] = "0" * 64
    ref.write_text(json.dumps(data))
    assert script.main([*args, "--check", str(ref)]) == 1
    out = capsys.readouterr().out
    assert "valve_stuck / rti+mass_estimation / z_m: digest differs" in out
    assert "paper / z_m" not in out
