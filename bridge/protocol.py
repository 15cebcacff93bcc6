"""The wire protocol between a rig and its controller (``docs/protocol.md``), version 1.

Two UDP datagrams with a fixed little-endian layout, each starting with the same 8-byte header (magic
``b"PAMX"``, protocol version, message kind):

- :data:`READINGS` (rig -> controller, 56 bytes): sequence number, rig time stamp, encoder position and the
  two absolute muscle pressures, status bits (:data:`RIG_SAFE_STATE`, :data:`RIG_FINISHED`);
- :data:`COMMAND` (controller -> rig, 40 bytes): the sequence number of the readings it answers (0 before the
  first readings: a *hello*), the two valve voltages, status bits (:data:`CMD_FINISHED`,
  :data:`CMD_SAFE_STOP`).

:func:`decode_readings` and :func:`decode_command` check a datagram completely (size, magic, version, kind,
finite numbers, no unknown status bits, reserved word zero) and return ``None`` for anything else: the caller
counts it as malformed and never applies it. They read a receive buffer in place (its first ``size`` bytes),
and :func:`pack_readings_into` / :func:`pack_command_into` write a datagram into a buffer allocated once: the
loops of both ends pack and unpack without a copy per datagram.
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

MAGIC = b"PAMX"
VERSION = 1
KIND_READINGS = 1
KIND_COMMAND = 2

#: magic, version, kind | seq, t_s, z_m, p_left_pa, p_right_pa | status, reserved
READINGS = struct.Struct("<4sHHQddddII")
#: magic, version, kind | seq, valve_left_v, valve_right_v | status, reserved
COMMAND = struct.Struct("<4sHHQddII")

#: Readings status: the rig is in its safe state (its watchdog tripped or the controller asked for a safe
#: stop); it holds the valves closed and applies no command until the run ends.
RIG_SAFE_STATE = 1 << 0
#: Readings status: the last readings of the run; the rig applies no more commands.
RIG_FINISHED = 1 << 1
RIG_STATUS_BITS = RIG_SAFE_STATE | RIG_FINISHED

#: Command status: the controller is done (its trajectory ended); the rig may end the run.
CMD_FINISHED = 1 << 0
#: Command status: the controller stopped for safety; the rig goes to its safe state at once.
CMD_SAFE_STOP = 1 << 1
CMD_STATUS_BITS = CMD_FINISHED | CMD_SAFE_STOP

#: Sizes of the two datagrams, bytes.
READINGS_SIZE = READINGS.size
COMMAND_SIZE = COMMAND.size
#: The largest datagram either end ever needs to receive (a larger one is malformed).
MAX_DATAGRAM = max(READINGS_SIZE, COMMAND_SIZE)


class Readings(NamedTuple):
    """A decoded readings datagram (SI units); a named tuple (made per datagram: cheap to make).

    Attributes
    ----------
    seq : int
        Sequence number, 1, 2, ... (strictly increasing over a run; a repeat is a resend).
    t_s : float
        Rig time stamp of the sample, s.
    z_m : float
        Encoder position of the carriage, m.
    p_left_pa, p_right_pa : float
        Absolute muscle pressures, Pa.
    status : int
        :data:`RIG_SAFE_STATE` | :data:`RIG_FINISHED`.
    """

    seq: int
    t_s: float
    z_m: float
    p_left_pa: float
    p_right_pa: float
    status: int


class Command(NamedTuple):
    """A decoded command datagram (SI units); a named tuple (made per datagram: cheap to make).

    Attributes
    ----------
    seq : int
        Sequence number of the readings it answers (0: a hello before the first readings).
    valve_left_v, valve_right_v : float
        Valve voltages, V.
    status : int
        :data:`CMD_FINISHED` | :data:`CMD_SAFE_STOP`.
    """

    seq: int
    valve_left_v: float
    valve_right_v: float
    status: int


def encode_readings(
    seq: int, t_s: float, z_m: float, p_left_pa: float, p_right_pa: float, status: int = 0
) -> bytes:
    """Pack a readings datagram."""
    return READINGS.pack(MAGIC, VERSION, KIND_READINGS, seq, t_s, z_m, p_left_pa, p_right_pa, status, 0)


def encode_command(seq: int, valve_left_v: float, valve_right_v: float, status: int = 0) -> bytes:
    """Pack a command datagram."""
    return COMMAND.pack(MAGIC, VERSION, KIND_COMMAND, seq, valve_left_v, valve_right_v, status, 0)


def pack_readings_into(
    buffer: bytearray, seq: int, t_s: float, z_m: float, p_left_pa: float, p_right_pa: float, status: int = 0
) -> None:
    """Pack a readings datagram into ``buffer`` (its first 56 bytes): the bytes of :func:`encode_readings`."""
    _pack_readings(buffer, 0, MAGIC, VERSION, KIND_READINGS, seq, t_s, z_m, p_left_pa, p_right_pa, status, 0)


def pack_command_into(
    buffer: bytearray, seq: int, valve_left_v: float, valve_right_v: float, status: int = 0
) -> None:
    """Pack a command datagram into ``buffer`` (its first 40 bytes): the bytes of :func:`encode_command`."""
    _pack_command(buffer, 0, MAGIC, VERSION, KIND_COMMAND, seq, valve_left_v, valve_right_v, status, 0)


_pack_readings = READINGS.pack_into
_pack_command = COMMAND.pack_into
_unpack_readings = READINGS.unpack_from
_unpack_command = COMMAND.unpack_from
_isfinite = math.isfinite


def decode_readings(data: bytes | bytearray | memoryview, size: int | None = None) -> Readings | None:
    """Unpack and check a readings datagram; ``None`` if it is malformed in any way.

    Parameters
    ----------
    data : bytes, bytearray or memoryview
        The datagram, or a receive buffer that holds it at its start.
    size : int, optional
        The datagram's size in bytes (default ``len(data)``).
    """
    if (len(data) if size is None else size) != READINGS_SIZE:
        return None
    magic, version, kind, seq, t, z, pl, pr, status, reserved = _unpack_readings(data)
    if magic != MAGIC or version != VERSION or kind != KIND_READINGS or reserved != 0:
        return None
    if status & ~RIG_STATUS_BITS or seq == 0:
        return None
    if not (_isfinite(t) and _isfinite(z) and _isfinite(pl) and _isfinite(pr)):
        return None
    return Readings(seq, t, z, pl, pr, status)


def decode_command(data: bytes | bytearray | memoryview, size: int | None = None) -> Command | None:
    """Unpack and check a command datagram; ``None`` if it is malformed in any way.

    Parameters
    ----------
    data : bytes, bytearray or memoryview
        The datagram, or a receive buffer that holds it at its start.
    size : int, optional
        The datagram's size in bytes (default ``len(data)``).
    """
    if (len(data) if size is None else size) != COMMAND_SIZE:
        return None
    magic, version, kind, seq, vl, vr, status, reserved = _unpack_command(data)
    if magic != MAGIC or version != VERSION or kind != KIND_COMMAND or reserved != 0:
        return None
    if status & ~CMD_STATUS_BITS:
        return None
    if not (_isfinite(vl) and _isfinite(vr)):
        return None
    return Command(seq, vl, vr, status)
