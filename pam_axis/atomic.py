"""Atomic writes: a file or a directory is complete at its name, or absent.

Everything is written under a unique hidden temporary name in the target's own directory (so the final rename
never crosses a file system) and renamed into place only once complete. The result gets the permissions the
umask gives a new file (``0o666 & ~umask``) or directory (``0o777 & ~umask``), as with a plain ``open``;
on any error, Ctrl-C included, the temporary file or directory is removed and the exception propagates.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

__all__ = ["PendingFile", "atomic_dir", "atomic_file", "umask", "write_file"]


def umask() -> int:
    """Read the process's current umask (read without changing it for longer than the call)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


class PendingFile:
    """A new file under a unique temporary name next to ``target``; :meth:`commit` renames it into place.

    For writers that need a path rather than an open file (a Rerun ``.rrd`` recording). The temporary file
    exists (empty) from construction on; :meth:`discard` removes it.

    Parameters
    ----------
    target : str or os.PathLike
        The final path; its directory must exist.
    """

    def __init__(self, target: str | os.PathLike[str]) -> None:
        self.target = Path(target)
        fd, name = tempfile.mkstemp(dir=self.target.parent, prefix=f".{self.target.name}.", suffix=".partial")
        os.close(fd)
        self.temp = Path(name)

    def commit(self) -> Path:
        """Give the file the umask's permissions and rename it to the target; returns the target."""
        try:
            os.chmod(self.temp, 0o666 & ~umask())
            os.replace(self.temp, self.target)
        except BaseException:
            self.discard()
            raise
        return self.target

    def discard(self) -> None:
        """Remove the temporary file (if it is still there)."""
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.temp)


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike[str]) -> Iterator[BinaryIO]:
    """Open a temporary file for binary writing that replaces ``path`` when the block ends without error."""
    pending = PendingFile(path)
    try:
        with open(pending.temp, "wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException:
        pending.discard()
        raise
    pending.commit()


def write_file(path: str | os.PathLike[str], data: str | bytes) -> Path:
    """Write ``data`` (text as UTF-8) to ``path`` atomically; returns the path."""
    with atomic_file(path) as fh:
        fh.write(data.encode("utf-8") if isinstance(data, str) else data)
    return Path(path)


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Give a temporary directory to fill, renamed to ``path`` when the block ends without error.

    ``path`` must be absent or an empty directory (POSIX ``rename`` replaces an empty directory). Missing
    parent directories are made; on an error they are removed again with the temporary directory.
    """
    out = Path(path)
    made_parents: list[Path] = []
    parent = out.parent
    while not parent.exists():
        made_parents.append(parent)  # innermost first
        parent = parent.parent
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.", suffix=".partial"))
    try:
        yield tmp
        os.chmod(tmp, 0o777 & ~umask())
        os.rename(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        for p in made_parents:
            with contextlib.suppress(OSError):
                p.rmdir()
        raise
