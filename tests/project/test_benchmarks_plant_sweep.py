"""The twin-cost and sweep-throughput benchmarks run in their tiny configurations with consistent figures.

No timing is asserted here (timings live in the scripts' output only): the machine is shared and noisy.
"""

from __future__ import annotations

import json
import math

import pytest

from benchmarks import twin_step


def test_twin_step_quick(tmp_path):
    out_json, out_md = tmp_path / "twin_step.json", tmp_path / "twin_step.md"
    assert twin_step.main(["--quick", "--json-out", str(out_json), "--md-out", str(out_md)]) == 0
    res = json.loads(out_json.read_text())["results"]
    assert res["substeps_per_period"] * res["plant_timestep_s"] == pytest.approx(2e-3, rel=1e-12)
    # Timings are reported, never compared here (the machine is shared and noisy): each one is measured.
    for physics in ("python", "native"):
        assert math.isfinite(res[f"period_{physics}_median_s"]) and res[f"period_{physics}_median_s"] > 0.0
        assert math.isfinite(res[f"mj_step_{physics}_median_s"]) and res[f"mj_step_{physics}_median_s"] > 0.0
        assert res[f"twin_real_time_factor_{physics}"] == pytest.approx(
            2e-3 / res[f"period_{physics}_median_s"]
        )
    assert math.isfinite(res["mj_step_bare_median_s"]) and res["mj_step_bare_median_s"] > 0.0
    assert "Twin.step" in out_md.read_text()


def test_sweep_throughput_quick(tmp_path):
    from benchmarks import sweep_throughput

    out_json, out_md = tmp_path / "sweep.json", tmp_path / "sweep.md"
    assert sweep_throughput.main(["--quick", "--json-out", str(out_json), "--md-out", str(out_md)]) == 0
    res = json.loads(out_json.read_text())["results"]
    assert [(r["engine"], r["workers"]) for r in res["runs"]] == [("local", 1), ("local", 2), ("dask", 2)]
    assert all(r["samples"] == 4 and r["failed_samples"] == 0 for r in res["runs"])
    assert set(res["median_samples_per_min"]) == {"local_x1", "local_x2", "dask_x2"}
    assert "Speed-up" in out_md.read_text()


def test_readme_table_replaces_only_the_marked_block(tmp_path):
    from benchmarks import readme_table

    readme = tmp_path / "README.md"
    readme.write_text(f"# title\n\nbefore\n{readme_table.START}\nold\n{readme_table.END}\nafter\n")
    assert readme_table.main(["--readme", str(readme)]) == 0
    text = readme.read_text()
    assert text.startswith("# title\n\nbefore\n") and text.endswith(f"{readme_table.END}\nafter\n")
    assert "\nold\n" not in text
    table_rows = [line for line in text.splitlines() if line.startswith("| ")]
    assert len(table_rows) == 1 + len(readme_table.rows()[0])  # header + one row per figure found
    readme.write_text("no markers\n")
    assert readme_table.main(["--readme", str(readme)]) == 2
    assert readme.read_text() == "no markers\n"
