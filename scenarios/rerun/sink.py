"""Where a run's Rerun recording goes: the sink the command line asks for; an atomic ``--save`` file.

The flags are those of :func:`rerun.script_add_args` (``--save/--serve/--connect/--url/--stdout``) plus
an optional ``--spawn``. Unlike :func:`rerun.script_setup`, nothing is recorded when no flag asks for it, and
each run gets a recording stream of its own (``rr.RecordingStream("pam_axis", recording_id=...)``) rather than
the process-global one.
"""

from __future__ import annotations

import uuid
from pathlib import Path
from types import TracebackType
from typing import Any

import rerun as rr
import rerun.blueprint as rrb

from pam_axis.atomic import PendingFile, Reservation, reserve
from pam_axis.errors import InputError
from pam_axis.scenarios.rerun import blueprint as bp

#: Application id of every pam-axis recording.
APPLICATION_ID = "pam_axis"


def wants_recording(args: Any) -> bool:
    """Whether the command line asks for a Rerun sink (--save, --spawn, --serve, --connect or --stdout)."""
    return bool(
        getattr(args, "save", None)
        or getattr(args, "spawn", False)
        or getattr(args, "serve", False)
        or getattr(args, "connect", None)
        or getattr(args, "stdout", False)
    )


class RunRecording:
    """A run's recording stream and its sink; a ``--save`` file is written atomically (temp + rename).

    Use as a context manager: on a normal exit the stream is closed and a saved file moved into place; on an
    exception (also Ctrl-C) the partial file, and any directory made for it, is removed.

    Attributes
    ----------
    rec : rerun.RecordingStream
        The stream to log to.
    save_path : pathlib.Path or None
        The ``.rrd`` file once committed (``--save``), else ``None``.
    url : str or None
        The gRPC address served (``--serve``), else ``None``.
    """

    def __init__(self, rec: rr.RecordingStream) -> None:
        self.rec = rec
        self.save_path: Path | None = None
        self.url: str | None = None
        self._pending: PendingFile | None = None
        self._reservation: Reservation | None = None
        self._closed = False

    def _save(self, path: Path, blueprint: rrb.Blueprint | None, overwrite: bool) -> None:
        self._reservation = reserve(
            path, flag="--save", kind="file", existing="replace" if overwrite else "refuse"
        )
        self.save_path = path
        self._pending = self._reservation.pending_file()
        self.rec.save(self._pending.temp, default_blueprint=blueprint)

    def close(self, commit: bool = True) -> None:
        """Close the stream; move a saved file into place (``commit``) or delete it."""
        if self._closed:
            return
        self._closed = True
        try:
            self.rec.disconnect()
            if self._pending is None or self.save_path is None:
                return
            if commit:
                self._pending.commit()
                return
            self._pending.discard()
            self.save_path = None
        finally:
            if self._reservation is not None:
                self._reservation.release()  # also removes a directory made for the file that stayed empty

    def __enter__(self) -> RunRecording:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close(commit=exc_type is None)


def open_recording(
    args: Any,
    *,
    recording_id: str | uuid.UUID | None = None,
    name: str | None = None,
    blueprint: rrb.Blueprint | None = None,
) -> RunRecording | None:
    """Open one recording for a run with the sink the command line asks for; ``None`` if it asks for none.

    Parameters
    ----------
    args
        Parsed arguments with the attributes of :func:`rerun.script_add_args` (``save``, ``serve``,
        ``connect``, ``url``, ``stdout``) and optionally ``spawn``. ``connect`` may be a flag (then ``url`` or
        the default viewer address is used) or the URL itself. One sink is used, in the order stdout, serve,
        connect, save, spawn. A ``--save`` path is checked and reserved like an output directory
        (:func:`pam_axis.atomic.reserve`): an existing file is replaced only with an ``overwrite`` attribute
        that is true (``--overwrite``); missing directories are made (and removed again if the run fails).
        With an ``out`` attribute (the run's ``--out``), the ``--save`` file must lie outside it.
    recording_id
        The run's id (default: a fresh UUID), so that every run is a recording of its own.
    name
        The recording name shown in the viewer.
    blueprint
        The default layout (default: :func:`pam_axis.scenarios.rerun.blueprint.make_blueprint`). A ``--save``
        file gets a layout when it opens only if one is given here; otherwise its one layout is the one
        :func:`pam_axis.scenarios.rerun.log.log_run` sends, fitted to the run (a layout costs a few
        milliseconds to build and send, and the file is only kept once the run is logged).

    Raises
    ------
    InputError
        If ``--save`` does not end in ``.rrd``, names a directory, lies inside ``--out``, exists (without
        ``overwrite``), or cannot be written (:class:`pam_axis.atomic.OutputError`); an
        :class:`~pam_axis.errors.InputError` is a ``ValueError``.
    """
    if not wants_recording(args):
        return None
    save = getattr(args, "save", None)
    connect = getattr(args, "connect", None)
    stdout, serve = getattr(args, "stdout", False), getattr(args, "serve", False)
    if save and not (stdout or serve or connect):
        path = Path(save)
        if path.suffix != ".rrd":
            raise InputError(f"--save {save}: the file name must end in .rrd")
        if path.is_dir():
            raise InputError(f"--save {save}: is a directory")
        out = getattr(args, "out", None)
        if out and path.resolve().is_relative_to(Path(out).resolve()):
            raise InputError(f"--save {save}: must lie outside --out {out} (that directory is written whole)")
    else:
        save = None
    layout = blueprint if blueprint is not None or save else bp.make_blueprint()
    rec = rr.RecordingStream(
        APPLICATION_ID, recording_id=recording_id if recording_id is not None else uuid.uuid4()
    )
    run = RunRecording(rec)
    try:
        if stdout:
            rec.stdout(default_blueprint=layout)
        elif serve:
            run.url = rec.serve_grpc(default_blueprint=layout)
            rr.serve_web_viewer(open_browser=False, connect_to=run.url)
        elif connect:
            url = connect if isinstance(connect, str) else getattr(args, "url", None)
            rec.connect_grpc(url, default_blueprint=layout)
        elif save:
            run._save(Path(save), layout, overwrite=bool(getattr(args, "overwrite", False)))
        else:
            rec.spawn(default_blueprint=layout)
        if name:
            rec.send_recording_name(name)
    except BaseException:  # also Ctrl-C / SIGTERM while the sink opens: no partial file is left
        run.close(commit=False)
        raise
    return run
