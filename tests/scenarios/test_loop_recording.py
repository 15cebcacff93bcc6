"""The closed loop's recorded series: the block-filled reference columns equal the reference per sample."""

from __future__ import annotations

import numpy as np

from pam_axis.control.controller import Controller, ControllerConfig
from pam_axis.control.trajectory import Reference
from pam_axis.scenarios.closed_loop.loop import COLUMNS, simulate
from pam_axis.twin.params import PlantParameters
from pam_axis.twin.plant import Twin


def test_reference_and_mean_pressure_columns_match_the_per_sample_values() -> None:
    ref = Reference.plan(
        start_m=-0.1, waypoints_m=[0.1], dwell_s=0.1, max_velocity=0.8, max_acceleration=3.0, max_jerk=30.0
    )
    twin = Twin(PlantParameters(), seed=0)
    ctrl = Controller(ControllerConfig(), ref)
    seen: list[int] = []

    def on_rows(cols, rows) -> None:  # what a live viewer gets: every column filled so far
        assert np.isfinite(np.column_stack([cols[c][:rows] for c in COLUMNS])).all()
        seen.append(rows)

    with twin:
        twin.reset(-0.1, *twin.equilibrium_pressures(-0.1, 4e5))
        out = simulate(twin, ctrl, 0.6, on_rows=on_rows, rows_every=70)
    s = out.series
    assert list(s) == list(COLUMNS) and not out.diverged
    for k, t in enumerate(s["t_s"]):
        point = ref.at(t)
        assert s["z_ref_m"][k] == np.float64(point.z) or abs(s["z_ref_m"][k] - point.z) <= 1e-12
        assert abs(s["p_mean_ref_pa"][k] - point.p_mean) <= 1e-12 * point.p_mean
    np.testing.assert_array_equal(s["p_mean_pa"], 0.5 * (s["p_left_pa"] + s["p_right_pa"]))
    assert np.isfinite(np.column_stack([s[c] for c in COLUMNS])).all()
    assert seen[:4] == [70, 140, 210, 280] and seen[-1] == len(s["t_s"])
