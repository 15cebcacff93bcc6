"""What each end takes from the link and what it drops: the rig's command checks, the controller's answers."""

from __future__ import annotations

import math
import socket
import threading
from types import SimpleNamespace

import numpy as np
import pytest

from pam_axis.bridge import protocol as p
from pam_axis.bridge.client import ControlSession, Envelope
from pam_axis.bridge.link import Endpoint
from pam_axis.bridge.rig import RigLink, RigSettings
from pam_axis.twin.readings import SensorReading

READING = SensorReading(0.0, -0.33, 2.5e5, 5.5e5)


@pytest.fixture
def rig():
    endpoint = Endpoint(("127.0.0.1", 0))
    controller = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    controller.bind(("127.0.0.1", 0))
    endpoint.set_peer(controller.getsockname())
    link = RigLink(endpoint, RigSettings(pace="lockstep", timeout_s=0.3), None, 0.002, 5.0, 10.0, 100)
    link.counters.received = 1  # as after the hello
    yield link, controller, endpoint.address
    controller.close()
    endpoint.close()


def _answer_after_readings(controller, rig_address, datagrams):
    """Wait for the rig's readings, then send ``datagrams`` (the last one the good answer)."""

    def run():
        data, _ = controller.recvfrom(100)
        readings = p.decode_readings(data)
        for d in datagrams(readings.seq):
            controller.sendto(d, rig_address)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_the_rig_applies_only_the_command_for_its_readings(rig):
    link, controller, address = rig
    link.reset(READING)

    def datagrams(seq):
        return [
            p.encode_command(seq, 10.5, 5.0),  # above the valve's range: malformed
            p.encode_command(seq, 5.0, -0.1),  # below it
            p.encode_command(seq + 1, 6.0, 4.0),  # answers readings not sent yet: malformed
            p.encode_command(0, 6.0, 4.0),  # a late hello: a duplicate
            b"\x00" * 40,
            p.encode_command(seq, 6.5, 3.5),  # the answer
        ]

    thread = _answer_after_readings(controller, address, datagrams)
    assert link.step(READING) == (6.5, 3.5)
    thread.join()
    assert link.counters.malformed == 4
    assert link.counters.duplicated == 1
    assert link.applied_seq == 1


def test_the_rig_drops_duplicates_and_old_commands(rig):
    link, controller, address = rig
    link.reset(READING)
    thread = _answer_after_readings(controller, address, lambda seq: [p.encode_command(seq, 6.0, 4.0)])
    assert link.step(READING) == (6.0, 4.0)
    thread.join()

    def second(seq):
        return [p.encode_command(seq - 1, 7.0, 3.0), p.encode_command(seq, 5.5, 4.5)]

    thread = _answer_after_readings(controller, address, second)
    assert link.step(READING) == (5.5, 4.5)
    thread.join()
    assert link.counters.duplicated == 1  # the answer to readings 1 again
    assert link.counters.out_of_order == 0


def test_a_safe_stop_from_the_controller_latches_the_hold(rig):
    link, controller, address = rig
    link.reset(READING)
    thread = _answer_after_readings(
        controller, address, lambda seq: [p.encode_command(seq, 9.0, 1.0, p.CMD_SAFE_STOP)]
    )
    with pytest.raises(Exception, match="the controller asked for a safe stop"):
        link.step(READING)
    thread.join()
    assert link.voltages == (5.0, 5.0)
    assert link.safe_state == "the controller asked for a safe stop"


def test_a_safe_stop_answering_older_readings_is_honoured(rig):
    link, controller, address = rig
    link.reset(READING)
    thread = _answer_after_readings(controller, address, lambda seq: [p.encode_command(seq, 6.0, 4.0)])
    link.step(READING)
    thread.join()
    thread = _answer_after_readings(
        controller, address, lambda seq: [p.encode_command(seq - 1, 5.0, 5.0, p.CMD_SAFE_STOP)]
    )
    with pytest.raises(Exception, match="the controller asked for a safe stop"):
        link.step(READING)
    thread.join()
    assert link.voltages == (5.0, 5.0)


def test_lockstep_resends_the_readings_until_answered_then_times_out(rig):
    link, controller, _ = rig
    link.reset(READING)
    with pytest.raises(Exception, match=r"safe stop: no command for 0\.3 s"):
        link.step(READING)
    controller.setblocking(False)
    resent = 0
    while True:
        try:
            data = controller.recv(100)
        except BlockingIOError:
            break
        resent += p.decode_readings(data).seq == 1
    assert resent >= 10  # every 20 ms for 0.3 s
    assert link.counters.resent == resent - 1


class CountingController:
    """A stand-in controller: counts its steps, answers with voltages made from the reading."""

    def __init__(self):
        self.steps = 0
        self.resets = 0
        self.last = SimpleNamespace(tau_u_hat=0.5, carriage_mass=18.0, nmpc_time_s=1e-5)
        self.reference = SimpleNamespace(
            sample=lambda t: {"z": np.zeros_like(t), "p_mean": np.full_like(t, 4e5)}
        )

    def reset(self, reading):
        self.resets += 1

    def step(self, reading):
        self.steps += 1
        return 5.0 + reading.z, 5.0 - reading.z


def _session(samples=10, stale_s=0.2, z_limit=0.38):
    rig = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rig.bind(("127.0.0.1", 0))
    endpoint = Endpoint(("127.0.0.1", 0), rig.getsockname(), "--bind")
    envelope = Envelope(z_limit, 0.9e5, 7e5, stale_s=stale_s, connect_s=2.0)
    controller = CountingController()
    session = ControlSession(controller, endpoint, envelope, samples, 5.0, 0.002)
    return rig, endpoint, session, controller


def _play(rig, session, readings):
    """Act as the rig: wait for the hello, send ``readings`` one by one, collect every command."""
    commands = []

    def run():
        _, client = rig.recvfrom(100)
        rig.settimeout(0.05)
        for datagram in readings:
            rig.sendto(datagram, client)
            try:
                while True:
                    commands.append(p.decode_command(rig.recv(100)))
            except TimeoutError:
                pass

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    result = session.run()
    thread.join()
    return result, [c for c in commands if c is not None and c.seq != 0]


def test_the_controller_answers_a_resend_without_computing_again():
    rig, endpoint, session, controller = _session()
    readings = [p.encode_readings(1, 0.0, 0.01, 3e5, 3e5), p.encode_readings(1, 0.0, 0.01, 3e5, 3e5),
                p.encode_readings(2, 0.002, 0.02, 3e5, 3e5), p.encode_readings(1, 0.0, 0.5, 3e5, 3e5),
                b"junk", p.encode_readings(5, 0.008, 0.03, 3e5, 3e5),
                p.encode_readings(6, 0.010, 0.03, 3e5, 3e5, p.RIG_FINISHED)]  # fmt: skip
    result, commands = _play(rig, session, readings)
    rig.close()
    endpoint.close()
    assert result.stop is None
    assert controller.steps == 3 and controller.resets == 1
    assert [c.seq for c in commands[:4]] == [1, 1, 2, 5]
    assert commands[0] == commands[1]  # the resend's answer is the first answer
    assert math.isclose(commands[2].valve_left_v, 5.02)
    assert commands[-1].status & p.CMD_FINISHED
    link = result.link
    assert (link["duplicated"], link["out_of_order"], link["malformed"], link["lost"]) == (1, 1, 1, 2)
    np.testing.assert_array_equal(result.series["z_sensor_m"], [0.01, 0.02, 0.03])


@pytest.mark.parametrize(
    ("datagram", "needle"),
    [
        (p.encode_readings(2, 0.002, 0.385, 3e5, 3e5), "encoder reads z = 385.0 mm"),
        (p.encode_readings(2, 0.002, -0.385, 3e5, 3e5), "encoder reads z = -385.0 mm"),
        (p.encode_readings(2, 0.002, 0.0, 0.5e5, 3e5), "left pressure reads 0.500 bar"),
        (p.encode_readings(2, 0.002, 0.0, 3e5, 7.5e5), "right pressure reads 7.500 bar"),
        (p.encode_readings(2, 0.002, 0.0, 3e5, 3e5, p.RIG_SAFE_STATE), "the rig reports its safe state"),
    ],
    ids=["z_high", "z_low", "p_left_low", "p_right_high", "rig_safe_state"],
)
def test_the_envelope_stops_with_hold_commands(datagram, needle):
    rig, endpoint, session, controller = _session()
    result, commands = _play(rig, session, [p.encode_readings(1, 0.0, 0.0, 3e5, 3e5), datagram])
    rig.close()
    endpoint.close()
    assert needle in result.stop
    assert result.stop_t_s == 0.002
    assert controller.steps == 1  # the readings outside were never given to the controller
    stops = [c for c in commands if c.status & p.CMD_SAFE_STOP]
    assert stops and all(c.valve_left_v == c.valve_right_v == 5.0 for c in stops)


def test_stale_readings_stop_the_controller():
    rig, endpoint, session, controller = _session(stale_s=0.1)
    result, _ = _play(rig, session, [p.encode_readings(1, 0.0, 0.0, 3e5, 3e5)])
    rig.close()
    endpoint.close()
    assert result.stop == "readings stale for 100 ms"
    assert controller.steps == 1
