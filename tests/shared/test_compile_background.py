"""A cold start compiles in a background process too: unit locks, compiled markers, the process lifetime.

:func:`pam_axis._kernel_cache.in_background` runs a second process beside the block; units of kernels are
exchanged through their compile locks (:func:`pam_axis._kernel_cache.compile_lock`) and the cache. The slow
case runs the background module of the controller (:mod:`pam_axis.control.background`) on an empty cache
and checks that what it compiled is exactly what the run then needs: the run's own process loads it all.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from pam_axis import _kernel_cache
from pam_axis._kernel_cache import COMPILE_MESSAGE

HOLD = """
import sys, time
from pam_axis import _kernel_cache
with _kernel_cache.compile_lock(sys.argv[1]):
    print("held", flush=True)
    time.sleep(60)
"""


@pytest.fixture
def cache_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Give this process and those it starts an empty kernel cache (and lock folder)."""
    from numba.core import config

    cache = tmp_path / "cache"
    cache.mkdir()
    monkeypatch.setattr(config, "CACHE_DIR", str(cache))
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    return cache


def test_a_unit_lock_held_elsewhere_is_refused_without_waiting_and_other_units_are_free(
    cache_dir: Path,
) -> None:
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, "unit-a"], stdout=subprocess.PIPE, text=True, env=dict(os.environ)
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        assert (cache_dir / _kernel_cache.lock_name("unit-a")).exists()
        with _kernel_cache.compile_lock("unit-a", blocking=False) as mine:
            assert mine is False
        with _kernel_cache.compile_lock("unit-b", blocking=False) as mine:
            assert mine is True
            with _kernel_cache.compile_lock("unit-b") as again:  # re-entrant
                assert again is True
    finally:
        holder.kill()
        holder.wait()
    with _kernel_cache.compile_lock("unit-a", blocking=False) as mine:  # released with its process
        assert mine is True


def test_the_compiled_marker_follows_the_sources_of_the_group_and_the_cache(
    cache_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from numba.core import config

    source = tmp_path / "kern.py"
    source.write_text("x = 1\n")
    _kernel_cache.declare([source])
    assert not _kernel_cache.is_compiled("unit", source)
    _kernel_cache.mark_compiled("unit", source)
    assert _kernel_cache.is_compiled("unit", source)
    assert not _kernel_cache.is_compiled("other", source)
    monkeypatch.setattr(config, "CACHE_DIR", str(tmp_path / "another-cache"))  # an empty cache elsewhere
    assert not _kernel_cache.is_compiled("unit", source)
    monkeypatch.setattr(config, "CACHE_DIR", str(cache_dir))
    source.write_text("x = 2\n")
    _kernel_cache._DIGESTS.clear()  # a fresh process reads the sources again
    assert not _kernel_cache.is_compiled("unit", source)


SLEEPER = """
import os, sys, time
from pam_axis import _kernel_cache
_kernel_cache.exit_with_parent()
open(sys.argv[1], "w").write(str(os.getpid()))
time.sleep(60)
"""

PARENT = """
import os, sys, time
from pam_axis import _kernel_cache
with _kernel_cache.in_background("sleeper", [sys.argv[1]]):
    while not os.path.exists(sys.argv[1]):
        time.sleep(0.05)
    os._exit(0)  # ends without leaving the block: no clean-up of its own
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _wait_gone(pid: int, timeout: float = 30.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if not _alive(pid):
            return True
        time.sleep(0.05)
    return False


def test_the_background_process_is_stopped_on_an_error_and_ends_with_its_parent(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "sleeper.py").write_text(SLEEPER)
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    pid_file = tmp_path / "pid"
    with pytest.raises(KeyboardInterrupt):
        with _kernel_cache.in_background("sleeper", [str(pid_file)]) as proc:
            while not pid_file.exists():
                time.sleep(0.05)
            raise KeyboardInterrupt
    assert proc.returncode is not None  # stopped and waited for: no process left behind
    pid_file.unlink()
    subprocess.run([sys.executable, "-c", PARENT, str(pid_file)], timeout=60, check=True)
    pid = int(pid_file.read_text())
    assert _wait_gone(pid)  # its parent died without a word: it ended by itself


def test_no_background_process_when_switched_off(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(_kernel_cache.BACKGROUND_ENV, "0")
    assert not _kernel_cache.background_enabled()
    monkeypatch.setenv(_kernel_cache.BACKGROUND_ENV, "1")
    assert _kernel_cache.background_enabled() == (len(os.sched_getaffinity(0)) >= 2)


LOADS = """
import json
from pam_axis import _kernel_cache
from pam_axis.control.config import ControllerConfig
from pam_axis.control.controller import SAMPLE_UNIT, warm_up_sample_kernels
from pam_axis.control.model import NominalModel
from pam_axis.twin.actuators import callbacks
config = ControllerConfig()
model = NominalModel.nominal()
with _kernel_cache.compile_lock(SAMPLE_UNIT):
    warm_up_sample_kernels(model.theta.copy(), config.sample_time, config.observer_gain, False, 0.1, 4e5, 2e5)
callbacks.callbacks_of("native")
print(json.dumps({"seconds": _kernel_cache.COMPILE_SECONDS}))
"""


@pytest.mark.slow
def test_what_the_background_process_compiles_is_what_the_run_then_loads(tmp_path: Path) -> None:
    """The controller's sample kernels and the twin's callbacks: the same specialisations as a run's."""
    cache = tmp_path / "cache"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    env.pop("PYTHONPATH", None)
    log = tmp_path / "background.log"
    with open(log, "w") as err:
        # its stdin stays open until it has finished (it ends as soon as its stdin closes)
        background = subprocess.Popen(
            [sys.executable, "-m", "pam_axis.control.background"],
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            stderr=err,
        )
        try:
            code = background.wait(timeout=600)
        finally:
            assert background.stdin is not None
            background.stdin.close()
    assert code == 0, log.read_text()
    assert list(cache.rglob("*.nbi"))  # it wrote the cache
    run = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(LOADS)],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout.strip().splitlines()[-1])["seconds"] == {}  # nothing compiled: all loaded
    assert COMPILE_MESSAGE not in run.stderr
