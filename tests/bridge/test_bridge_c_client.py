"""The C controller of ``examples/bridge/pd_client.c`` against the rig link (``docs/protocol.md``).

Two kinds of test:

- against a fake rig, a socket in the test that packs its datagrams with
  :func:`pam_axis.bridge.protocol.encode_readings`: the client drops and counts what the document says it
  must drop (malformed, foreign, out of order), answers a resend with the same command, and stops on the
  rig's finished / safe-state readings or when the readings go stale;
- against ``pam-axis serve nominal --pace lockstep``: the whole nominal run closed by the C client, its
  true tracking from the serve's ``metrics.json`` within 5 mm.

The client is compiled with the system's C compiler (skipped if there is none) with ``-Werror -pedantic``.
"""

from __future__ import annotations

import json
import math
import re
import select
import shutil
import socket
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from link_helpers import start_serve

from pam_axis.bridge import protocol

REPO = Path(__file__).resolve().parents[2]
SOURCE = REPO / "examples" / "bridge" / "pd_client.c"
CFLAGS = ("-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")
COUNTERS = ("samples", "lost", "duplicated", "out_of_order", "malformed", "foreign")
#: The nominal scenario's samples (10.768 s at 2 ms); the rig sends one more readings, the finished one.
NOMINAL_SAMPLES = 5384


# ---------------------------------------------------------------------------------------------- helpers
@pytest.fixture(scope="module")
def pd_client(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Compile ``pd_client.c`` warning-free (``-Werror -pedantic``); skip without a C compiler."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler (neither cc nor gcc on PATH)")
    exe = tmp_path_factory.mktemp("pd_client") / "pd_client"
    done = subprocess.run(
        [cc, *CFLAGS, "-o", str(exe), str(SOURCE), "-lm"], capture_output=True, text=True, check=False
    )
    assert done.returncode == 0, f"{cc} failed:\n{done.stderr}"
    assert done.stderr == "", f"compiler output:\n{done.stderr}"
    return exe


def counters_of(stdout: str) -> dict[str, float]:
    """Parse the counters and the error figure the client prints at its end (``name value`` lines)."""
    found = dict(re.findall(r"^(\w+) (\d+(?:\.\d+)?)$", stdout, flags=re.MULTILINE))
    missing = [k for k in (*COUNTERS, "max_error_moving_mm") if k not in found]
    assert not missing, f"client printed no {missing}:\n{stdout}"
    return {k: float(v) for k, v in found.items()}


class FakeRig:
    """A socket playing the rig's end of the link for one client process.

    Parameters
    ----------
    exe : Path
        The compiled client.
    reference : Path
        Its reference CSV.
    args : str
        Further command-line options of the client.
    """

    def __init__(self, exe: Path, reference: Path, *args: str) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        port = self.sock.getsockname()[1]
        self.proc = subprocess.Popen(
            [str(exe), "127.0.0.1", str(port), str(reference), *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.client: tuple[str, int] | None = None

    def receive(self, window_s: float) -> list[bytes]:
        """Every datagram from the client within ``window_s``, or until the client has exited and sent all."""
        got: list[bytes] = []
        deadline = time.monotonic() + window_s
        while (left := deadline - time.monotonic()) > 0.0:
            exited = self.proc.poll() is not None  # before the select: all it sent is readable by then
            ready, _, _ = select.select([self.sock], [], [], min(left, 0.02))
            if not ready:
                if exited:
                    break
                continue
            data, sender = self.sock.recvfrom(4096)
            self.client = self.client or sender
            got.append(data)
        return got

    def first(self, window_s: float = 2.0) -> bytes:
        """Return the first datagram from the client (its hello), within ``window_s``."""
        ready, _, _ = select.select([self.sock], [], [], window_s)
        assert ready, f"nothing from the client within {window_s} s"
        data, self.client = self.sock.recvfrom(4096)
        return data

    def answer(self, window_s: float = 2.0) -> protocol.Command:
        """Return the first command that is not a hello, within ``window_s``."""
        deadline = time.monotonic() + window_s
        while time.monotonic() < deadline:
            for data in self.receive(0.02):
                command = protocol.decode_command(data)
                assert command is not None, f"the client sent a malformed command {data!r}"
                if command.seq != 0:
                    return command
        raise AssertionError(f"no answer within {window_s} s")

    def send(self, data: bytes) -> None:
        """Send a datagram to the client."""
        assert self.client is not None, "the client's hello has not come yet"
        self.sock.sendto(data, self.client)

    def finish(self, timeout_s: float = 10.0) -> tuple[int, str, str]:
        """Wait for the client to exit: (exit code, stdout, stderr)."""
        out, err = self.proc.communicate(timeout=timeout_s)
        return self.proc.returncode, out, err

    def close(self) -> None:
        """Kill the client if it still runs, close the socket."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()
        self.sock.close()


@pytest.fixture
def flat_reference(tmp_path: Path) -> Path:
    """Write a reference at rest: z_ref = 0 m, 4 bar mean pressure, over 0..1 s."""
    path = tmp_path / "flat.csv"
    path.write_text("t_s,z_ref_m,p_mean_ref_pa\n0.0,0.0,400000.0\n1.0,0.0,400000.0\n")
    return path


def readings(seq: int, z: float = 0.0, status: int = 0) -> bytes:
    """Pack a valid readings datagram (t = 2 ms per seq, 4 bar in both muscles)."""
    return protocol.encode_readings(seq, 0.002 * (seq - 1), z, 4e5, 4e5, status)


def malformed_readings() -> dict[str, bytes]:
    """Give one readings datagram per way of being malformed that ``docs/protocol.md`` lists."""
    good = readings(2)
    fields = list(protocol.READINGS.unpack(good))

    def packed(index: int, value: object) -> bytes:
        changed = list(fields)
        changed[index] = value
        return protocol.READINGS.pack(*changed)

    return {
        "wrong magic": packed(0, b"PAMY"),
        "wrong version": packed(1, 2),
        "wrong kind": packed(2, protocol.KIND_COMMAND),
        "too short": good[:-1],
        "too long": good + b"\0",
        "a command": protocol.encode_command(2, 5.0, 5.0),
        "NaN position": packed(5, math.nan),
        "infinite pressure": packed(6, math.inf),
        "NaN time": packed(4, math.nan),
        "unknown status bit": packed(8, 1 << 2),
        "reserved word set": packed(9, 1),
        "seq 0": packed(3, 0),
    }


# ---------------------------------------------------------------------------------------------- fake rig
def test_client_drops_and_counts_what_the_protocol_rejects(pd_client: Path, flat_reference: Path) -> None:
    """Malformed and foreign datagrams are never answered; a resend gets the same command; gaps count.

    Before the first readings the client only sends hellos, whatever malformed or foreign datagram comes;
    after it, a malformed datagram gets no answer at all. The counters it prints at the end match what the
    fake rig sent.
    """
    rig = FakeRig(pd_client, flat_reference, "--stale-ms", "3000")
    try:
        hello = protocol.decode_command(rig.first())
        assert hello == protocol.Command(0, 5.0, 5.0, 0)
        bad = malformed_readings()
        for data in bad.values():
            rig.send(data)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stranger:  # valid, but not from the rig
            stranger.sendto(readings(1), rig.client)
        before = [protocol.decode_command(d) for d in rig.receive(0.3)]
        assert before and all(c == hello for c in before), "only hellos before the first valid readings"

        rig.send(readings(1, z=-0.01))  # 10 mm below the reference: the left valve opens
        first = rig.answer()
        assert first.seq == 1 and first.status == 0
        assert first.valve_left_v > 5.0 > first.valve_right_v

        for name, data in bad.items():
            rig.send(data)
            assert rig.receive(0.05) == [], f"the client answered a readings datagram with {name}"

        rig.send(readings(1, z=-0.01))  # a resend: the very same command again
        assert rig.answer() == first
        rig.send(readings(3))  # seq 2 lost
        assert rig.answer().seq == 3
        rig.send(readings(2))  # older than 3: out of order, not answered
        assert rig.receive(0.1) == []
        rig.send(readings(4, status=protocol.RIG_FINISHED))
        assert rig.answer() == protocol.Command(4, 5.0, 5.0, protocol.CMD_FINISHED)
        code, out, err = rig.finish()
    finally:
        rig.close()
    assert code == 0, err
    got = counters_of(out)
    assert {k: int(got[k]) for k in COUNTERS} == {
        "samples": 3,  # 1, 3 and the finished 4
        "lost": 1,
        "duplicated": 1,
        "out_of_order": 1,
        "malformed": 2 * len(bad),
        "foreign": 1,
    }


@pytest.mark.parametrize("how", ["stale", "safe state"])
def test_client_stops_with_a_safe_stop(pd_client: Path, flat_reference: Path, how: str) -> None:
    """Stale readings or the rig's safe state: SAFE_STOP commands at 5 V, exit 1, one line on stderr."""
    rig = FakeRig(pd_client, flat_reference, "--stale-ms", "100")
    try:
        rig.first()
        rig.send(readings(1))
        assert rig.answer().seq == 1
        if how == "safe state":
            rig.send(readings(2, status=protocol.RIG_SAFE_STATE))
        stops = [protocol.decode_command(d) for d in rig.receive(1.0)]
        code, out, err = rig.finish()
    finally:
        rig.close()
    seq = 2 if how == "safe state" else 1
    assert stops and all(c == protocol.Command(seq, 5.0, 5.0, protocol.CMD_SAFE_STOP) for c in stops)
    assert code == 1
    assert len(err.strip().splitlines()) == 1, err
    assert ("safe state" if how == "safe state" else "no valid readings") in err
    assert counters_of(out)["samples"] == seq


# ---------------------------------------------------------------------------------------------- the twin
@pytest.fixture(scope="module")
def nominal_reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Write the nominal scenario's reference on its 2 ms grid (t_s, z_ref_m, p_mean_ref_pa) as CSV."""
    from pam_axis.scenarios.closed_loop.runner import prepare
    from pam_axis.scenarios.schema.scenario import ParameterFiles, resolve_source

    prepared = prepare(resolve_source("nominal", ParameterFiles()))
    period = prepared.plant.simulation.control_period
    t = period * np.arange(NOMINAL_SAMPLES + 1)
    sampled = prepared.reference.sample(t)
    path = tmp_path_factory.mktemp("reference") / "nominal.csv"
    columns = (t, sampled["z"], sampled["p_mean"])
    rows = (",".join(repr(float(x)) for x in row) for row in zip(*columns, strict=True))
    path.write_text("t_s,z_ref_m,p_mean_ref_pa\n" + "\n".join(rows) + "\n")
    return path


@pytest.mark.slow
def test_client_tracks_the_nominal_run_within_5_mm(
    pd_client: Path, nominal_reference: Path, tmp_path: Path
) -> None:
    """The C client closes the whole nominal run of the twin: true tracking error within 5 mm throughout.

    The serve's ``metrics.json`` judges the tracking (the twin's true position, not the encoder); both ends
    agree on the samples and neither dropped a datagram. The client's stale limit is raised from its 50 ms:
    the two processes share the test machine's cores, and a scheduling pause is not what is tested here.
    """
    out = tmp_path / "serve"
    served = start_serve("nominal", out, "--pace", "lockstep")
    serve, port = served.proc, served.port
    series = tmp_path / "client.csv"
    try:
        client = subprocess.run(
            [
                str(pd_client),
                "127.0.0.1",
                str(port),
                str(nominal_reference),
                "--stale-ms",
                "2000",
                "--out",
                str(series),
            ],
            capture_output=True,
            text=True,
            timeout=600,
            check=False,
        )
        serve_out, log = serve.communicate(timeout=120)
    finally:
        if serve.poll() is None:
            serve.kill()
            serve.communicate()
    assert client.returncode == 0, client.stderr
    assert serve.returncode == 0, f"{serve_out}\n{log}"

    metrics = json.loads((out / "metrics.json").read_text())
    link = metrics["link"]
    assert metrics["error"] is None and link["safe_state"] is None
    assert metrics["max_position_error_m"] <= 5e-3, metrics["max_position_error_m"]
    assert link["malformed"] == 0 and link["foreign"] == 0
    assert link["lost"] == 0 and link["out_of_order"] == 0 and link["late"] == 0
    assert link["samples"] == NOMINAL_SAMPLES + 1  # the run's readings and the finished one
    assert link["received"] == NOMINAL_SAMPLES + 1  # the hello and one command a sample

    got = counters_of(client.stdout)
    assert int(got["samples"]) == link["samples"]
    assert {k: int(got[k]) for k in COUNTERS[1:]} == dict.fromkeys(COUNTERS[1:], 0)
    # The client's own figure (the encoder, 10 um steps) agrees with the twin's true moving error.
    assert abs(got["max_error_moving_mm"] - 1e3 * metrics["max_position_error_moving_m"]) < 0.1

    header, *rows = series.read_text().splitlines()
    assert header == "t_s,z_m,z_ref_m,valve_left_v,valve_right_v"
    assert len(rows) == NOMINAL_SAMPLES
    table = np.loadtxt(series, delimiter=",", skiprows=1)
    assert np.all((table[:, 3:] >= 0.0) & (table[:, 3:] <= 10.0))
