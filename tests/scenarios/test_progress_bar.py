"""The progress bar of long runs: drawn when enabled, silent (and without tqdm) when not."""

from __future__ import annotations

import io

from pam_axis.scenarios.cli.progress import ProgressBar


def test_an_enabled_bar_draws_the_progress_of_the_run() -> None:
    stream = io.StringIO()
    with ProgressBar(2.0, label="nominal", stream=stream, enabled=True, min_interval_s=0.0) as bar:
        bar(1.0)
        bar.update(2.0)
    text = stream.getvalue()
    assert "nominal" in text
    assert "100.0 %" in text and "2.00/2.00 s" in text


def test_a_disabled_bar_writes_nothing_and_draws_no_tqdm_bar() -> None:
    stream = io.StringIO()
    with ProgressBar(2.0, label="nominal", stream=stream, enabled=False) as bar:
        bar(1.0)
        bar.update(2.0, total=3.0)
    assert stream.getvalue() == ""
    assert bar._bar is None


def test_the_default_is_off_for_a_stream_that_is_not_a_terminal() -> None:
    stream = io.StringIO()
    with ProgressBar(1.0, label="x", stream=stream) as bar:
        bar(0.5)
    assert not bar.enabled
    assert stream.getvalue() == ""
