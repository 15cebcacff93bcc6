"""A process that compiles kernels says so on stderr, once; one that loads them from the cache says nothing.

Each case is a fresh interpreter on a temporary ``NUMBA_CACHE_DIR``: the first one on the empty folder
compiles, the second loads what the first wrote.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from pam_axis._kernel_cache import COMPILE_MESSAGE

KERNEL = """
import numba


@numba.njit(cache=True)
def helper(x):
    return 2.0 * x


@numba.njit(cache=True)
def kernel(x):
    return helper(x) + 1.0
"""

SMALL = """
import json, sys
sys.path.insert(0, sys.argv[1])
from pam_axis import _kernel_cache
with _kernel_cache.compile_lock():
    import kern
    value = kern.kernel(1.0)
print(json.dumps({"value": value, "seconds": _kernel_cache.COMPILE_SECONDS}))
"""

TWIN = """
import json
from pam_axis import _kernel_cache
from pam_axis.twin.actuators import callbacks
callbacks.callbacks_of("native")
print(json.dumps({"seconds": _kernel_cache.COMPILE_SECONDS}))
"""


def _child(code: str, cache: Path, *args: str) -> tuple[dict, str]:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code), *args],
        cwd=cache.parent,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1]), proc.stderr


def test_compiling_prints_the_line_once_and_loading_prints_nothing(tmp_path: Path) -> None:
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "kern.py").write_text(KERNEL)
    cache = tmp_path / "cache"
    cold, cold_err = _child(SMALL, cache, str(tmp_path / "src"))
    assert cold["value"] == 3.0
    assert cold_err.count(COMPILE_MESSAGE) == 1  # two kernels compiled, one line
    assert set(cold["seconds"]) == {"kern"} and cold["seconds"]["kern"] > 0.0
    warm, warm_err = _child(SMALL, cache, str(tmp_path / "src"))
    assert warm["value"] == 3.0
    assert COMPILE_MESSAGE not in warm_err and warm["seconds"] == {}


@pytest.mark.slow
def test_the_twin_callbacks_on_an_empty_cache_announce_their_compile(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    cold, cold_err = _child(TWIN, cache)
    assert cold_err.count(COMPILE_MESSAGE) == 1
    assert "pam_axis.twin.actuators.native" in cold["seconds"]
    warm, warm_err = _child(TWIN, cache)
    assert COMPILE_MESSAGE not in warm_err and warm["seconds"] == {}
