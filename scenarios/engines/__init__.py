"""Execution engines for sweeps and identification, behind the :class:`concurrent.futures.Executor` API.

``local``
    A :class:`~concurrent.futures.ProcessPoolExecutor` with the ``forkserver`` start method (``spawn`` where
    forkserver is not available), one worker per core by default, and an initializer that installs the twin's
    process-global MuJoCo callbacks (children started by forkserver/spawn do not inherit them).
``dask``
    Dask distributed: ``Client(address).get_executor()``, with a worker plugin that installs the callbacks on
    every worker, including workers that join later. Without a scheduler address a ``LocalCluster`` of worker
    processes on 127.0.0.1 (one thread each, no dashboard) is started and closed with the executor. Needs the
    optional extra ``pam-axis[cluster]``; :mod:`distributed` is imported only when this engine is used.

Closed-loop runs have a Python controller in the loop, so they parallelise over processes, not threads.
"""

from __future__ import annotations

import atexit
import contextlib
import importlib
import multiprocessing
import os
import shutil
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor

from pam_axis.errors import InputError

ENGINES = ("local", "dask")


class EngineError(InputError, RuntimeError):
    """An engine could not be started (missing extra, unreachable scheduler, ...)."""


def install_callbacks() -> None:
    """Install the twin's MuJoCo callbacks in this process (a pool worker's initializer)."""
    from pam_axis.twin.actuators import callbacks

    callbacks.install()


def default_workers() -> int:
    """One worker per core available to this process."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # pragma: no cover - platforms without sched_getaffinity
        return max(os.cpu_count() or 1, 1)


def _start_method() -> str:
    methods = multiprocessing.get_all_start_methods()
    return "forkserver" if "forkserver" in methods else "spawn"


#: How often a worker checks that the process that started the sweep is still alive, s.
PARENT_CHECK_S = 0.5
#: Prefix of the temporary directory of a local pool (its forkserver's socket): ``pam-axis-pool-<pid>-``.
POOL_TEMP_PREFIX = "pam-axis-pool-"


def _watch_parent(parent_pid: int) -> None:
    """End this worker as soon as the sweep's main process is gone (SIGKILL leaves no clean-up to it)."""
    while True:
        time.sleep(PARENT_CHECK_S)
        try:
            os.kill(parent_pid, 0)
        except ProcessLookupError:
            os._exit(1)
        except PermissionError:  # the pid was reused by another user's process: ours is gone
            os._exit(1)


def _worker_start(parent_pid: int, initializer: Callable[[], None] | None) -> None:
    """Initialise a local worker: watch the parent, then run the sweep's own initializer."""
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="parent-watch", daemon=True).start()
    if initializer is not None:
        initializer()


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_pool_dirs(root: str | None = None) -> list[str]:
    """Remove temporary pool directories left by killed sweeps (their process is gone); returns them."""
    root = tempfile.gettempdir() if root is None else root
    removed = []
    with contextlib.suppress(OSError):
        for entry in os.scandir(root):
            if not (entry.name.startswith(POOL_TEMP_PREFIX) and entry.is_dir(follow_symlinks=False)):
                continue
            pid_text = entry.name[len(POOL_TEMP_PREFIX) :].split("-", 1)[0]
            if pid_text.isdigit() and not _pid_alive(int(pid_text)):
                shutil.rmtree(entry.path, ignore_errors=True)
                removed.append(entry.path)
    return removed


def _ensure_pool_temp_dir() -> str:
    """Make this process's temporary directory for multiprocessing (the forkserver's socket), by pid.

    multiprocessing would otherwise make an anonymous ``pymp-*`` directory that a killed sweep leaves behind;
    this one carries the owner's pid, so that the next sweep recognises and removes it
    (:func:`remove_stale_pool_dirs`). It lives as long as the process (the forkserver does) and is removed at
    a normal exit.
    """
    config = multiprocessing.current_process()._config  # where multiprocessing.util.get_temp_dir looks first
    path = config.get("tempdir")
    if path and os.path.basename(path).startswith(f"{POOL_TEMP_PREFIX}{os.getpid()}-"):
        return path
    remove_stale_pool_dirs()
    path = tempfile.mkdtemp(prefix=f"{POOL_TEMP_PREFIX}{os.getpid()}-")
    config["tempdir"] = path
    atexit.register(shutil.rmtree, path, True)
    return path


def _terminate_workers(pool: ProcessPoolExecutor) -> None:
    """Stop the pool's workers now (an interrupted sweep must not finish its samples in the background)."""
    processes = getattr(pool, "_processes", None) or {}
    for process in list(processes.values()):
        with contextlib.suppress(Exception):
            process.terminate()
    for process in list(processes.values()):
        with contextlib.suppress(Exception):
            process.join(timeout=5.0)
            if process.is_alive():
                process.kill()


@contextlib.contextmanager
def local_executor(
    workers: int | None = None,
    initializer: Callable[[], None] | None = install_callbacks,
    preload: Sequence[str] = (),
) -> Iterator[Executor]:
    """Open a process pool of ``workers`` processes (default: one per core), shut down on exit.

    ``preload`` names modules the forkserver imports once, before it forks the workers (so that every new
    pool's workers start with them loaded; the forkserver lives as long as this process). On exit the pending
    work is cancelled (an interrupted sweep does not keep running in the background).
    """
    n = default_workers() if workers is None else workers
    if n < 1:
        raise EngineError(f"workers = {n}: needs at least one worker")
    context = multiprocessing.get_context(_start_method())
    if preload and context.get_start_method() == "forkserver":
        context.set_forkserver_preload(list(preload))
    if context.get_start_method() == "forkserver":
        _ensure_pool_temp_dir()
    pool = ProcessPoolExecutor(
        max_workers=n, mp_context=context, initializer=_worker_start, initargs=(os.getpid(), initializer)
    )
    try:
        yield pool
    except BaseException:
        _terminate_workers(pool)
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True, cancel_futures=True)


def dask_executor(
    workers: int | None = None,
    scheduler: str | None = None,
    initializer: Callable[[], None] | None = install_callbacks,
) -> contextlib.AbstractContextManager[Executor]:
    """Open a Dask distributed executor (see the module docstring); :class:`EngineError` if it is missing."""
    try:
        engine_dask = importlib.import_module("pam_axis.scenarios.engines.dask_cluster")
    except ImportError as exc:
        raise EngineError(
            f"the dask engine needs the 'distributed' package ({exc}); "
            "install it with: pip install 'pam-axis[cluster]'"
        ) from None
    return engine_dask.dask_executor(workers=workers, scheduler=scheduler, initializer=initializer)


def open_executor(
    engine: str = "local",
    workers: int | None = None,
    scheduler: str | None = None,
    initializer: Callable[[], None] | None = install_callbacks,
    preload: Sequence[str] = (),
) -> contextlib.AbstractContextManager[Executor]:
    """Open the executor of ``engine`` (``"local"`` or ``"dask"``).

    Parameters
    ----------
    engine : str
        ``"local"`` or ``"dask"``.
    workers : int, optional
        Number of worker processes (default: one per core). With a ``scheduler`` the cluster's own workers are
        used and this is ignored.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); only with ``engine="dask"``.
    initializer : callable, optional
        Run once in every worker process before any task; default :func:`install_callbacks`. Must be a
        module-level function (it is pickled).
    preload : sequence of str
        Modules the local engine's forkserver imports before forking workers (e.g. the task's module).
    """
    if engine not in ENGINES:
        raise EngineError(f"engine = {engine!r} is not one of {list(ENGINES)}")
    if workers is not None and workers < 1:
        raise EngineError(f"workers = {workers}: needs at least one worker")
    if engine == "local":
        if scheduler is not None:
            raise EngineError("a scheduler address only goes with engine 'dask'")
        return local_executor(workers=workers, initializer=initializer, preload=preload)
    return dask_executor(workers=workers, scheduler=scheduler, initializer=initializer)
