"""Atomic writes: a file or a directory is complete at its name, or absent; output paths checked up front.

Everything is written under a unique hidden temporary name in the target's own directory (so the final rename
never crosses a file system) and renamed into place only once complete. The result gets the permissions the
umask gives a new file (``0o666 & ~umask``) or directory (``0o777 & ~umask``), as with a plain ``open``;
on any error, Ctrl-C and SIGTERM included, the temporary file or directory is removed and the exception
propagates.

Temporary names are ``.NAME.PID.XXXXXXXX.partial`` and carry the writer's process id: what a killed writer
(SIGKILL, a power cut) leaves behind is removed by the next writer into the same directory, once the process
of that id is gone.

A command checks its output path with :func:`check_output` before any work, and reserves it with
:func:`reserve` for the length of the work: the reservation is an ``fcntl.flock`` lock on ``.NAME.lock`` in
the target's directory (removed again when the reservation ends), so a second process writing the same output
is refused at once instead of mixing its files with the first one's. :meth:`Reservation.directory` replaces a
previous result (``existing="replace"``, the ``--overwrite`` of the commands) atomically: the new directory is
exchanged with the old one in one ``renameat2(RENAME_EXCHANGE)`` (Linux), or, where that is not available,
the old one is renamed aside and the new one renamed in; the old one is deleted only once the new one is in
place.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Collection, Iterator
from pathlib import Path
from typing import BinaryIO, Literal

from pam_axis.errors import InputError

__all__ = [
    "OutputError",
    "PendingFile",
    "Reservation",
    "atomic_file",
    "check_output",
    "clean_debris",
    "reserve",
    "umask",
    "write_file",
]

#: Longest file name most file systems allow, bytes (used where ``pathconf`` cannot tell).
NAME_MAX = 255
#: What the temporary name adds to a target's name: ``.`` NAME ``.`` PID (up to 7 digits on Linux) ``.``
#: 8 random characters ``.partial``.
TEMP_NAME_EXTRA = 1 + 1 + 7 + 1 + 8 + len(".partial")
_TEMP_NAME = re.compile(r"\.(?P<name>.+)\.(?P<pid>[0-9]+)\.[a-z0-9_]{8}\.partial")
_LOCK_SUFFIX = ".lock"
_LOCK_NAME = re.compile(r"\.(?P<name>.+)\.lock")

Kind = Literal["dir", "file"]
Existing = Literal["refuse", "replace", "keep"]


class OutputError(InputError):
    """The output location cannot be used (exists and is not empty, is a file, cannot be written, ...)."""


def umask() -> int:
    """Read the process's current umask (read without changing it for longer than the call)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


# ------------------------------------------------------------------------------------------- debris


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True  # another user's process (or not a pid): keep its files
    return True


def _remove_stale_lock(path: Path) -> bool:
    """Remove a ``.NAME.lock`` file that no process holds and whose recorded owner is gone."""
    try:
        fd = os.open(path, os.O_RDWR | os.O_CLOEXEC | os.O_NOFOLLOW)
    except OSError:
        return False
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            return False  # held: a writer is at work
        owner = os.read(fd, 32).decode(errors="replace").strip()
        if not owner.isdigit() or _pid_alive(int(owner)):
            return False  # not one of ours, or its owner may still come back to it
        if not os.path.samestat(os.fstat(fd), os.stat(path)):
            return False
        os.unlink(path)  # while locked: a process that opened it meanwhile sees another inode and retries
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


def clean_debris(directory: str | os.PathLike[str]) -> list[Path]:
    """Remove the temporary files and directories that writers which are gone left in ``directory``.

    Only names of the form ``.NAME.PID.XXXXXXXX.partial`` whose process ``PID`` no longer exists are removed,
    and lock files ``.NAME.lock`` that no process holds and whose recorded process is gone; returns what was
    removed. Errors (a directory that cannot be read, an entry of another user) are ignored.
    """
    removed: list[Path] = []
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return removed
    for entry in entries:
        if _LOCK_NAME.fullmatch(entry.name) and entry.is_file(follow_symlinks=False):
            if _remove_stale_lock(Path(entry.path)):
                removed.append(Path(entry.path))
            continue
        match = _TEMP_NAME.fullmatch(entry.name)
        if match is None or _pid_alive(int(match["pid"])):
            continue
        path = Path(entry.path)
        with contextlib.suppress(OSError):
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(path)
            else:
                path.unlink()
            removed.append(path)
    return removed


def _make_temp(target: Path, kind: Kind) -> Path:
    """Make a temporary file or directory for ``target`` in its directory, after clearing the debris there."""
    clean_debris(target.parent)
    prefix, suffix = f".{target.name}.{os.getpid()}.", ".partial"
    if kind == "dir":
        return Path(tempfile.mkdtemp(dir=target.parent, prefix=prefix, suffix=suffix))
    fd, name = tempfile.mkstemp(dir=target.parent, prefix=prefix, suffix=suffix)
    os.close(fd)
    return Path(name)


# -------------------------------------------------------------------------------- single files


class PendingFile:
    """A new file under a unique temporary name next to ``target``; :meth:`PendingFile.commit` moves it there.

    For writers that need a path rather than an open file (a Rerun ``.rrd`` recording). The temporary file
    exists (empty) from construction on; :meth:`discard` removes it.

    Parameters
    ----------
    target : str or os.PathLike
        The final path; its directory must exist. An existing file there is replaced on commit.
    """

    def __init__(self, target: str | os.PathLike[str]) -> None:
        self.target = Path(target)
        self.temp = _make_temp(self.target, "file")

    def commit(self, replace: bool = True) -> Path:
        """Give the file the umask's permissions and rename it to the target; returns the target.

        Parameters
        ----------
        replace : bool
            Replace a file at the target (False: refuse one that appeared meanwhile, exclusively: of two
            writers of one name, the second is refused instead of replacing the first one's file).

        Raises
        ------
        OutputError
            ``replace=False`` and the target exists (the temporary file is removed).
        """
        try:
            os.chmod(self.temp, 0o666 & ~umask())
            if replace:
                os.replace(self.temp, self.target)
            else:
                try:
                    os.link(self.temp, self.target)  # fails if the target exists, atomically
                except FileExistsError:
                    raise OutputError(
                        f"{self.target}: another process wrote it meanwhile; nothing written (give "
                        "--overwrite to replace it)"
                    ) from None
                self.discard()
        except BaseException:
            self.discard()
            raise
        return self.target

    def discard(self) -> None:
        """Remove the temporary file (if it is still there)."""
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.temp)


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike[str], replace: bool = True) -> Iterator[BinaryIO]:
    """Open a temporary file for binary writing that replaces ``path`` when the block ends without error.

    ``replace=False``: a file that exists at ``path`` by then is not replaced (:meth:`PendingFile.commit`).
    """
    pending = PendingFile(path)
    try:
        with open(pending.temp, "wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException:
        pending.discard()
        raise
    pending.commit(replace)


def write_file(path: str | os.PathLike[str], data: str | bytes, replace: bool = True) -> Path:
    """Write ``data`` (text as UTF-8) to ``path`` atomically; returns the path.

    ``replace=False``: refuse (:class:`OutputError`) a file that exists at ``path`` by the time it is written.
    """
    with atomic_file(path, replace) as fh:
        fh.write(data.encode("utf-8") if isinstance(data, str) else data)
    return Path(path)


# ---------------------------------------------------------------------------------- the check


def _name_max(directory: Path) -> int:
    try:
        return int(os.pathconf(directory, "PC_NAME_MAX"))
    except (OSError, ValueError):
        return NAME_MAX


def _short(text: str, n: int = 24) -> str:
    return text if len(text) <= n else f"{text[:n]}..."


def _writable(directory: Path) -> str | None:
    """Why a new entry cannot be made in ``directory`` (``None`` if it can).

    ``os.access`` asks the kernel with the process's effective ids: root passes any permission bits (as it
    would when writing), a read-only file system refuses everyone.
    """
    with contextlib.suppress(OSError):
        if os.statvfs(directory).f_flag & os.ST_RDONLY:
            return "read-only file system"
    if not os.access(directory, os.W_OK | os.X_OK, effective_ids=os.access in os.supports_effective_ids):
        return "permission denied"
    try:  # what the permission bits do not tell (/proc, /sys, a full or odd file system): try it
        fd, name = tempfile.mkstemp(dir=directory, prefix=f".probe.{os.getpid()}.", suffix=".partial")
    except OSError as exc:
        return exc.strerror or type(exc).__name__
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(name)
    return None


def check_output(
    path: str | os.PathLike[str],
    *,
    flag: str = "--out",
    kind: Kind = "dir",
    existing: Existing = "refuse",
    replaceable: Collection[str] | None = None,
    make_parents: bool = True,
    overwrite_flag: str | None = "--overwrite",
) -> Path:
    """Check before any work that ``path`` can take a command's output; returns the path to write.

    Parameters
    ----------
    path : str or os.PathLike
        The output directory (``kind="dir"``) or file (``kind="file"``) as the user gave it.
    flag : str
        The option that named it, for the messages.
    kind : {"dir", "file"}
        What is written there.
    existing : {"refuse", "replace", "keep"}
        What to do with an existing result: refuse it (a directory must be absent or empty, a file absent),
        replace it (``--overwrite``), or keep writing into it (``--resume``; a directory must exist).
    replaceable : collection of str, optional
        With ``existing="replace"``: the names a directory may hold to be replaced (the files the command
        writes), so that ``--overwrite`` never deletes anything it did not write. An entry of such a name that
        is not a regular file (a folder named ``figure.png``, a symbolic link) is not the command's either and
        is refused too. ``None``: any.
    make_parents : bool
        Missing folders above ``path`` may be made (False: refused, for a file written only at the end).
    overwrite_flag : str or None
        The option that replaces an existing result, named in the message that refuses one (None: the
        command has none).

    Returns
    -------
    pathlib.Path
        The absolute path to write. A symbolic link to a directory (or, for a file, to a file) is followed:
        the result is written at the place the link points to and the link is left as it is. A link that
        points nowhere is refused.

    Raises
    ------
    OutputError
        One line naming the path and the problem: empty, a name longer than the file system allows, a
        symbolic link that points nowhere, the working directory or one above it (it would be replaced
        whole), a path through a file, a directory that cannot be written, or an existing result that
        ``existing`` does not allow.
    """
    text = os.fspath(path)
    what = "directory" if kind == "dir" else "file"
    if not text.strip():
        raise OutputError(f"{flag} is empty: name a {what}")
    if "\0" in text:
        raise OutputError(f"{flag} {text!r}: contains a NUL character")
    given = Path(text)
    shown = f"{flag} {_short(text, 80)}"
    parts = [p for p in given.parts if p not in ("/", "")]
    for part in parts:
        if len(os.fsencode(part)) > NAME_MAX:
            raise OutputError(
                f"{shown}: the name {_short(part)!r} is {len(os.fsencode(part))} bytes long; "
                f"file systems allow at most {NAME_MAX}"
            )
    target = Path(os.path.abspath(given)) if not given.is_absolute() else given
    if target.is_symlink():
        if not target.exists():
            raise OutputError(f"{shown}: is a symbolic link to {os.readlink(target)}, which does not exist")
        target = target.resolve()
    cwd = Path.cwd().resolve()
    real = target.resolve() if target.exists() else target
    if cwd.is_relative_to(real):
        raise OutputError(
            f"{shown}: is the working directory{' or one above it' if real != cwd else ''} and would be "
            f"replaced whole; name a new {what} inside it"
        )
    if real == Path(real.anchor):
        raise OutputError(f"{shown}: is the root directory; name a new {what}")
    ancestor = target.parent
    if not make_parents and not ancestor.exists():
        raise OutputError(f"{shown}: no such directory {ancestor}")
    while not ancestor.exists():
        if ancestor.is_symlink():
            raise OutputError(
                f"{shown}: {ancestor} is a symbolic link to {os.readlink(ancestor)}, which does not exist"
            )
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputError(f"{shown}: {ancestor} is a file, not a directory")
    limit = _name_max(ancestor) - TEMP_NAME_EXTRA
    size = len(os.fsencode(target.name))
    if size > limit:
        raise OutputError(
            f"{shown}: the name {_short(target.name)!r} is {size} bytes long; at most {limit} are possible "
            f"(the file system allows {limit + TEMP_NAME_EXTRA}, the temporary name adds {TEMP_NAME_EXTRA})"
        )
    why = _writable(ancestor)
    if why is not None:
        raise OutputError(f"{shown}: cannot write in {ancestor} ({why})")
    if not target.exists():
        if existing == "keep":
            raise OutputError(f"{shown}: does not exist")
        return target
    if kind == "file":
        if target.is_dir():
            raise OutputError(f"{shown}: is a directory")
        if not target.is_file():
            raise OutputError(f"{shown}: exists and is not a regular file")
        if existing == "refuse":
            hint = f"give {overwrite_flag} to replace it, or " if overwrite_flag else ""
            raise OutputError(f"{shown}: exists ({hint}choose another name)")
        return target
    if not target.is_dir():
        raise OutputError(f"{shown}: exists and is not a directory")
    entries = sorted(os.listdir(target))
    if not entries or existing == "keep":
        return target
    if existing == "refuse":
        hint = f"give {overwrite_flag} to replace it, or " if overwrite_flag else ""
        raise OutputError(f"{shown}: directory exists and is not empty ({hint}choose a new one)")
    foreign = [
        e
        for e in entries
        if replaceable is not None
        and (e not in replaceable or not (target / e).is_file() or (target / e).is_symlink())
    ]
    if foreign:
        raise OutputError(
            f"{shown}: holds files this command does not write ({', '.join(_short(e) for e in foreign[:3])}"
            f"{', ...' if len(foreign) > 3 else ''}): --overwrite replaces only a previous result"
        )
    why = _writable(target)
    if why is not None:
        raise OutputError(f"{shown}: cannot replace it ({why})")
    return target


# ---------------------------------------------------------------------------------- reservation


def _renameat2_exchange() -> Callable[[Path, Path], bool] | None:
    """Bind ``renameat2(RENAME_EXCHANGE)`` (Linux): ``exchange(a, b)`` swaps two paths atomically.

    ``exchange`` returns False where the file system does not support it; ``None`` is returned where the C
    library has no ``renameat2``.
    """
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    at_fdcwd, rename_exchange = -100, 2

    def exchange(a: Path, b: Path) -> bool:
        if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
            return True
        err = ctypes.get_errno()
        if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
            return False
        raise OSError(err, os.strerror(err), os.fspath(b))

    return exchange


#: Atomic exchange of two paths, or ``None`` (then the two-rename fallback is used).
exchange_paths = _renameat2_exchange()


def _replace_dir(new: Path, target: Path, flag: str) -> None:
    """Put the complete directory ``new`` at ``target``; a previous ``target`` stays until then."""
    if not target.exists() or (target.is_dir() and not any(target.iterdir())):
        try:
            os.rename(new, target)  # POSIX rename replaces an empty directory
            return
        except OSError as exc:
            if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                raise
            raise OutputError(
                f"{flag} {target}: another process filled it while this one ran; nothing written"
            ) from None
    old: Path | None = None
    if exchange_paths is not None and exchange_paths(new, target):
        old = new  # the previous result now sits at the temporary name
    else:
        old = _make_temp(target, "dir")
        os.rename(target, old)  # the previous result, aside (renamed onto the empty placeholder)
        os.rename(new, target)
    shutil.rmtree(old, ignore_errors=True)


class Reservation:
    """An output path checked and locked for the length of a command (see :func:`reserve`).

    Parameters
    ----------
    path : pathlib.Path
        The path to write.
    flag : str
        The option that named it (``--out``, ``--save``), for messages.
    kind : str
        What is written there: ``"dir"`` or ``"file"``.
    existing : str
        What is there now (see :func:`check_output`).

    Attributes
    ----------
    path : pathlib.Path
        The path to write (absolute, a symbolic link followed).
    given : pathlib.Path
        The path as the user gave it (for messages).
    existing : str
        See :func:`check_output`.
    """

    def __init__(self, path: Path, flag: str, kind: Kind, existing: Existing) -> None:
        self.path, self.flag, self.kind, self.existing = path, flag, kind, existing
        self.given = path
        self._made: list[Path] = []
        parent = path.parent
        while not parent.exists():
            self._made.append(parent)  # innermost first
            parent = parent.parent
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            self._remove_made()
            raise OutputError(f"{flag} {path}: cannot create {path.parent} ({exc.strerror})") from None
        self._lock_path = path.with_name(f".{path.name}{_LOCK_SUFFIX}")
        self._fd: int | None = None
        try:
            self._fd = self._lock()
            clean_debris(path.parent)
        except BaseException:
            self._remove_made()
            raise

    def _lock(self) -> int:
        while True:
            fd = os.open(self._lock_path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                owner = os.read(fd, 32).decode(errors="replace").strip()
                os.close(fd)
                raise OutputError(
                    f"{self.flag} {self.path}: another pam-axis process{f' (pid {owner})' if owner else ''} "
                    "is writing it; wait for it to finish or choose another"
                ) from None
            except BaseException:
                os.close(fd)
                raise
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self._lock_path))
            except FileNotFoundError:
                same = False
            if not same:  # the previous holder removed it between our open and our lock: try again
                os.close(fd)
                continue
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            return fd

    def _remove_made(self) -> None:
        for directory in self._made:
            with contextlib.suppress(OSError):
                directory.rmdir()

    def release(self) -> None:
        """Remove the lock (and any directory made for the output that stayed empty)."""
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.unlink(self._lock_path)  # while still locked: a waiting process re-checks the inode
            os.close(self._fd)
            self._fd = None
        self._remove_made()

    def __enter__(self) -> Reservation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    @contextlib.contextmanager
    def directory(self) -> Iterator[Path]:
        """Give a temporary directory to fill, put at ``path`` when the block ends without error.

        A previous result there is replaced (``existing="replace"``) only once the new one is complete; on an
        error the temporary directory is removed and the previous result is left as it was.
        """
        tmp = _make_temp(self.path, "dir")
        try:
            yield tmp
            os.chmod(tmp, 0o777 & ~umask())
            _replace_dir(tmp, self.path, self.flag)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise

    def pending_file(self) -> PendingFile:
        """Start a :class:`PendingFile` for ``path`` (its commit replaces a previous file atomically)."""
        return PendingFile(self.path)


def reserve(
    path: str | os.PathLike[str],
    *,
    flag: str = "--out",
    kind: Kind = "dir",
    existing: Existing = "refuse",
    replaceable: Collection[str] | None = None,
    make_parents: bool = True,
) -> Reservation:
    """Check ``path`` (:func:`check_output`) and lock it against other writers until released.

    Missing parent directories are made (and removed again on release if they stayed empty); what killed
    writers left in the target's directory is removed. A path another process holds is refused with one line
    (:class:`OutputError`).
    """
    target = check_output(
        path, flag=flag, kind=kind, existing=existing, replaceable=replaceable, make_parents=make_parents
    )
    reservation = Reservation(target, flag, kind, existing)
    reservation.given = Path(path)
    try:  # checked again under the lock: another process may have written it in between
        check_output(target, flag=flag, kind=kind, existing=existing, replaceable=replaceable)
    except BaseException:
        reservation.release()
        raise
    return reservation
