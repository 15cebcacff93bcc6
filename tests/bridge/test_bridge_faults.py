"""The link fails safe: a dead controller, a dead twin, a carriage outside the envelope, bad addresses."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from link_helpers import Served, start_control, start_serve

from pam_axis.scenarios.cli import main as cli

HOLD_V = 5.0
PERIOD_S = 0.002


def _wait_for_line(proc, text: str, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if text in line:
            return
        if not line and proc.poll() is not None:
            break
    raise AssertionError(f"never printed {text!r}: {proc.stderr.read()[-2000:]}")


#: The carriage held at the start: a kill at any time leaves it at rest (no stroke to brake).
HOLD = """
name = "hold"
description = "the carriage held at the start of the nominal strokes"

[trajectory]
start_m = -0.33
waypoints_m = [-0.33]
"""


def test_controller_killed_the_twin_holds_within_the_watchdog_time(tmp_path: Path) -> None:
    # 100 ms rather than the default 20: a test machine under load must not trip it before the kill
    scenario = tmp_path / "hold.toml"
    scenario.write_text(HOLD)
    served = start_serve(
        str(scenario), tmp_path / "serve", "--pace", "realtime", "--duration-s", "2.5", "--watchdog-ms", "100"
    )
    control = start_control(str(scenario), f"{served.host}:{served.port}", tmp_path / "control")
    _wait_for_line(control, "controller ready")
    # the carriage rests: the last command, held for the watchdog's 100 ms, keeps it in place (killed while
    # it brakes at a stroke's end, it would run into the end stop first, a safe stop before the watchdog's);
    # 0.8 s after "ready", so that a loaded machine has surely begun the session (0.4 s of commands)
    time.sleep(0.8)
    control.send_signal(signal.SIGKILL)
    control.wait()
    code, _, err = served.wait()
    assert code == 1, err[-2000:]
    assert "watchdog" in err and len(err.strip().splitlines()) == 1, err
    link = served.metrics()["link"]
    assert link["safe_state"].startswith("watchdog")
    s = served.series()
    commanded = (s["valve_left_v"] != HOLD_V) | (s["valve_right_v"] != HOLD_V)
    last_command_t = float(s["t_s"][np.flatnonzero(commanded)[-1]])
    tripped = link["safe_state_t_s"]
    assert tripped < 2.5 - 0.5  # long before the run's end
    # in realtime pace the twin's time is the wall clock's: held within the watchdog time (+ a period)
    assert tripped - last_command_t <= 0.100 + 2 * PERIOD_S
    after = s["t_s"] >= tripped
    assert (
        after.any()
        and np.all(s["valve_left_v"][after] == HOLD_V)
        and np.all(s["valve_right_v"][after] == HOLD_V)
    )


def test_twin_killed_the_controller_stops_sends_hold_and_writes_its_files(tmp_path: Path) -> None:
    # realtime: the run lasts its 10.8 s of wall time (lockstep may finish before the kill); a lenient
    # watchdog, so that a loaded test machine does not end the run first
    served = start_serve("nominal", tmp_path / "serve", "--pace", "realtime", "--watchdog-ms", "1000")
    control = start_control("nominal", f"{served.host}:{served.port}", tmp_path / "control")
    _wait_for_line(control, "controller ready")
    time.sleep(1.0)  # 0.2 s of samples (the rows asserted below) even if a loaded machine starts it late
    served.proc.send_signal(signal.SIGKILL)
    killed = time.monotonic()
    _, err = control.communicate(timeout=60)
    stopped = time.monotonic() - killed
    served.proc.wait()
    assert control.returncode == 1, err
    line = err.strip().splitlines()
    assert len(line) == 1 and "safe stop at t = " in line[0] and "readings stale for 50 ms" in line[0], err
    assert stopped < 30.0  # the stale limit, then the files; generous for a loaded machine
    metrics = json.loads((tmp_path / "control" / "metrics.json").read_text())
    assert metrics["stop"].startswith("readings stale")
    # stopped (and sent hold) once the readings were 50 ms stale, not later (a loaded machine adds a little)
    assert 0.05 <= metrics["link"]["silent_at_stop_s"] < 0.05 + 0.5
    rows = (tmp_path / "control" / "timeseries.csv").read_text().splitlines()
    assert len(rows) > 100
    assert (tmp_path / "control" / "figure.png").stat().st_size > 0


SIGNALS = {"SIGTERM": (signal.SIGTERM, 143, "terminated (SIGTERM)"), "SIGINT": (signal.SIGINT, 130,
           "interrupted (Ctrl-C)")}  # fmt: skip


FAULT = """
name = "valve_runaway"
description = "left valve stuck filling, right valve stuck venting: the carriage runs to an end"

[trajectory]
start_m = -0.33
waypoints_m = [0.33, -0.33]

[[events]]
time_s = 1.0
valve_stuck_v = 10.0
valve = "left"
duration_s = 2.0

[[events]]
time_s = 1.0
valve_stuck_v = 0.0
valve = "right"
duration_s = 2.0
"""


def _runaway(root: Path) -> tuple:
    """Run the twin with :data:`FAULT` in lockstep against a nominal controller, to the controller's stop."""
    scenario = root / "runaway.toml"
    scenario.parent.mkdir(parents=True)
    scenario.write_text(FAULT)
    served = start_serve(str(scenario), root / "serve", "--pace", "lockstep")
    control = start_control("nominal", f"{served.host}:{served.port}", root / "control", "--stale-ms", "5000")
    try:
        _, err = control.communicate(timeout=120)
        code, _, serve_err = served.wait()
    finally:
        for proc in (control, served.proc):
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    return control.returncode, err, root / "control", code, serve_err, root / "serve"


@pytest.fixture(scope="module")
def sessions(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple]:
    """Run the module's sessions that a loaded machine cannot disturb, side by side.

    A controller stopped by each signal of :data:`SIGNALS`: the whole nominal scenario (10.8 s) in realtime
    pace, so that the signal, 0.8 s after that controller's "ready", comes long before the rig would finish
    even on a loaded machine; the safe stop ends both ends at once. Their stale limit and watchdog are lenient
    (1 s), so that the other sessions' load ends neither early. And the plant fault of :data:`FAULT` in
    lockstep (which never waits for the wall clock). The processes start and write their files on both cores
    at once.
    Returns, per signal and for ``"runaway"``: the controller's exit code, its stderr, its out directory, the
    serve's exit code and stderr (and, for the runaway, the serve's out directory).
    """
    root = tmp_path_factory.mktemp("sessions")
    # A process started in the background by a shell without job control (as CI scripts often are) has
    # SIGINT ignored, and its children inherit that: Python then leaves SIGINT ignored and Ctrl-C never
    # reaches the controller. A handled signal is reset to the default in a child, so handle it here while
    # the sessions run.
    sigint_before = signal.getsignal(signal.SIGINT)
    if sigint_before == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return _sessions(root)
    finally:
        signal.signal(signal.SIGINT, sigint_before)


def _sessions(root: Path) -> dict[str, tuple]:
    """Run the sessions of :func:`sessions` in ``root``."""

    def serve(name: str) -> Served:
        return start_serve("nominal", root / name / "serve", "--pace", "realtime", "--watchdog-ms", "1000")

    def control(name: str) -> subprocess.Popen:
        """Start a controller and signal it 0.8 s after its own "ready", whenever the other one gets there."""
        rig = f"{served[name].host}:{served[name].port}"
        proc = start_control("nominal", rig, root / name / "control", "--stale-ms", "1000")
        _wait_for_line(proc, "controller ready")
        time.sleep(0.8)
        proc.send_signal(SIGNALS[name][0])
        return proc

    served: dict[str, Served] = {}
    controls: dict[str, subprocess.Popen] = {}
    out = {}
    with ThreadPoolExecutor(1 + len(SIGNALS)) as pool:
        runaway = pool.submit(_runaway, root / "runaway")
        try:
            served.update(zip(SIGNALS, pool.map(serve, SIGNALS), strict=True))
            controls.update(zip(SIGNALS, pool.map(control, SIGNALS), strict=True))
            for name in SIGNALS:
                _, err = controls[name].communicate(timeout=60)
                serve_code, _, serve_err = served[name].wait()
                out[name] = (controls[name].returncode, err, root / name / "control", serve_code, serve_err)
        finally:
            for proc in [*controls.values(), *(s.proc for s in served.values())]:
                if proc.poll() is None:
                    proc.kill()
                    proc.communicate()
        out["runaway"] = runaway.result()
    return out


@pytest.mark.parametrize("name", list(SIGNALS))
def test_a_signal_stops_the_controller_with_hold_and_its_files(sessions, name):
    _, code, cause = SIGNALS[name]
    returncode, err, out, serve_code, serve_err = sessions[name]
    assert returncode == code, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "safe stop at t = " in lines[0] and cause in lines[0], err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["stop"] == cause
    assert serve_code == 1 and "the controller asked for a safe stop" in serve_err, serve_err


def test_a_plant_fault_that_leaves_the_envelope_is_a_safe_stop(sessions) -> None:
    returncode, err, out, code, serve_err, serve_out = sessions["runaway"]
    assert returncode == 1, err
    assert "safe stop at t = " in err and "outside" in err and len(err.strip().splitlines()) == 1, err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["stop"].startswith(("encoder reads", "left pressure", "right pressure"))
    assert 1.0 < metrics["stop_t_s"] < 3.0
    assert code == 1 and "the controller asked for a safe stop" in serve_err, serve_err
    s = json.loads((serve_out / "metrics.json").read_text())
    assert s["link"]["safe_state"] == "the controller asked for a safe stop"
    assert not s["diverged"]  # stopped before the end stop


# ------------------------------------------------------------------------------------------------ bad input
def _one_line_exit_2(capsys, argv: list[str]) -> str:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


@pytest.mark.parametrize(
    ("option", "value", "needle"),
    [
        ("--listen", "nosuchhost.invalid:5005", "cannot resolve"),
        ("--listen", "127.0.0.1", "expected HOST:PORT"),
        ("--listen", "127.0.0.1:99999", "outside 0..65535"),
        ("--listen", "192.0.2.1:5005", "cannot bind"),  # not an address of this machine
        ("--peer", "nosuchhost.invalid:1", "cannot resolve"),
        ("--watchdog-ms", "0", "must be > 0"),
        ("--timeout-s", "nan", "must be > 0"),
    ],
)
def test_serve_refuses_bad_options_nothing_written(tmp_path, capsys, option, value, needle):
    argv = ["serve", "nominal", "--listen", "127.0.0.1:0", "--out", str(tmp_path / "out"), option, value]
    assert needle in _one_line_exit_2(capsys, argv)
    assert not (tmp_path / "out").exists()


def test_serve_refuses_a_port_in_use(tmp_path, capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        argv = ["serve", "nominal", "--listen", f"127.0.0.1:{port}", "--out", str(tmp_path / "out")]
        assert "the port is in use" in _one_line_exit_2(capsys, argv)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ('name = "x"\n[trajectory]\nstart_m = 0.9\nwaypoints_m = [0.0]\n', "x"),
        ('name = "x"\nbogus_key = 1\n', "bogus_key"),
    ],
)
def test_serve_refuses_a_scenario_the_twin_cannot_run(tmp_path, capsys, text, needle):
    scenario = tmp_path / "bad.toml"
    scenario.write_text(text)
    argv = ["serve", str(scenario), "--listen", "127.0.0.1:0", "--out", str(tmp_path / "out")]
    assert needle in _one_line_exit_2(capsys, argv)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--rig", "nosuchhost.invalid:5005"], "cannot resolve"),
        (["--rig", "127.0.0.1:0"], "port 0 names no rig"),
        (["--rig", "127.0.0.1:5005", "--stale-ms", "-1"], "must be > 0"),
        (["--rig", "127.0.0.1:5005", "--z-limit-m", "inf"], "must be > 0"),
        (["--rig", "127.0.0.1:5005", "--bind", "192.0.2.1:0"], "cannot bind"),
        (["--rig", "127.0.0.1:5005", "--recording", "rec.txt"], "--recording"),
        (["--rig", "127.0.0.1:5005", "--controller-model", "missing.toml"], "no such parameter file"),
    ],
)
def test_control_refuses_bad_options_nothing_written(tmp_path, capsys, monkeypatch, argv, needle):
    monkeypatch.chdir(tmp_path)
    full = ["control", "nominal", "--out", str(tmp_path / "out"), *argv]
    assert needle in _one_line_exit_2(capsys, full)
    assert not (tmp_path / "out").exists()


def test_control_without_a_rig_stops_after_its_connect_timeout(tmp_path, capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:  # bound, never answers
        silent.bind(("127.0.0.1", 0))
        port = silent.getsockname()[1]
        argv = ["control", "nominal", "--rig", f"127.0.0.1:{port}", "--connect-timeout-s", "0.3",
                "--out", str(tmp_path / "out")]  # fmt: skip
        assert cli.main(argv) == 1
        hellos = 0
        silent.setblocking(False)
        while True:
            try:
                data = silent.recv(100)
            except BlockingIOError:
                break
            hellos += data[:4] == b"PAMX" and len(data) == 40
    err = capsys.readouterr().err.strip()
    assert "no readings from the rig within 0.3 s" in err
    assert hellos >= 3  # one every 50 ms while it waited
