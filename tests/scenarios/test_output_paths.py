"""Output paths: checked before any work, no debris after a kill, one writer at a time, ``--overwrite``.

Problems are found before any work (one line, exit 2, nothing written); what a killed writer leaves is removed
by the next one; a second writer of the same output is refused; ``--overwrite`` replaces a previous result
only once the new one is whole.

The kill and concurrency tests drive a ``replay`` subprocess whose write phase waits on its stdin (a writer
step is wrapped): the test sees the hidden temporary directory appear, then kills the process or lets it go.
"""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hostile_helpers import refuse

import pam_axis.atomic as atomic
from pam_axis.scenarios.cli.main import main

IDENTIFY_DATA = Path(__file__).resolve().parents[2] / "examples" / "bench" / "force.csv"


def replay_input(path: Path, duration: float = 0.1) -> Path:
    lines = ["t_s,valve_left_v,valve_right_v"]
    lines += [f"{k * 0.002!r},5.5,4.5" for k in range(round(duration / 0.002) + 1)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def sweep_spec(path: Path) -> Path:
    path.write_text('name = "s"\nscenario = "nominal"\nduration_s = 0.1\n[grid]\ncarriage_mass_kg = [18.0]\n')
    return path


@pytest.fixture
def root(workdir: Path) -> Path:
    """Give the parent of the (empty) working directory, holding the commands' inputs."""
    replay_input(workdir.parent / "in.csv")
    sweep_spec(workdir.parent / "s.toml")
    return workdir.parent


def command(name: str, root: Path, out: str) -> list[str]:
    return {
        "run": ["run", "nominal", "--out", out],
        "replay": ["replay", str(root / "in.csv"), "--out", out],
        "sweep": ["sweep", str(root / "s.toml"), "--out", out, "--workers", "1"],
        "identify": ["identify", "force", str(IDENTIFY_DATA), "--out", out],
    }[name]


COMMANDS = ["run", "replay", "sweep", "identify"]


@pytest.mark.parametrize("cmd", COMMANDS)
def test_bad_out_paths_are_refused_before_any_work(cmd, workdir, root, capsys):
    (workdir / "afile").write_text("x")
    os.symlink(workdir / "nowhere", workdir / "dangling")
    cases = [
        ("dangling", "is a symbolic link to"),
        (".", "is the working directory"),
        ("..", "is the working directory or one above it"),
        ("afile/out", "afile is a file, not a directory"),
        (f"{'d' * 256}/out", "is 256 bytes long; file systems allow at most 255"),
        ("n" * 240, "is 240 bytes long; at most 229 are possible"),
    ]
    for out, message in cases:
        refuse(command(cmd, root, out), message, capsys, root)
    # an unwritable parent: root passes any permission bits, so the kernel's answer is stood in for here
    # (the real refusal of a non-root user is in test_unwritable_parent_as_an_ordinary_user)
    (workdir / "locked").mkdir()
    real_access = os.access
    locked = str(workdir / "locked")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(os, "access", lambda p, mode, **kw: os.fspath(p) != locked and real_access(p, mode, **kw))
        refuse(command(cmd, root, "locked/out"), "cannot write in", capsys, root)


def test_unwritable_parent_as_an_ordinary_user():
    """The check as the kernel answers it for an ordinary user (root switches to ``nobody`` for it)."""
    import tempfile

    if os.geteuid() != 0:
        pytest.skip("switching to another user needs root")
    with tempfile.TemporaryDirectory(dir="/tmp") as top:
        os.chmod(top, 0o755)
        locked = Path(top) / "locked"
        locked.mkdir(mode=0o555)
        script = (  # imported first: the interpreter's own files need not be readable by nobody
            "import os, sys; import pam_axis.atomic as a; os.setgid(65534); os.setuid(65534); "
            "print('ready'); a.check_output(sys.argv[1])"
        )
        proc = subprocess.run(
            [sys.executable, "-c", script, str(locked / "out")], capture_output=True, text=True, cwd="/"
        )
        if "ready" not in proc.stdout:
            pytest.skip(f"pam_axis cannot be imported as user nobody here: {proc.stderr[-200:]}")
        assert proc.returncode != 0, proc.stderr
        assert f"cannot write in {locked} (permission denied)" in proc.stderr, proc.stderr
        assert list(locked.iterdir()) == []


def test_read_only_file_system_is_named(root, monkeypatch, capsys):
    class ReadOnly:
        f_flag = os.ST_RDONLY

    monkeypatch.setattr(os, "statvfs", lambda p: ReadOnly())
    refuse(command("replay", root, "out"), "(read-only file system)", capsys, root)


def test_bad_save_paths_are_refused_before_the_run(workdir, root, capsys):
    os.symlink(workdir / "nowhere.rrd", workdir / "dangling.rrd")
    (workdir / "old.rrd").write_bytes(b"previous recording")
    (workdir / "afile").write_text("x")
    for save, message in [
        ("dangling.rrd", "is a symbolic link to"),
        ("old.rrd", "exists (give --overwrite to replace it"),
        ("afile/r.rrd", "afile is a file, not a directory"),
        (f"{'r' * 250}.rrd", "bytes long; at most 229"),
    ]:
        refuse(["run", "nominal", "--out", "o", "--save", save], message, capsys, root)
    assert (workdir / "old.rrd").read_bytes() == b"previous recording"


def test_out_that_is_a_symlink_to_an_empty_directory_is_followed(workdir, capsys):
    """Decision: the link is followed; the result lands where it points and the link is left as it is."""
    (workdir / "scratch").mkdir()
    os.symlink(workdir / "scratch", workdir / "link")
    assert main(["replay", str(replay_input(workdir / "in.csv")), "--out", "link"]) == 0
    assert (workdir / "link").is_symlink()
    assert sorted(os.listdir(workdir / "scratch")) == ["timeseries.csv", "timeseries.parquet"]
    assert sorted(os.listdir(workdir)) == ["in.csv", "link", "scratch"]


# ------------------------------------------------------------------------------------ held subprocess

HELD = """
import sys
import pam_axis.scenarios.cli.replay as replay
real = replay.table_bytes
def held(*args, **kwargs):
    sys.stdin.readline()  # the write phase waits here until the test lets it go (or kills the process)
    return real(*args, **kwargs)
replay.table_bytes = held
from pam_axis.scenarios.cli.main import main
sys.exit(main(sys.argv[1:]))
"""


def start_held_replay(cwd: Path, *extra: str) -> subprocess.Popen:
    """Start a replay into ``cwd/o`` that stops in its write phase.

    Returns once its temporary directory holds a file.
    """
    proc = subprocess.Popen(
        [sys.executable, "-c", HELD, "replay", str(cwd / "in.csv"), "--out", "o", *extra],
        cwd=cwd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while not any((p / "timeseries.csv").exists() for p in cwd.glob(f".o.{proc.pid}.*.partial")):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.02)
    return proc


def hidden(path: Path) -> list[str]:
    return sorted(p.name for p in path.iterdir() if p.name.startswith("."))


def test_sigkill_in_the_write_phase_leaves_debris_the_next_run_removes(tmp_path, capsys):
    replay_input(tmp_path / "in.csv")
    proc = start_held_replay(tmp_path)
    proc.kill()
    proc.wait(timeout=30)
    debris = hidden(tmp_path)
    assert any(n.startswith(f".o.{proc.pid}.") and n.endswith(".partial") for n in debris), debris
    assert not (tmp_path / "o").exists()
    # the next run into the same parent (another --out) removes what the dead process left
    assert main(["replay", str(tmp_path / "in.csv"), "--out", str(tmp_path / "other")]) == 0
    assert hidden(tmp_path) == []  # its temporary directory and its lock file
    # and the next run into the same --out works as if nothing had happened
    assert main(["replay", str(tmp_path / "in.csv"), "--out", str(tmp_path / "o")]) == 0
    assert hidden(tmp_path) == []
    assert sorted(os.listdir(tmp_path / "o")) == ["timeseries.csv", "timeseries.parquet"]


def test_sigterm_in_the_write_phase_leaves_nothing(tmp_path):
    replay_input(tmp_path / "in.csv")
    proc = start_held_replay(tmp_path)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143 and "terminated" in err
    assert sorted(os.listdir(tmp_path)) == ["in.csv"]


def test_a_second_writer_of_the_same_out_is_refused_and_the_first_completes(tmp_path, capsys):
    replay_input(tmp_path / "in.csv")
    replay_input(tmp_path / "in2.csv", duration=0.05)
    first = start_held_replay(tmp_path)
    assert main(["replay", str(tmp_path / "in2.csv"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"another pam-axis process (pid {first.pid}) is writing it" in err, err
    out, _ = first.communicate("\n", timeout=120)
    assert first.returncode == 0, out
    rows = (tmp_path / "o" / "timeseries.csv").read_text().splitlines()
    assert len(rows) == 1 + 51  # the first replay's 0.1 s, nothing of the second's 0.05 s
    assert sorted(os.listdir(tmp_path)) == ["in.csv", "in2.csv", "o"]


# ---------------------------------------------------------------------------------------- overwrite


def test_overwrite_keeps_the_old_result_until_the_new_one_is_complete(tmp_path, capsys):
    src = replay_input(tmp_path / "in.csv")
    argv = ["replay", str(src), "--out", str(tmp_path / "o")]
    assert main(argv) == 0
    old = (tmp_path / "o" / "timeseries.csv").read_bytes()
    refuse(argv, "directory exists and is not empty (give --overwrite", capsys, tmp_path)
    replay_input(tmp_path / "in.csv", duration=0.05)  # the new result differs from the old one
    proc = start_held_replay(tmp_path, "--overwrite")
    assert (tmp_path / "o" / "timeseries.csv").read_bytes() == old  # still whole while the new one is written
    proc.kill()
    proc.wait(timeout=30)
    assert (tmp_path / "o" / "timeseries.csv").read_bytes() == old  # a killed overwrite leaves the old one
    assert main([*argv, "--overwrite"]) == 0
    new = (tmp_path / "o" / "timeseries.csv").read_text().splitlines()
    assert len(new) == 1 + 26
    assert sorted(os.listdir(tmp_path)) == ["in.csv", "o"]  # debris and the old result are gone


@pytest.mark.parametrize("exchange", ["renameat2", "two renames"])
def test_overwrite_replaces_a_directory(tmp_path, monkeypatch, exchange):
    if exchange == "two renames":
        monkeypatch.setattr(atomic, "exchange_paths", None)
    else:
        assert atomic.exchange_paths is not None
    out = tmp_path / "o"
    for content in ("old", "new"):
        with atomic.reserve(out, existing="replace") as reservation, reservation.directory() as tmp:
            (tmp / "f.txt").write_text(content)
    assert (out / "f.txt").read_text() == "new"
    assert sorted(os.listdir(tmp_path)) == ["o"]


@pytest.mark.parametrize("exchange", ["renameat2", "two renames"])
def test_overwrite_keeps_the_old_directory_until_the_new_one_is_in_place(tmp_path, monkeypatch, exchange):
    """Nothing of the old result is removed before the new one sits at the path, on either replace path.

    Every removal and rename is watched: when anything is deleted, the path already holds the new result;
    and when the last rename fails, the old result is still on disk (beside the path, under the name it was
    moved to).
    """
    if exchange == "two renames":
        monkeypatch.setattr(atomic, "exchange_paths", None)
    out = tmp_path / "o"
    with atomic.reserve(out, existing="replace") as reservation, reservation.directory() as tmp:
        (tmp / "f.txt").write_text("old")
    real_rmtree, real_rename, seen = atomic.shutil.rmtree, atomic.os.rename, []

    def watched_rmtree(path, *args, **kwargs):
        seen.append((out / "f.txt").read_text())  # what the path holds when something is deleted
        return real_rmtree(path, *args, **kwargs)

    monkeypatch.setattr(atomic.shutil, "rmtree", watched_rmtree)
    with atomic.reserve(out, existing="replace") as reservation, reservation.directory() as tmp:
        (tmp / "f.txt").write_text("new")
    assert (out / "f.txt").read_text() == "new"
    assert seen and set(seen) == {"new"}
    assert sorted(os.listdir(tmp_path)) == ["o"]
    if exchange == "renameat2":
        return

    # the new result cannot be moved in: the old one survives
    def failing_rename(src, dst, *args, **kwargs):
        if Path(dst) == out and Path(src).name.startswith(".o."):
            raise OSError(errno.EIO, "no rename")
        return real_rename(src, dst, *args, **kwargs)

    monkeypatch.setattr(atomic.shutil, "rmtree", real_rmtree)
    monkeypatch.setattr(atomic.os, "rename", failing_rename)
    with pytest.raises(OSError), atomic.reserve(out, existing="replace") as reservation:
        with reservation.directory() as tmp:
            (tmp / "f.txt").write_text("newer")
    monkeypatch.setattr(atomic.os, "rename", real_rename)
    kept = [f.read_text() for f in tmp_path.rglob("f.txt")]
    assert "new" in kept, kept


def test_overwrite_never_deletes_what_the_command_did_not_write(workdir, root, capsys):
    out = workdir / "o"
    out.mkdir()
    (out / "timeseries.csv").write_text("old\n")
    (out / "my_notes.md").write_text("keep me\n")
    argv = [*command("replay", root, "o"), "--overwrite"]
    refuse(argv, "holds files this command does not write (my_notes.md)", capsys, root)
    refuse(["sweep", str(root / "s.toml"), "--out", "o", "--resume", "--overwrite"],
           "choose one", capsys, root)  # fmt: skip


def test_run_overwrite_twice_replaces_out_and_save(workdir, capsys):
    argv = ["run", "nominal", "--duration-s", "0.3", "--out", "runs/n", "--save", "runs/n.rrd", "--overwrite"]
    stamps = []
    for _ in range(2):
        assert main(argv) == 0
        stamps.append(
            ((workdir / "runs/n/metrics.json").stat().st_ino, (workdir / "runs/n.rrd").stat().st_ino)
        )
    assert stamps[0][0] != stamps[1][0] and stamps[0][1] != stamps[1][1]  # both replaced, not written into
    assert sorted(os.listdir(workdir / "runs")) == ["n", "n.rrd"]


def test_sweep_overwrite_replaces_the_previous_sweep(workdir, capsys):
    spec = sweep_spec(workdir / "s.toml")
    argv = ["sweep", str(spec), "--out", "o", "--workers", "1"]
    assert main(argv) == 0
    (workdir / "o" / "marker").write_text("")  # not a sweep file: --overwrite must refuse
    assert main([*argv, "--overwrite"]) == 2
    assert "holds files this command does not write (marker)" in capsys.readouterr().err
    (workdir / "o" / "marker").unlink()
    before = (workdir / "o" / "sweep.json").stat().st_ino
    assert main([*argv, "--overwrite"]) == 0
    assert (workdir / "o" / "sweep.json").stat().st_ino != before
    assert sorted(os.listdir(workdir / "o")) == [
        "results.csv", "results.parquet", "summary.md", "summary.png", "sweep.json"
    ]  # fmt: skip
    assert sorted(os.listdir(workdir)) == ["o", "s.toml"]


@pytest.mark.slow
def test_the_readme_main_command_runs_twice(workdir, capsys):
    """The README's main command, as it is written there, twice in a row into a fresh directory."""
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    line = next(
        x for x in readme.splitlines() if "pam-axis run nominal --out" in x and x.startswith("python3")
    )
    args = line.split(".venv/bin/pam-axis ", 1)[1].split()
    assert args == ["run", "nominal", "--out", "runs/nominal", "--save", "runs/nominal.rrd", "--overwrite"]
    for _ in range(2):
        assert main(args) == 0
    assert sorted(os.listdir(workdir / "runs")) == ["nominal", "nominal.rrd"]
    assert sorted(os.listdir(workdir / "runs" / "nominal")) == sorted(
        ["figure.png", "metrics.json", "scenario.toml", "timeseries.csv", "timeseries.parquet"]
    )
