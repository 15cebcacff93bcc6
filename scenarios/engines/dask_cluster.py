"""The Dask distributed engine (imports :mod:`distributed`).

Use it through :mod:`~pam_axis.scenarios.engines`.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable, Iterator
from concurrent.futures import Executor
from typing import Any

from distributed import Client, LocalCluster
from distributed.diagnostics.plugin import WorkerPlugin

from pam_axis.scenarios.engines import EngineError, default_workers

#: How long to wait for a remote scheduler before giving up, s.
CONNECT_TIMEOUT_S = 10.0


class InitializerPlugin(WorkerPlugin):
    """Runs an initializer (the twin's callbacks) on every worker, also on workers that join later.

    Dask runs tasks on the worker's thread pool, and the MuJoCo callbacks are process-global, so installing
    them once per worker process covers every task the worker runs.
    """

    idempotent = True
    name = "pam-axis-initializer"

    def __init__(self, initializer: Callable[[], None]) -> None:
        self.initializer = initializer

    def setup(self, worker: Any) -> None:
        """Run the initializer in the worker process when the worker starts."""
        self.initializer()


@contextlib.contextmanager
def dask_executor(
    workers: int | None = None,
    scheduler: str | None = None,
    initializer: Callable[[], None] | None = None,
) -> Iterator[Executor]:
    """Client + executor (and a LocalCluster when no ``scheduler`` is given), all closed on exit."""
    cluster = None
    try:
        if scheduler is None:
            cluster = LocalCluster(
                n_workers=default_workers() if workers is None else workers,
                processes=True,
                threads_per_worker=1,
                host="127.0.0.1",
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            client = Client(cluster)
        else:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as exc:
        if cluster is not None:
            cluster.close()
        where = scheduler or "a local cluster"
        raise EngineError(f"cannot start the dask engine on {where}: {exc}") from None
    try:
        if initializer is not None:
            client.register_plugin(InitializerPlugin(initializer))
        executor = client.get_executor(pure=False)
        try:
            yield executor
        finally:
            executor.shutdown(wait=False)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
