"""Datagrams packed into and decoded from buffers allocated once: the same bytes, the same checks."""

from __future__ import annotations

import socket

import pytest

from pam_axis.bridge import protocol as p
from pam_axis.bridge.link import Endpoint


def test_packing_in_place_gives_the_encoded_bytes():
    readings = bytearray(b"\xff" * p.READINGS_SIZE)  # a buffer that held something else before
    p.pack_readings_into(readings, 7, 0.014, -0.125, 4.5e5, 3.25e5, p.RIG_SAFE_STATE)
    assert bytes(readings) == p.encode_readings(7, 0.014, -0.125, 4.5e5, 3.25e5, p.RIG_SAFE_STATE)
    command = bytearray(b"\xff" * p.COMMAND_SIZE)
    p.pack_command_into(command, 7, 5.5, 4.25, p.CMD_FINISHED)
    assert bytes(command) == p.encode_command(7, 5.5, 4.25, p.CMD_FINISHED)
    p.pack_command_into(command, 8, 6.0, 4.0)  # packed again in place: the status is cleared
    assert p.decode_command(command) == p.Command(8, 6.0, 4.0, 0)


def test_a_receive_buffer_is_decoded_by_the_datagram_size_not_its_length():
    buffer = bytearray(p.MAX_DATAGRAM + 1)
    buffer[: p.READINGS_SIZE] = p.encode_readings(3, 0.006, 0.1, 4e5, 5e5)
    assert p.decode_readings(buffer, p.READINGS_SIZE) == p.Readings(3, 0.006, 0.1, 4e5, 5e5, 0)
    assert p.decode_readings(buffer) is None  # the whole buffer is one byte too long for a datagram
    assert p.decode_readings(buffer, p.READINGS_SIZE - 1) is None
    assert p.decode_readings(buffer, p.READINGS_SIZE + 1) is None
    # a shorter command after the readings: the readings' tail left in the buffer changes nothing
    buffer[: p.COMMAND_SIZE] = p.encode_command(3, 5.0, 6.5)
    assert p.decode_command(buffer, p.COMMAND_SIZE) == p.Command(3, 5.0, 6.5, 0)
    assert p.decode_readings(buffer, p.READINGS_SIZE) is None  # the command's kind is not readings


@pytest.fixture
def sockets():
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other.bind(("127.0.0.1", 0))
    yield peer, other
    peer.close()
    other.close()


def test_receive_returns_the_peers_datagram_in_the_buffer_and_counts_the_rest(sockets):
    peer, other = sockets
    with Endpoint(("127.0.0.1", 0), peer.getsockname()) as endpoint:
        assert endpoint.receive(0.005) == -1  # nothing came
        other.sendto(b"from someone else", endpoint.address)
        peer.sendto(p.encode_command(4, 5.0, 5.0), endpoint.address)
        n = endpoint.receive(1.0)
        assert n == p.COMMAND_SIZE
        assert bytes(endpoint.buffer[:n]) == p.encode_command(4, 5.0, 5.0)
        assert endpoint.counters.foreign == 1
        peer.sendto(b"x" * (p.MAX_DATAGRAM + 50), endpoint.address)
        assert endpoint.receive(1.0) == p.MAX_DATAGRAM + 1  # truncated to the buffer: shows as oversized
        assert endpoint.counters.received == 0  # counting valid datagrams is the caller's


def test_without_a_peer_receive_tells_the_sender(sockets):
    peer, _ = sockets
    with Endpoint(("127.0.0.1", 0)) as endpoint:
        peer.sendto(p.encode_command(0, 5.0, 5.0), endpoint.address)
        assert endpoint.receive(1.0) == p.COMMAND_SIZE
        assert endpoint.sender == peer.getsockname()
        endpoint.set_peer(endpoint.sender)
        endpoint.send(p.encode_readings(1, 0.0, 0.0, 3e5, 3e5))
        assert peer.recv(100) == p.encode_readings(1, 0.0, 0.0, 3e5, 3e5)
        assert endpoint.counters.sent == 1
