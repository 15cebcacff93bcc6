"""Killing a sweep: no process outlives it, no temporary directory stays, a resume runs each sample once."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from pam_axis.scenarios.engines import POOL_TEMP_PREFIX, remove_stale_pool_dirs

pytestmark = pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to see the process tree")

SAMPLES = 6


def _children() -> dict[int, list[int]]:
    tree: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        tree.setdefault(int(fields[1]), []).append(int(entry.name))
    return tree


def descendants(pid: int) -> set[int]:
    tree, found, todo = _children(), set(), [pid]
    while todo:
        for child in tree.get(todo.pop(), []):
            if child not in found:
                found.add(child)
                todo.append(child)
    return found


def alive(pids: set[int]) -> set[int]:
    out = set()
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            out.add(pid)
    return out


def rows(path: Path) -> list[dict[str, str]]:
    if not path.exists():
        return []
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def start_sweep(tmp_path: Path, resume: bool = False) -> subprocess.Popen:
    spec = tmp_path / "s.toml"
    spec.write_text(
        f'name = "k"\nscenario = "nominal"\nduration_s = 1.0\n[grid]\ncarriage_mass_kg = '
        f"{[18.0 + i for i in range(SAMPLES)]}\n",
        encoding="utf-8",
    )
    argv = [
        sys.executable,
        "-m",
        "pam_axis",
        "sweep",
        str(spec),
        "--workers",
        "2",
        "--out",
        str(tmp_path / "o"),
    ]
    return subprocess.Popen(
        [*argv, *(["--resume"] if resume else [])],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_killed_sweep_leaves_no_process_and_resumes_each_sample_once(sig, tmp_path):
    proc = start_sweep(tmp_path)
    results = tmp_path / "o" / "results.csv"
    deadline = time.monotonic() + 300
    family: set[int] = set()
    while not rows(results):  # the observed event: a first finished sample, so workers are running
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() < deadline
        family |= descendants(proc.pid)
        time.sleep(0.05)
    family |= descendants(proc.pid)
    assert len(family) >= 2  # at least the workers
    proc.send_signal(sig)
    code = proc.wait(timeout=120)
    assert code == (-signal.SIGKILL if sig == signal.SIGKILL else 143)
    if sig == signal.SIGTERM:
        assert "terminated" in proc.stderr.read()
    deadline = time.monotonic() + 30
    while alive(family) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert alive(family) == set(), "processes of the killed sweep are still running"
    first_rows = {int(r["sample"]): r for r in rows(results)}
    done = sorted(first_rows)
    assert done and len(rows(results)) == len(done) < SAMPLES

    resumed = start_sweep(tmp_path, resume=True)
    _, err = resumed.communicate(timeout=600)
    assert resumed.returncode == 0, err
    final = [int(r["sample"]) for r in rows(results)]
    assert sorted(final) == list(range(SAMPLES))  # each sample exactly once
    kept = {int(r["sample"]): r for r in rows(results) if int(r["sample"]) in first_rows}
    assert kept == first_rows  # the rows finished before the kill are kept as they were
    remove_stale_pool_dirs()  # what the next sweep does first: the killed sweep's directory goes
    # Only this sweep's own directories (other programs on the machine may be running sweeps of their own).
    ours = [p.name for p in Path(tempfile.gettempdir()).glob(f"{POOL_TEMP_PREFIX}{proc.pid}-*")]
    assert ours == [], "a temporary directory of the sweep was left behind"
    assert not list(Path(tempfile.gettempdir()).glob(f"pymp-*{proc.pid}*"))
    assert os.listdir(tmp_path / "o")
