"""``pam-axis --version`` and the versions recorded with every result."""

from __future__ import annotations

import json
from importlib import metadata

import pytest

from pam_axis.provenance import versions
from pam_axis.scenarios.cli.main import main


def test_version_flag_prints_the_versions(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    out = capsys.readouterr().out.strip()
    assert out.startswith(f"pam-axis {metadata.version('pam-axis')} (Python ")
    for name in ("mujoco", "numpy", "rerun-sdk"):
        assert f"{name} {metadata.version(name)}" in out


def test_metrics_sweep_and_recording_carry_the_versions(tmp_path, capsys):
    out = tmp_path / "run"
    rrd = tmp_path / "run.rrd"
    assert main(["run", "nominal", "--duration-s", "0.1", "--out", str(out), "--save", str(rrd)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["versions"] == versions() and metrics["versions"]["mujoco"] == metadata.version("mujoco")

    from rerun.chunk import RrdReader

    props = {}
    for chunk in RrdReader(rrd).stream():
        if "__properties" in chunk.entity_path and "versions" in chunk.entity_path:
            batch = chunk.to_record_batch()
            for name in batch.schema.names:
                props[name] = batch.column(name).to_pylist()
    assert any("mujoco" in k for k in props), sorted(props)

    spec = tmp_path / "spec.toml"
    spec.write_text('name = "v"\nscenario = "nominal"\n[grid]\ncarriage_mass_kg = [18.0]\n')
    sweep_out = tmp_path / "sweep"
    assert main(["sweep", str(spec), "--out", str(sweep_out), "--workers", "1", "--duration-s", "0.1"]) == 0
    recorded = json.loads((sweep_out / "sweep.json").read_text())
    assert recorded["versions"] == versions()
    capsys.readouterr()
