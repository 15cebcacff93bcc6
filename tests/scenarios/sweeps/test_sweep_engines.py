"""The execution engines: a process pool and a Dask LocalCluster behind one Executor interface."""

from __future__ import annotations

import os
import sys

import pytest
import sweep_helpers

from pam_axis.scenarios.engines import EngineError, open_executor
from pam_axis.twin.actuators import callbacks


@pytest.mark.parametrize("engine", ["local", "dask"])
def test_engine_runs_module_level_functions_in_worker_processes_with_the_callbacks(engine: str) -> None:
    with open_executor(engine, workers=2) as ex:
        futures = [ex.submit(sweep_helpers.square_in_worker, x) for x in range(8)]
        results = [f.result(timeout=120) for f in futures]
        mapped = list(ex.map(sweep_helpers.square_in_worker, range(3)))
    assert [r["square"] for r in results] == [x * x for x in range(8)]
    assert [r["square"] for r in mapped] == [0, 1, 4]
    assert all(r["pid"] != os.getpid() for r in results)
    assert all(r["callbacks"] for r in results), "the initializer must install the MuJoCo callbacks"


def test_local_workers_do_not_inherit_the_callbacks_without_the_initializer() -> None:
    """Children of a forkserver start clean: this is why the pool needs its initializer."""
    with callbacks.installed(), open_executor("local", workers=1, initializer=None) as ex:
        assert callbacks.is_installed()
        result = ex.submit(sweep_helpers.square_in_worker, 3).result(timeout=120)
    assert result["callbacks"] is False


def test_bad_engine_arguments() -> None:
    with pytest.raises(EngineError, match="engine = 'mpi'"):
        open_executor("mpi")
    with pytest.raises(EngineError, match="at least one worker"):
        open_executor("local", workers=0)
    with pytest.raises(EngineError, match="only goes with engine 'dask'"):
        open_executor("local", scheduler="tcp://127.0.0.1:8786")


def test_dask_engine_without_the_cluster_extra_gives_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if the package were not installed
    monkeypatch.delitem(sys.modules, "pam_axis.scenarios.engines.dask_cluster", raising=False)
    with pytest.raises(EngineError, match=r"pam-axis\[cluster\]"):
        open_executor("dask", workers=1)


def test_dask_plugin_installs_the_callbacks_on_a_worker_that_joins_later() -> None:
    from distributed import Client, LocalCluster

    from pam_axis.scenarios.engines import install_callbacks
    from pam_axis.scenarios.engines.dask_cluster import InitializerPlugin

    cluster = LocalCluster(
        n_workers=1, processes=True, threads_per_worker=1, host="127.0.0.1", dashboard_address=None
    )
    with cluster, Client(cluster) as client:
        client.register_plugin(InitializerPlugin(install_callbacks))
        first = set(client.scheduler_info()["workers"])
        cluster.scale(2)
        client.wait_for_workers(2, timeout=120)
        joined = sorted(set(client.scheduler_info()["workers"]) - first)
        assert joined
        future = client.submit(sweep_helpers.square_in_worker, 5, workers=joined, pure=False)
        result = future.result(timeout=120)
    assert result == {"square": 25, "pid": result["pid"], "callbacks": True}
