"""numba's on-disk cache of the project's compiled kernels, keyed on every source they are compiled from.

numba validates a cached function against its own source file only: an edit in a function it calls from
another file (the shared physics in ``twin/physics``) would leave stale machine code in use. Here a module
that compiles kernels declares its *source group* - the files its kernels are compiled from, plus any extra
key (e.g. MuJoCo's struct layout that the native callbacks are compiled against) - with :func:`declare`. A
cache locator (tried before numba's own) gives every kernel of the group the digest of the whole group as its
source stamp: when any of those files changes, numba sees a stale stamp and compiles afresh, overwriting the
old entry. Nothing is deleted at import, and a group whose sources did not change loads its cache.

The cache sits where numba puts it by default: ``__pycache__`` beside the source, or ``NUMBA_CACHE_DIR`` when
set, or numba's user-wide cache directory when the source tree is read-only.

Processes that start on a cold cache at once (a sweep's workers, two runs started together) would compile the
same kernels at the same time and write their cache entries over each other, which numba does not guard
against (entries of one kernel and of the kernels it calls can then come from different processes). The code
that compiles the kernels - building a controller, loading the native twin callbacks - does so inside
:func:`compile_lock`, an inter-process lock per *unit* of kernels compiled together (``"twin"``,
``"control"``, ``"control-sample"``): one process compiles a unit and writes it to the cache, the others wait
and load it.

A cold start compiles on two CPUs: when the controller's kernels are not yet in the cache
(:func:`is_compiled`, a marker per unit keyed on the group's digest), building it starts a background process
(:func:`in_background`) that compiles the units needed only later - the sample kernels and the twin's
callbacks - under their locks, while the run's own process compiles the NMPC; it then takes those units'
locks, which waits for the background process, and loads them. A warm cache starts no process.

While the lock is held, a listener on numba's compile events (:class:`CompileLog`) tells the user when kernels
are being compiled, not loaded: one line on stderr (:data:`COMPILE_MESSAGE`) at the first compile, then a
count of the kernels compiled (drawn by :mod:`tqdm`, on a terminal only). A warm cache compiles nothing and
prints nothing. The log also keeps the compile time of each module (the CPU time spent in its kernels, less
that of the kernels they call), which ``benchmarks/cold_start.py`` reports.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, TextIO

import numba
from numba.core import caching, config
from numba.core import event as numba_event
from numba.core.caching import _CacheLocator

# numba made its locators public (no underscore) after 0.59; the declared lower bound has the old names.
InTreeCacheLocator = getattr(caching, "InTreeCacheLocator", None) or caching._InTreeCacheLocator
UserProvidedCacheLocator = (
    getattr(caching, "UserProvidedCacheLocator", None) or caching._UserProvidedCacheLocator
)
UserWideCacheLocator = getattr(caching, "UserWideCacheLocator", None) or caching._UserWideCacheLocator

#: Real path of a source file -> (its group's files, extra key).
_GROUPS: dict[str, tuple[tuple[Path, ...], str]] = {}
_DIGESTS: dict[tuple[tuple[Path, ...], str], str] = {}


def declare(files: Iterable[str | os.PathLike[str]], extra: str = "") -> None:
    """Declare a source group: kernels defined in any of ``files`` are keyed on all of them and ``extra``."""
    group = tuple(sorted(Path(f).resolve() for f in files))
    for f in group:
        _GROUPS[str(f)] = (group, extra)


def digest(files: tuple[Path, ...], extra: str = "") -> str:
    """sha256 over the group's file contents, ``extra`` and the numba version."""
    key = (files, extra)
    if key not in _DIGESTS:
        h = hashlib.sha256()
        for f in files:
            h.update(str(f.name).encode())
            h.update(f.read_bytes())
        h.update(extra.encode())
        h.update(numba.__version__.encode())
        _DIGESTS[key] = h.hexdigest()
    return _DIGESTS[key]


class SourceGroupLocator(_CacheLocator):
    """numba cache locator for kernels of a declared source group (see the module docstring)."""

    def __init__(self, py_func, py_file: str, stamp: str, cache_path: str) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._stamp = stamp
        self._cache_path = cache_path

    def get_cache_path(self) -> str:
        return self._cache_path

    def get_source_stamp(self) -> str:
        return self._stamp

    def get_disambiguator(self) -> str:
        return str(self._lineno)

    @classmethod
    def from_function(cls, py_func, py_file: str):
        group = _GROUPS.get(os.path.realpath(py_file))
        if group is None:
            return None
        stamp = digest(*group)
        bases = (UserProvidedCacheLocator, InTreeCacheLocator, UserWideCacheLocator)
        for base in bases:
            if base is UserProvidedCacheLocator and not config.CACHE_DIR:
                continue
            path = base(py_func, py_file).get_cache_path()
            self = cls(py_func, py_file, stamp, path)
            try:
                self.ensure_cache_path()
            except OSError:
                continue
            return self
        return None


#: The line on stderr when a process starts compiling kernels (a cold cache).
COMPILE_MESSAGE = (
    "compiling pam-axis kernels, once per installation: the first run of a controller or of the twin "
    "takes about half a minute on an idle two-CPU machine, longer on a busy one; later runs load them "
    "from the cache"
)


class CompileLog(numba_event.Listener):
    """Listener on numba's ``numba:compile`` events: the message, the progress and the time per module.

    numba sends the event only when it compiles a kernel (not when it loads one from the cache).

    Parameters
    ----------
    stream : TextIO, optional
        Where the message and the progress go (default ``sys.stderr``).
    progress : bool, optional
        Draw a tqdm count of the kernels compiled; default: only if ``stream`` is a terminal.
    """

    def __init__(self, stream: TextIO | None = None, progress: bool | None = None) -> None:
        self.stream = sys.stderr if stream is None else stream
        if progress is None:
            isatty = getattr(self.stream, "isatty", None)
            progress = bool(isatty and isatty())
        self.progress = progress
        #: Kernels compiled.
        self.compiled = 0
        #: Module -> CPU time compiling its kernels, without the kernels they call, s.
        self.seconds: dict[str, float] = {}
        self._stack: list[list[Any]] = []  # [module, start, time of the nested compiles]
        self._bar: Any = None

    def on_start(self, event: Any) -> None:
        """Note a kernel that starts compiling (the message at the first one)."""
        if self.compiled == 0 and not self._stack and self._bar is None:
            print(COMPILE_MESSAGE, file=self.stream, flush=True)
            if self.progress:
                from tqdm import tqdm

                self._bar = tqdm(
                    desc="compiling",
                    file=self.stream,
                    leave=True,
                    bar_format="{desc}: {n} kernels compiled [{elapsed}]",
                )
        dispatcher = event.data.get("dispatcher") if isinstance(event.data, dict) else None
        module = getattr(getattr(dispatcher, "py_func", None), "__module__", None) or "?"
        self._stack.append([module, time.process_time(), 0.0])

    def on_end(self, event: Any) -> None:
        """Note a kernel compiled: its own CPU time to its module, the count one up."""
        if not self._stack:
            return
        module, start, nested = self._stack.pop()
        took = time.process_time() - start
        self.seconds[module] = self.seconds.get(module, 0.0) + took - nested
        if self._stack:
            self._stack[-1][2] += took
        self.compiled += 1
        if self._bar is not None:
            self._bar.update(1)

    def close(self) -> None:
        """End the progress line (if one was drawn)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None


#: The log of the compile lock held now (None while it is not held).
_log: CompileLog | None = None
#: Every kernel compiled in this process under the compile lock: module -> s (see :class:`CompileLog`).
COMPILE_SECONDS: dict[str, float] = {}


@contextlib.contextmanager
def _logging_compiles() -> Iterator[None]:
    global _log
    if _log is not None:  # nested (a block without a lock file is not re-entrant by itself)
        yield
        return
    log = CompileLog()
    _log = log
    try:
        with numba_event.install_listener("numba:compile", log):
            yield
    finally:
        log.close()
        _log = None
        for module, seconds in log.seconds.items():
            COMPILE_SECONDS[module] = COMPILE_SECONDS.get(module, 0.0) + seconds


#: Name of the lock file of :func:`compile_lock` without a unit (in the cache directory).
LOCK_NAME = "pam-axis-compile.lock"
#: Environment variable: ``0`` compiles everything in the run's own process (no :func:`in_background`).
BACKGROUND_ENV = "PAM_AXIS_COMPILE_BACKGROUND"
#: Unit -> how often this process holds its lock now (re-entrant).
_held: dict[str, int] = {}


def _lock_dirs() -> list[Path]:
    dirs = [Path(config.CACHE_DIR)] if config.CACHE_DIR else []
    return [*dirs, Path(__file__).resolve().parent / "__pycache__", Path(tempfile.gettempdir())]


def lock_name(unit: str = "") -> str:
    """Name of the lock file of ``unit`` (:data:`LOCK_NAME` for the unnamed one)."""
    return f"pam-axis-compile-{unit}.lock" if unit else LOCK_NAME


def _open_in_state_dir(name: str, mode: str) -> TextIO | None:
    """Open ``name`` in the first usable folder of :func:`_lock_dirs` (None: no folder usable)."""
    for folder in _lock_dirs():
        try:
            folder.mkdir(parents=True, exist_ok=True)
            return open(folder / name, mode)
        except OSError:
            continue
    return None


@contextlib.contextmanager
def compile_lock(unit: str = "", *, blocking: bool = True) -> Iterator[bool]:
    """Hold the inter-process compile lock of ``unit`` (re-entrant in a process; see the module docstring).

    Each unit of kernels compiled together (``"twin"``, ``"control"``, ...) has its own lock file, so that
    a background process (:func:`in_background`) can compile one unit while this one compiles another.
    ``blocking=False`` does not wait: the block is entered with ``False`` when another process holds the lock
    (then the block should leave the unit to that process), with ``True`` otherwise. Where no lock file can
    be made (no writable directory, no ``fcntl``), the block runs without it. Kernels compiled in the block
    are announced on stderr (:class:`CompileLog`).
    """
    if _held.get(unit):
        _held[unit] += 1
        try:
            yield True
        finally:
            _held[unit] -= 1
        return
    try:
        import fcntl
    except ImportError:  # pragma: no cover - platforms without fcntl
        with _logging_compiles():
            yield True
        return
    handle = _open_in_state_dir(lock_name(unit), "a")  # held across the yield
    if handle is None:
        with _logging_compiles():
            yield True
        return
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
        except BlockingIOError:
            yield False
            return
        _held[unit] = 1
        with _logging_compiles():
            yield True
    finally:
        _held.pop(unit, None)
        handle.close()  # releases the lock


def _marker_name(unit: str, source: str | os.PathLike[str]) -> str:
    group = _GROUPS[os.path.realpath(source)]
    version = f"py{sys.version_info.major}{sys.version_info.minor}"
    return f"pam-axis-compiled-{unit}-{version}-{digest(*group)[:20]}"


def is_compiled(unit: str, source: str | os.PathLike[str]) -> bool:
    """Whether ``unit`` is cached for the current sources of the group of ``source`` (:func:`mark_compiled`).

    A marker beside the lock files, keyed on the group's digest: it only decides whether a cold start
    compiles in the background too (:func:`in_background`), what numba loads is decided by numba's cache.
    """
    name = _marker_name(unit, source)
    for folder in _lock_dirs():  # the folder that mark_compiled writes into: the first usable one
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(folder, os.W_OK):
            return (folder / name).exists()
    return False


def mark_compiled(unit: str, source: str | os.PathLike[str]) -> None:
    """Note that ``unit`` is in the cache for the current sources of the group of ``source``."""
    handle = _open_in_state_dir(_marker_name(unit, source), "w")
    if handle is not None:
        handle.close()


def background_enabled() -> bool:
    """Whether a cold start may compile in another process: two CPUs or more, and not switched off.

    ``PAM_AXIS_COMPILE_BACKGROUND=0`` switches it off (:data:`BACKGROUND_ENV`); a background process itself
    starts none.
    """
    if os.environ.get(BACKGROUND_ENV, "1").strip() == "0":
        return False
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        cpus = os.cpu_count() or 1
    return cpus >= 2


@contextlib.contextmanager
def in_background(module: str, args: Iterable[str] = ()) -> Iterator[subprocess.Popen[bytes]]:
    """Run ``python -m module ARGS`` beside the block: kernels compiled in another process (a cold start).

    The process compiles units of kernels that the block needs only later, each under its unit's
    :func:`compile_lock` (taken without waiting), and writes them to the cache; the block compiles the rest
    meanwhile, and takes a unit's lock before it uses that unit's kernels, so it waits for them and loads
    them. Its output is discarded (the block's own process prints the one compile message). On leaving the
    block normally it is waited for; on an error or an interrupt (``KeyboardInterrupt``) it is stopped and
    waited for. It also stops by itself when its standard input closes (this process ended).
    """
    env = dict(os.environ)
    env[BACKGROUND_ENV] = "0"
    proc = subprocess.Popen(
        [sys.executable, "-m", module, *args],
        stdin=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    try:
        yield proc
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:  # pragma: no cover - a process that ignores SIGTERM
                proc.kill()
                proc.wait()
        if proc.stdin is not None:
            proc.stdin.close()


def exit_with_parent() -> None:
    """In a background process of :func:`in_background`: end at once when the parent closes our stdin."""
    import threading

    def watch() -> None:
        # the file descriptor, not sys.stdin: a daemon thread blocked in a buffered read would hold the
        # buffer's lock at interpreter shutdown, which aborts the process
        try:
            while os.read(0, 65536):
                pass
        except OSError:
            pass
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


_IMPL = getattr(caching, "CacheImpl", None) or caching._CacheImpl
if SourceGroupLocator not in _IMPL._locator_classes:
    _IMPL._locator_classes.insert(0, SourceGroupLocator)
