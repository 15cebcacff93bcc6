"""Lockstep over 127.0.0.1 is the offline loop, exactly: the same readings and the same valve voltages.

``pam-axis control`` against ``pam-axis serve --pace lockstep`` (two processes, UDP) against the in-process
closed loop of ``pam-axis run``: every sample of the controller's side and of the plant's side agrees, also
with the rti method and the mass estimate, with a plant file and a controller-model file, and through a link
that drops, doubles and reorders datagrams.
"""

from __future__ import annotations

import functools
import json
import socket
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from link_helpers import LossyProxy, Served, run_control, start_serve

from pam_axis.scenarios.closed_loop.runner import run_scenario
from pam_axis.scenarios.outputs import columns
from pam_axis.scenarios.outputs.bars import MOVING_BAR_M, STEADY_BAR_M
from pam_axis.scenarios.outputs.results import read_timeseries_csv
from pam_axis.scenarios.schema.scenario import ParameterFiles, load_builtin
from pam_axis.twin.recording import read_recording, recording_bytes, recording_columns

REPO = Path(__file__).resolve().parents[2]
RIG_PLANT = REPO / "examples" / "rig" / "rig.toml"
#: The controller's side, compared sample by sample (its compute time is the wall clock's).
CONTROLLER_COLUMNS = [c for c in columns.CONTROLLER_SIDE if c != columns.NMPC_TIME]
#: The plant's side: what the twin knows (the controller's estimates are not sent over the link).
PLANT_COLUMNS = [
    c for c in columns.SERIES if c not in (columns.NMPC_TIME, columns.TAU_U_HAT, columns.MASS_HAT)
]
#: Lockstep never waits for the wall clock; a loaded test machine may still stall a process for a while.
PATIENT = ("--stale-ms", "5000")


@functools.cache
def _offline(duration_s=None, plant=None, model=None, **overrides):
    """Return the offline run's series (computed once per set of arguments; the callers only read it)."""
    scenario = load_builtin("nominal", ParameterFiles(plant=plant, controller_model=model))
    if overrides:
        scenario = scenario.with_overrides(**overrides)
    if duration_s is not None:
        scenario = scenario.with_overrides(duration_s=duration_s)
    return run_scenario(scenario).series


def _assert_same(link: dict, offline: dict, names: list[str]) -> None:
    assert len(link["t_s"]) == len(offline["t_s"]) > 0
    for name in names:
        np.testing.assert_allclose(link[name], offline[name], rtol=0, atol=1e-9, err_msg=name)


def _lockstep(tmp_path: Path, serve_args=(), control_args=(), proxy=None):
    served = start_serve("nominal", tmp_path / "serve", "--pace", "lockstep", *serve_args)
    rig = f"{served.host}:{served.port}"
    if proxy is not None:
        proxy.rig = (served.host, served.port)
        rig = proxy.address
    control = run_control("nominal", rig, tmp_path / "control", *PATIENT, *control_args)
    code, _, err = served.wait()
    assert control.returncode == 0, control.stderr[-3000:]
    assert code == 0, err[-3000:]
    return served, read_timeseries_csv(tmp_path / "control" / "timeseries.csv")


def _noisy_session(tmp_path: Path) -> tuple[Served, LossyProxy, dict]:
    """Run 1 s in lockstep through a lossy proxy that also injects garbage, a stranger sending to the rig.

    3 % of the datagrams dropped, 3 % doubled, 3 % reordered, both ways (the whole run's test takes 1 %):
    a dozen of each in the short run.
    """
    stop = threading.Event()

    def intruder(port: int) -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            while not stop.wait(0.005):
                s.sendto(b"PAMX" + bytes(52), ("127.0.0.1", port))  # right size, from a stranger

    lossy = {"drop": 0.03, "duplicate": 0.03, "reorder": 0.03}
    with LossyProxy(("127.0.0.1", 0), seed=3, malformed=0.03, **lossy) as proxy:
        served = start_serve("nominal", tmp_path / "serve", "--pace", "lockstep", "--duration-s", "1.0")
        proxy.rig = (served.host, served.port)
        thread = threading.Thread(target=intruder, args=(served.port,), daemon=True)
        thread.start()
        try:
            control = run_control("nominal", proxy.address, tmp_path / "control", *PATIENT)
            code, _, err = served.wait()
        finally:
            stop.set()
            thread.join()
    assert control.returncode == 0 and code == 0, (control.stderr[-2000:], err[-2000:])
    control_link = json.loads((tmp_path / "control" / "metrics.json").read_text())["link"]
    return served, proxy, control_link


@pytest.fixture(scope="module")
def short_sessions(tmp_path_factory: pytest.TempPathFactory) -> SimpleNamespace:
    """Run the two short (1 s) lockstep sessions side by side, and the offline run they must equal.

    ``clean``: a direct link, with the rig logger's recording and a Rerun recording; ``noisy``: through a
    lossy proxy that also injects malformed datagrams, with a stranger sending to the rig. Lockstep never
    waits for the wall clock, so the two sessions sharing the machine's cores changes neither.
    """
    clean, noisy = tmp_path_factory.mktemp("clean"), tmp_path_factory.mktemp("noisy")
    recording, rrd = clean / "rec.csv", clean / "session.rrd"
    with ThreadPoolExecutor(2) as pool:
        clean_run = pool.submit(
            _lockstep, clean, ("--duration-s", "1.0"), ("--recording", str(recording), "--save", str(rrd))
        )
        noisy_run = pool.submit(_noisy_session, noisy)
        served, controller_side = clean_run.result()
        noisy_served, proxy, noisy_control_link = noisy_run.result()
    # after the sessions: the proxy's threads in this process must not wait for the offline run's
    offline = _offline(duration_s=1.0)
    return SimpleNamespace(
        served=served, controller_side=controller_side, recording=recording, rrd=rrd, offline=offline,
        noisy_served=noisy_served, proxy=proxy, noisy_control_link=noisy_control_link,
        noisy_controller_side=read_timeseries_csv(noisy / "control" / "timeseries.csv"),
    )  # fmt: skip


def test_short_lockstep_run_is_the_offline_loop(short_sessions: SimpleNamespace) -> None:
    run, offline = short_sessions, short_sessions.offline
    _assert_same(run.controller_side, offline, CONTROLLER_COLUMNS)
    _assert_same(run.served.series(), offline, PLANT_COLUMNS)
    # the rig logger's recording, as identify dynamics reads it: the offline run's, byte for byte
    assert run.recording.read_bytes() == recording_bytes(recording_columns(offline), ".csv")
    assert len(read_recording(run.recording)) == len(offline["t_s"])
    assert run.rrd.stat().st_size > 10_000
    link = run.served.metrics()["link"]
    assert link["samples"] == len(offline["t_s"]) + 1  # and the finished readings
    assert link["malformed"] == link["foreign"] == link["lost"] == 0


def test_malformed_and_foreign_datagrams_are_counted_and_ignored(short_sessions: SimpleNamespace) -> None:
    run = short_sessions
    assert run.proxy.counts.injected > 10
    link = run.noisy_served.metrics()["link"]
    assert link["foreign"] > 0
    assert link["malformed"] > 0
    assert run.noisy_control_link["malformed"] > 0
    _assert_same(run.noisy_controller_side, run.offline, CONTROLLER_COLUMNS)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("case", "serve_args", "control_args", "offline"),
    [
        ("paper", (), (), {}),
        (
            "rti_mass",
            (),
            ("--method", "rti", "--mass-estimation"),
            {"method": "rti", "mass_estimation": True},
        ),
        (
            "files",
            ("--plant", str(RIG_PLANT)),
            ("--controller-model", "MODEL"),
            {"plant": str(RIG_PLANT), "model": "MODEL"},
        ),
    ],
)
def test_whole_nominal_run_in_lockstep_is_the_offline_run(tmp_path, case, serve_args, control_args, offline):
    model = tmp_path / "model.toml"
    model.write_text("[mechanics]\ncarriage_mass = 22.0\n[valve]\nsonic_conductance = 2.5e-8\n")
    control_args = tuple(str(model) if a == "MODEL" else a for a in control_args)
    offline = {k: (str(model) if v == "MODEL" else v) for k, v in offline.items()}
    served, controller_side = _lockstep(tmp_path, serve_args, control_args)
    reference = _offline(**offline)
    _assert_same(controller_side, reference, CONTROLLER_COLUMNS)
    _assert_same(served.series(), reference, PLANT_COLUMNS)


@pytest.mark.slow
def test_lossy_link_is_counted_and_changes_nothing(tmp_path: Path) -> None:
    """1 % of the datagrams dropped, 1 % doubled, 1 % reordered, both ways: lockstep absorbs it exactly."""
    with LossyProxy(("127.0.0.1", 0), seed=7, drop=0.01, duplicate=0.01, reorder=0.01) as proxy:
        served, controller_side = _lockstep(tmp_path, proxy=proxy)
    counts = proxy.counts
    assert counts.dropped > 20 and counts.duplicated > 20 and counts.reordered > 20
    link = served.metrics()["link"]
    assert link["resent"] > 0 and link["duplicated"] > 0
    control_link = json.loads((tmp_path / "control" / "metrics.json").read_text())["link"]
    assert control_link["duplicated"] > 0
    reference = _offline()
    _assert_same(controller_side, reference, CONTROLLER_COLUMNS)
    metrics = served.metrics()
    assert metrics["max_position_error_moving_m"] <= MOVING_BAR_M
    assert metrics["max_position_error_steady_m"] <= STEADY_BAR_M


def test_a_short_lossy_link_is_counted_and_changes_nothing(short_sessions: SimpleNamespace) -> None:
    """The fast form of :func:`test_lossy_link_is_counted_and_changes_nothing` (the whole run, slow)."""
    run = short_sessions
    counts = run.proxy.counts
    assert counts.dropped > 0 and counts.duplicated > 0 and counts.reordered > 0
    link = run.noisy_served.metrics()["link"]
    assert link["resent"] > 0 and link["duplicated"] > 0
    assert run.noisy_control_link["duplicated"] > 0
    _assert_same(run.noisy_served.series(), run.offline, PLANT_COLUMNS)
    assert run.noisy_served.metrics()["max_position_error_moving_m"] <= MOVING_BAR_M
