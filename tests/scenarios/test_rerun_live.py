"""A live Rerun sink gets the run in chunks while it is computed, with the same samples as the saved file.

``--stdout`` is the live sink that can be read back here (no viewer on a headless machine): the recording
streams to standard output while the metrics table goes to standard error.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from rerun.chunk import RrdReader

from pam_axis.scenarios.rerun import blueprint as bp

REPO = Path(__file__).resolve().parents[2]
CLI = (sys.executable, "-m", "pam_axis.scenarios.cli.main")


def test_stdout_sink_streams_the_run_in_chunks(tmp_path: Path) -> None:
    rrd, out = tmp_path / "live.rrd", tmp_path / "out"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    with rrd.open("wb") as fh:
        proc = subprocess.run(
            [*CLI, "run", "nominal", "--duration-s", "1.2", "--stdout", "--out", str(out)],
            cwd=REPO,
            env=env,
            stdout=fh,
            stderr=subprocess.PIPE,
            text=False,
            timeout=300,
            check=False,
        )
    assert proc.returncode == 0, proc.stderr.decode()[-2000:]
    assert b"max position error" in proc.stderr  # the table went to stderr, not into the stream

    rows, chunks = 0, 0
    translations: list[tuple[float, float]] = []
    for chunk in RrdReader(rrd).stream():
        if chunk.entity_path == f"/{bp.CARRIAGE}" and not chunk.is_static:
            batch = chunk.to_record_batch()
            chunks += 1
            rows += batch.num_rows
            times = (np.asarray(batch.column("sim_time").cast("int64")) * 1e-9).tolist()  # ns -> s
            xs = [v[0][0] for v in batch.column("Transform3D:translation").to_pylist()]
            translations.extend(zip(times, xs, strict=True))
    with (out / "timeseries.csv").open() as fh:
        series = list(csv.DictReader(fh))
    assert rows == len(series) == 600
    assert chunks >= 3  # 600 samples streamed 250 at a time, not one chunk at the end
    translations.sort()
    np.testing.assert_allclose([t for t, _ in translations], [float(r["t_s"]) for r in series], atol=1e-9)
    np.testing.assert_allclose(
        [x for _, x in translations], [float(r["z_m"]) for r in series], rtol=1e-6, atol=1e-7
    )
