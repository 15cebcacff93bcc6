"""The run figure drawn by a second process that imports matplotlib while the run computes.

``pam-axis run`` spends about half a second of CPU importing matplotlib and another drawing ``figure.png``;
neither is needed before the run has finished. :class:`FigureProcess` starts ``python -m
pam_axis.scenarios.outputs.figure_process`` when the command line has been accepted: it imports the figure
module (matplotlib) on another CPU while this process simulates, then waits on its standard input for the
series. :meth:`FigureProcess.draw` sends it the series and waits for the figure it writes
(:func:`~pam_axis.scenarios.outputs.figure.plot_run`, the same drawing). If that process cannot be started or
does not report the figure written, the figure is drawn here instead
(:func:`~pam_axis.scenarios.outputs.results.default_figure`), so a bad series fails with the error it always
had. The process is stopped when the block ends (also on an error or an interrupt) and ends by itself when
its standard input closes.
"""

from __future__ import annotations

import pickle
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

#: What the process writes on its standard output once the figure is written.
DONE = b"figure written\n"


class FigureProcess:
    """A process, started on entering the block, that draws one run figure when asked."""

    def __init__(self) -> None:
        self._proc: subprocess.Popen[bytes] | None = None

    def __enter__(self) -> FigureProcess:
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", __name__],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
            )
        except OSError:
            self._proc = None
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._stop()

    def _stop(self) -> None:
        proc, self._proc = self._proc, None
        if proc is None:
            return
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        for stream in (proc.stdin, proc.stdout):
            if stream is not None:
                stream.close()

    def draw(
        self,
        series: Mapping[str, Any],
        path: Path,
        title: str | None = None,
        events: Sequence[tuple[float, str]] = (),
    ) -> None:
        """Write the run figure to ``path`` as :func:`pam_axis.scenarios.outputs.results.default_figure` does.

        By the process (once; a second call draws here), or here when the process is not there or fails.
        """
        proc, self._proc = self._proc, None
        done = False
        if proc is not None:
            assert proc.stdin is not None and proc.stdout is not None
            payload = (
                {name: np.asarray(column) for name, column in series.items()},
                str(path),
                title,
                list(events),
            )
            try:
                proc.stdin.write(pickle.dumps(payload, protocol=pickle.HIGHEST_PROTOCOL))
                proc.stdin.close()
                done = proc.stdout.read() == DONE
            except OSError:
                done = False
            self._proc = proc
            self._stop()
        if not done:
            from pam_axis.scenarios.outputs.results import default_figure

            default_figure(series, path, title=title, events=events)


def main() -> int:
    """Import the figure module, read (series, path, title, events) from stdin, write the figure."""
    from pam_axis.scenarios.outputs.figure import plot_run

    try:
        series, path, title, events = pickle.load(sys.stdin.buffer)  # from the parent process only
    except EOFError:  # the parent ended or drew no figure
        return 1
    plot_run(series, path, title=title, events=events)
    sys.stdout.buffer.write(DONE)
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
