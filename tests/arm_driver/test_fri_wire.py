"""Wire format against the published FRI 1.x layout, written out here field by field."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from arm_driver import wire
from arm_driver.errors import WireFormatError

# (name, bytes) in order, from the published layout (docs/fri.md), independent of wire.py
HEADER = [("sendSeqCount", 2), ("reflSeqCount", 2), ("packetSize", 2), ("datagramId", 2)]
KRL = [("realData", 16 * 4), ("intData", 16 * 4), ("boolData", 2), ("fill", 2)]
INTF = [
    ("timestamp", 4), ("state", 2), ("quality", 2), ("desiredMsrSampleTime", 4),
    ("desiredCmdSampleTime", 4), ("safetyLimits", 4), ("answerRate", 4), ("latency", 4),
    ("jitter", 4), ("missRate", 4), ("missCounter", 4),
]  # fmt: skip
ROBOT = [("power", 2), ("control", 2), ("error", 2), ("warning", 2), ("temperature", 7 * 4)]
DATA = [
    ("msrJntPos", 7 * 4), ("msrCartPos", 12 * 4), ("cmdJntPos", 7 * 4),
    ("cmdJntPosFriOffset", 7 * 4), ("cmdCartPos", 12 * 4), ("cmdCartPosFriOffset", 12 * 4),
    ("msrJntTrq", 7 * 4), ("estExtJntTrq", 7 * 4), ("estExtTcpFT", 6 * 4),
    ("jacobian", 42 * 4), ("massMatrix", 49 * 4), ("gravity", 7 * 4),
]  # fmt: skip
CMD = [
    ("cmdFlags", 4), ("jntPos", 7 * 4), ("cartPos", 12 * 4), ("addJntTrq", 7 * 4),
    ("addTcpFT", 6 * 4), ("jntStiffness", 7 * 4), ("jntDamping", 7 * 4),
    ("cartStiffness", 6 * 4), ("cartDamping", 6 * 4),
]  # fmt: skip


def expected_offsets(blocks: list[tuple[str, list[tuple[str, int]]]]) -> dict:
    out, offset = {}, 0
    for block, fields in blocks:
        for name, size in fields:
            out[f"{block}.{name}"] = (offset, size)
            offset += size
    return out


MSR_BLOCKS = [("head", HEADER), ("krl", KRL), ("intf", INTF), ("robot", ROBOT), ("data", DATA)]
CMD_BLOCKS = [("head", HEADER), ("krl", KRL), ("cmd", CMD)]


def test_block_sizes_match_the_published_numbers() -> None:
    assert sum(s for _, s in HEADER) == 8
    assert sum(s for _, s in KRL) == 132
    assert sum(s for _, s in INTF) == 40
    assert sum(s for _, s in ROBOT) == 36
    assert sum(s for _, s in DATA) == 700
    assert 8 + 132 + 40 + 36 + 700 == wire.MSR_SIZE == 916
    assert 8 + 132 + sum(s for _, s in CMD) == wire.CMD_SIZE == 376


@pytest.mark.parametrize(
    ("dtype", "blocks"), [(wire.MSR_DTYPE, MSR_BLOCKS), (wire.CMD_DTYPE, CMD_BLOCKS)]
)
def test_every_field_at_its_published_offset(dtype: np.dtype, blocks: list) -> None:
    assert wire.field_offsets(dtype) == expected_offsets(blocks)


def test_measurement_packet_decodes_hand_packed_bytes() -> None:
    """Bytes built with struct from the layout read back through the numpy views."""
    off = expected_offsets(MSR_BLOCKS)
    raw = bytearray(916)
    struct.pack_into("<4H", raw, 0, 65535, 17, 916, 0x2006)
    struct.pack_into("<i", raw, off["krl.intData"][0] + 4, -3)  # intData[1]
    struct.pack_into("<HH", raw, off["intf.state"][0], 2, 3)
    struct.pack_into("<f", raw, off["intf.desiredCmdSampleTime"][0], 0.002)
    struct.pack_into("<I", raw, off["intf.missCounter"][0], 123456)
    struct.pack_into("<7f", raw, off["data.msrJntPos"][0], *[0.1 * i for i in range(7)])
    struct.pack_into("<7f", raw, off["data.cmdJntPosFriOffset"][0], *[-0.5] * 7)
    struct.pack_into("<7f", raw, off["data.gravity"][0], *range(7))
    m = wire.MeasurementPacket()
    m.load(bytes(raw))
    assert m.read_header() == (65535, 17, 916, 0x2006)
    assert m.krl_int[1] == -3
    assert m.intf[0]["state"] == 2 and m.intf[0]["quality"] == 3
    assert m.intf[0]["missCounter"] == 123456
    assert m.intf[0]["desiredCmdSampleTime"] == np.float32(0.002)
    np.testing.assert_array_equal(m.msr_jnt_pos, np.float32([0.1 * i for i in range(7)]))
    np.testing.assert_array_equal(m.cmd_jnt_pos_offset, np.full(7, -0.5, np.float32))
    np.testing.assert_array_equal(m.gravity, np.arange(7, dtype=np.float32))


def test_command_packet_encodes_to_hand_packed_bytes() -> None:
    off = expected_offsets(CMD_BLOCKS)
    c = wire.CommandPacket()
    c.write_header(1, 65535)
    c.krl_int[0] = 1
    c.cmd_flags[0] = 0x1
    c.jnt_pos[:] = [0.25, -1.5, 0, 1, 2, -2, 0.125]
    c.jnt_damping[:] = 0.7
    raw = c.to_bytes()
    assert len(raw) == 376
    assert struct.unpack_from("<4H", raw, 0) == (1, 65535, 376, 0x1005)
    assert struct.unpack_from("<i", raw, off["krl.intData"][0])[0] == 1
    assert struct.unpack_from("<I", raw, off["cmd.cmdFlags"][0])[0] == 1
    assert struct.unpack_from("<7f", raw, off["cmd.jntPos"][0]) == (0.25, -1.5, 0, 1, 2, -2, 0.125)
    assert struct.unpack_from("<7f", raw, off["cmd.jntDamping"][0]) == pytest.approx([0.7] * 7)
    assert raw[off["cmd.cartDamping"][0] :] == bytes(24)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda b: b[:-1], "915 bytes"),
        (lambda b: b[:6] + struct.pack("<H", 0x1005) + b[8:], "datagram ID 0x1005"),
        (lambda b: b[:4] + struct.pack("<H", 900) + b[6:], "packetSize field 900"),
    ],
)
def test_wrong_packets_are_refused(mutate, message: str) -> None:
    good = wire.MeasurementPacket()
    good.write_header(1, 0)
    with pytest.raises(WireFormatError, match=message):
        wire.MeasurementPacket().load(mutate(good.to_bytes()))


def test_sequence_counters_wrap_at_16_bits() -> None:
    assert wire.next_sequence(65535) == 0
    assert wire.next_sequence(41) == 42
    assert wire.sequence_delta(0, 65535) == 1
    assert wire.sequence_delta(3, 65534) == 5
    assert wire.sequence_delta(65535, 0) == -1
    assert wire.sequence_delta(7, 7) == 0
