"""The compiled kernels' on-disk cache follows every source of a kernel's group, without deleting anything.

numba alone validates a cached kernel against its own file only; :mod:`pam_axis._kernel_cache` keys it on the
whole declared group. Two throw-away modules in a temporary folder: ``kern.py`` caches a kernel that calls a
helper of ``helper.py``; editing only the helper must give the new result in a fresh process (numba alone
would load the stale machine code), and an unchanged group must load from the cache.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

KERNEL = """
import pathlib
import numba
from pam_axis import _kernel_cache

here = pathlib.Path(__file__).resolve().parent
_kernel_cache.declare([here / "kern.py", here / "helper.py"])

from helper import offset  # noqa: E402


@numba.njit(cache=True)
def kernel(x):
    return x + offset()
"""


def _run(folder: Path) -> tuple[float, int]:
    """kernel(1.0) in a fresh process, and how many times numba compiled it there."""
    code = textwrap.dedent(
        """
        import sys
        sys.path.insert(0, sys.argv[1])
        import kern
        value = kern.kernel(1.0)
        print(value, sum(kern.kernel.stats.cache_misses.values()))
        """
    )
    env = dict(os.environ)
    env.pop("NUMBA_CACHE_DIR", None)
    proc = subprocess.run(
        [sys.executable, "-c", code, str(folder)],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        check=True,
    )
    value, misses = proc.stdout.split()
    return float(value), int(misses)


def test_editing_a_called_helper_recompiles_and_an_unchanged_group_loads(tmp_path: Path) -> None:
    (tmp_path / "kern.py").write_text(KERNEL)
    (tmp_path / "helper.py").write_text("import numba\n\n\n@numba.njit\ndef offset():\n    return 1.0\n")
    assert _run(tmp_path) == (2.0, 1)  # compiled and cached
    assert _run(tmp_path) == (2.0, 0)  # loaded from the cache
    (tmp_path / "helper.py").write_text("import numba\n\n\n@numba.njit\ndef offset():\n    return 10.0\n")
    assert _run(tmp_path) == (11.0, 1)  # the helper changed: compiled afresh, not the stale 2.0
    assert _run(tmp_path) == (11.0, 0)
    assert list((tmp_path / "__pycache__").glob("kern.kernel-*.nbi"))  # the cache sits beside the source


PROBE = """
import fcntl, sys
with open(sys.argv[1], "a") as fh:
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        print("held")
    else:
        print("free")
"""


def _probe(lock_file: Path) -> str:
    """Whether another process could take the compile lock right now."""
    proc = subprocess.run(
        [sys.executable, "-c", PROBE, str(lock_file)], capture_output=True, text=True, timeout=60, check=True
    )
    return proc.stdout.strip()


def test_compile_lock_keeps_other_processes_out_until_released(tmp_path: Path, monkeypatch) -> None:
    """Building a controller or loading the native callbacks compiles under this lock (POSIX ``flock``)."""
    from numba.core import config

    from pam_axis import _kernel_cache

    monkeypatch.setattr(config, "CACHE_DIR", str(tmp_path))
    lock_file = tmp_path / _kernel_cache.LOCK_NAME
    with _kernel_cache.compile_lock():
        assert lock_file.exists()
        assert _probe(lock_file) == "held"
        with _kernel_cache.compile_lock():  # re-entrant in one process
            assert _probe(lock_file) == "held"
        assert _probe(lock_file) == "held"
    assert _probe(lock_file) == "free"
