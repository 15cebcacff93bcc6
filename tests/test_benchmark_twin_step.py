"""The twin-cost benchmark runs in its tiny configuration and reports consistent figures."""

from __future__ import annotations

import json

from benchmarks import twin_step


def test_twin_step_quick(tmp_path):
    out_json, out_md = tmp_path / "twin_step.json", tmp_path / "twin_step.md"
    assert twin_step.main(["--quick", "--json-out", str(out_json), "--md-out", str(out_md)]) == 0
    res = json.loads(out_json.read_text())["results"]
    assert res["substeps_per_period"] * res["plant_timestep_s"] == 2e-3
    # A period is several callback steps plus the twin's own work: it cannot be cheaper than its plant steps.
    assert res["period_median_s"] > res["substeps_per_period"] * res["mj_step_bare_median_s"]
    assert res["mj_step_callbacks_median_s"] > 0.0
    assert "Twin.step" in out_md.read_text()
