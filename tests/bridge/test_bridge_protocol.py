"""The wire protocol: the byte layout of docs/protocol.md, and every malformed datagram refused."""

from __future__ import annotations

import math
import re
import struct
from pathlib import Path

import pytest

from pam_axis.bridge import protocol as p

DOC = Path(__file__).resolve().parents[2] / "docs" / "protocol.md"


def test_layout_is_the_documented_one_byte_for_byte():
    data = p.encode_readings(7, 0.014, -0.125, 4.5e5, 3.25e5, p.RIG_SAFE_STATE)
    assert len(data) == 56 == p.READINGS.size
    assert data[:4] == b"PAMX"
    assert struct.unpack_from("<HH", data, 4) == (1, 1)
    assert struct.unpack_from("<Q", data, 8) == (7,)
    assert struct.unpack_from("<dddd", data, 16) == (0.014, -0.125, 4.5e5, 3.25e5)
    assert struct.unpack_from("<II", data, 48) == (1, 0)
    cmd = p.encode_command(7, 5.5, 4.25, p.CMD_SAFE_STOP)
    assert len(cmd) == 40 == p.COMMAND.size
    assert struct.unpack_from("<4sHHQddII", cmd) == (b"PAMX", 1, 2, 7, 5.5, 4.25, 2, 0)


def _offsets_in_doc(heading: str) -> dict[str, int]:
    text = DOC.read_text(encoding="utf-8").split(heading, 1)[1].split("###", 1)[0].split("##", 1)[0]
    rows = re.findall(r"^\| (\d+) \| (\d+) \| (\S+) \| `(\w+)` \|", text, flags=re.M)
    return {name: int(offset) for offset, _, _, name in rows}


@pytest.mark.parametrize(
    ("heading", "fmt", "names"),
    [
        ("### Readings", "<4sHHQddddII", ["seq", "t_s", "z_m", "p_left_pa", "p_right_pa", "status"]),
        ("### Command", "<4sHHQddII", ["seq", "valve_left_v", "valve_right_v", "status"]),
    ],
)
def test_document_tables_agree_with_the_structs(heading, fmt, names):
    offsets = _offsets_in_doc(heading)
    assert list(offsets) == names
    sizes = {"Q": 8, "d": 8, "I": 4}
    pos = 8
    for name, code in zip(names, fmt[5:], strict=False):
        assert offsets[name] == pos, name
        pos += sizes[code]


def test_round_trip():
    r = p.decode_readings(p.encode_readings(3, 0.006, 0.1, 4e5, 5e5, p.RIG_FINISHED))
    assert r == p.Readings(3, 0.006, 0.1, 4e5, 5e5, p.RIG_FINISHED)
    c = p.decode_command(p.encode_command(3, 5.0, 6.5, p.CMD_FINISHED))
    assert c == p.Command(3, 5.0, 6.5, p.CMD_FINISHED)


def _readings_variants() -> dict[str, bytes]:
    good = bytearray(p.encode_readings(3, 0.006, 0.1, 4e5, 5e5))
    out = {"short": bytes(good[:-1]), "long": bytes(good) + b"\0", "empty": b""}
    changes = (
        ("magic", 0, b"PAMY"),
        ("version", 4, struct.pack("<H", 2)),
        ("kind", 6, struct.pack("<H", 2)),
        ("seq0", 8, struct.pack("<Q", 0)),
        ("status", 48, struct.pack("<I", 4)),
        ("reserved", 52, struct.pack("<I", 1)),
    )
    for name, offset, value in changes:
        bad = bytearray(good)
        bad[offset : offset + len(value)] = value
        out[name] = bytes(bad)
    for field_offset in (16, 24, 32, 40):
        for value in (math.nan, math.inf, -math.inf):
            bad = bytearray(good)
            struct.pack_into("<d", bad, field_offset, value)
            out[f"nonfinite@{field_offset}={value}"] = bytes(bad)
    return out


@pytest.mark.parametrize(("name", "data"), list(_readings_variants().items()))
def test_malformed_readings_are_refused(name, data):
    assert p.decode_readings(data) is None


def _command_variants() -> dict[str, bytes]:
    good = bytearray(p.encode_command(3, 5.0, 6.0))
    out = {
        "short": bytes(good[:-1]),
        "long": bytes(good) + b"\0",
        "readings": p.encode_readings(3, 0, 0, 1, 1),
    }
    for name, offset, value in (("magic", 0, b"XMAP"), ("version", 4, struct.pack("<H", 0)),
                                ("kind", 6, struct.pack("<H", 1)), ("status", 32, struct.pack("<I", 8)),
                                ("reserved", 36, struct.pack("<I", 7))):  # fmt: skip
        bad = bytearray(good)
        bad[offset : offset + len(value)] = value
        out[name] = bytes(bad)
    for field_offset in (16, 24):
        for value in (math.nan, math.inf):
            bad = bytearray(good)
            struct.pack_into("<d", bad, field_offset, value)
            out[f"nonfinite@{field_offset}={value}"] = bytes(bad)
    return out


@pytest.mark.parametrize(("name", "data"), list(_command_variants().items()))
def test_malformed_commands_are_refused(name, data):
    assert p.decode_command(data) is None
