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
:func:`compile_lock`, an inter-process lock: one process compiles and writes the cache, the others wait and
load it.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

import numba
from numba.core import caching, config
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


#: Name of the lock file of :func:`compile_lock` (in the cache directory).
LOCK_NAME = "pam-axis-compile.lock"
_held = 0


def _lock_dirs() -> list[Path]:
    dirs = [Path(config.CACHE_DIR)] if config.CACHE_DIR else []
    return [*dirs, Path(__file__).resolve().parent / "__pycache__", Path(tempfile.gettempdir())]


@contextlib.contextmanager
def compile_lock() -> Iterator[None]:
    """Hold the project's inter-process compile lock (re-entrant within a process; see the module docstring).

    Where no lock file can be made (no writable directory, no ``fcntl``), the block runs without it.
    """
    global _held
    if _held:
        _held += 1
        try:
            yield
        finally:
            _held -= 1
        return
    try:
        import fcntl
    except ImportError:  # pragma: no cover - platforms without fcntl
        yield
        return
    handle = None
    for folder in _lock_dirs():
        try:
            folder.mkdir(parents=True, exist_ok=True)
            handle = open(folder / LOCK_NAME, "a")  # held across the yield
            break
        except OSError:
            continue
    if handle is None:
        yield
        return
    try:
        fcntl.flock(handle, fcntl.LOCK_EX)
        _held = 1
        yield
    finally:
        _held = 0
        handle.close()  # releases the lock


_IMPL = getattr(caching, "CacheImpl", None) or caching._CacheImpl
if SourceGroupLocator not in _IMPL._locator_classes:
    _IMPL._locator_classes.insert(0, SourceGroupLocator)
