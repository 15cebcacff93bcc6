"""What the bridge tests share: ``pam-axis serve`` / ``control`` as processes, and a lossy UDP proxy."""

from __future__ import annotations

import json
import os
import random
import re
import select
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pam_axis.scenarios.outputs.results import read_timeseries_csv

LISTENING = re.compile(r"listening on (\S+):(\d+) \(pace (\w+)\)")


def pam_axis(*args: str) -> list[str]:
    """Return the command line of ``pam-axis ARGS`` with this interpreter."""
    return [sys.executable, "-m", "pam_axis", *args]


@dataclass
class Served:
    """A running ``pam-axis serve``."""

    proc: subprocess.Popen
    host: str
    port: int
    out: Path

    def wait(self, timeout: float = 120.0) -> tuple[int, str, str]:
        """Wait for the end; returns (exit code, stdout after the listening line, stderr)."""
        stdout, stderr = self.proc.communicate(timeout=timeout)
        return self.proc.returncode, stdout, stderr

    def metrics(self) -> dict:
        return json.loads((self.out / "metrics.json").read_text())

    def series(self) -> dict[str, np.ndarray]:
        return read_timeseries_csv(self.out / "timeseries.csv")


def start_serve(scenario: str, out: Path, *args: str, timeout: float = 120.0) -> Served:
    """Start ``pam-axis serve SCENARIO --listen 127.0.0.1:0 --out OUT ARGS`` and wait for its address."""
    proc = subprocess.Popen(
        pam_axis("serve", scenario, "--listen", "127.0.0.1:0", "--out", str(out), "--wait-s", "120", *args),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    deadline = time.monotonic() + timeout
    assert proc.stdout is not None
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stdout], [], [], 1.0)
        if ready:
            line = proc.stdout.readline()
            match = LISTENING.search(line)
            if match:
                return Served(proc, match.group(1), int(match.group(2)), out)
            if not line and proc.poll() is not None:
                break
        elif proc.poll() is not None:
            break
    proc.kill()
    _, err = proc.communicate()
    raise AssertionError(f"serve did not start listening: {err[-3000:]}")


def run_control(
    scenario: str, rig: str, out: Path, *args: str, timeout: float = 180.0
) -> subprocess.CompletedProcess:
    """Run ``pam-axis control SCENARIO --rig RIG --out OUT ARGS`` to its end."""
    return subprocess.run(
        pam_axis("control", scenario, "--rig", rig, "--out", str(out), *args),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def start_control(scenario: str, rig: str, out: Path, *args: str) -> subprocess.Popen:
    """Start ``pam-axis control`` without waiting for it."""
    return subprocess.Popen(
        pam_axis("control", scenario, "--rig", rig, "--out", str(out), *args),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@dataclass
class ProxyCounts:
    """What a :class:`LossyProxy` did to the datagrams it forwarded."""

    forwarded: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0
    injected: int = 0
    kinds: dict[str, int] = field(default_factory=dict)


class LossyProxy:
    """A UDP proxy between a controller and a rig that drops, doubles and reorders datagrams (seeded).

    The controller talks to the proxy's address as if it were the rig; the proxy forwards to the rig from one
    socket, so the rig sees the proxy as its peer. Each datagram is dropped with probability ``drop``, sent
    twice with ``duplicate``, or held back and sent after the next datagram in the same direction with
    ``reorder``. ``malformed`` is the probability of sending a garbage datagram ahead of a forwarded one.
    """

    def __init__(
        self,
        rig: tuple[str, int],
        seed: int,
        drop: float = 0.0,
        duplicate: float = 0.0,
        reorder: float = 0.0,
        malformed: float = 0.0,
    ) -> None:
        self.rig = rig
        self.rng = random.Random(seed)
        self.p = (drop, duplicate, reorder, malformed)
        self.counts = ProxyCounts()
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.client: tuple[str, int] | None = None
        self._held: dict[str, bytes | None] = {"up": None, "down": None}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    @property
    def address(self) -> str:
        host, port = self.front.getsockname()
        return f"{host}:{port}"

    def __enter__(self) -> LossyProxy:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.front.close()
        self.back.close()

    def _forward(self, direction: str, data: bytes) -> None:
        sock, target = (self.back, self.rig) if direction == "up" else (self.front, self.client)
        drop, duplicate, reorder, malformed = self.p
        rng, counts = self.rng, self.counts
        if rng.random() < malformed:
            sock.sendto(bytes(rng.randrange(256) for _ in range(len(data))), target)
            counts.injected += 1
        held = self._held[direction]
        x = rng.random()
        if x < drop:
            counts.dropped += 1
        elif x < drop + duplicate:
            sock.sendto(data, target)
            sock.sendto(data, target)
            counts.duplicated += 1
        elif x < drop + duplicate + reorder and held is None:
            self._held[direction] = data
            counts.reordered += 1
            return
        else:
            sock.sendto(data, target)
        counts.forwarded += 1
        if held is not None:
            sock.sendto(held, target)
            self._held[direction] = None

    def _run(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self.front, self.back], [], [], 0.05)
            for sock in ready:
                data, sender = sock.recvfrom(2048)
                if sock is self.front:
                    self.client = sender
                    self._forward("up", data)
                elif self.client is not None:
                    self._forward("down", data)
