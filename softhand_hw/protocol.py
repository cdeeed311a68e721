"""The qbrobotics serial frame and the board's command and parameter codes.

Layout (qbAPI 6.x / research API 7.x, see docs/softhand_protocol.md)::

    0x3A 0x3A | ID | LEN | CMD | data ... | CHK

``LEN`` counts CMD, data and CHK (data bytes + 2); ``CHK`` is the XOR of CMD and every data
byte; values are big-endian. Replies to GET_INFO and GET_PARAM_LIST use the 7.x long form,
where the real length is ``LEN << 5`` and the data is zero-padded to fill it.

Everything here is a pure function of its arguments: no I/O, no state.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from enum import IntEnum
from functools import reduce

HEADER = b"::"
BROADCAST_ID = 0
MAX_LEN = 128
"""Firmware drops frames whose LEN is <= 1 or > 128."""
MAX_SHORT_DATA = MAX_LEN - 2
LONG_LENGTH_SHIFT = 5
INFO_QUERY = b"?\r\n"
"""The three ASCII bytes the firmware answers with its info text."""


class Command(IntEnum):
    """Command codes (the CMD byte)."""

    PING = 0
    SET_ZEROS = 1
    STORE_PARAMS = 3
    STORE_DEFAULT_PARAMS = 4
    RESTORE_PARAMS = 5
    GET_INFO = 6
    BOOTLOADER = 9
    INIT_MEM = 10
    CALIBRATE = 11
    GET_PARAM_LIST = 12
    HAND_CALIBRATE = 13
    ACTIVATE = 128
    GET_ACTIVATE = 129
    SET_INPUTS = 130
    GET_INPUTS = 131
    GET_MEASUREMENTS = 132
    GET_CURRENTS = 133
    GET_CURR_AND_MEAS = 134
    GET_VELOCITIES = 137
    GET_ACCEL = 139
    SET_WATCHDOG = 143
    SET_BAUDRATE = 144
    SET_INPUTS_ACK = 147
    GET_CYCLE_TIME = 150


ACK_OK = 1
ACK_ERROR = 0
ACTIVATE_ON = 0x03
ACTIVATE_OFF = 0x00


class Param(IntEnum):
    """Parameter codes; a parameter's position in GET_PARAM_LIST is its code + 1."""

    ID = 0
    CONTROL_MODE = 4
    POS_LIMIT = 8
    POS_RESOLUTION = 11
    CURRENT_LIMIT = 12


class ControlMode(IntEnum):
    """Values of PARAM_CONTROL_MODE."""

    POSITION = 0
    PWM = 1
    CURRENT = 2
    CURRENT_AND_POSITION = 3
    DEFLECTION = 4
    DEFLECTION_AND_CURRENT = 5


LONG_REPLY_COMMANDS = frozenset({Command.GET_INFO, Command.GET_PARAM_LIST})
"""Replies that use the 7.x long length form (real length = LEN << 5)."""


@dataclass(frozen=True, slots=True)
class Frame:
    """One frame: device ID, command code and its data bytes (without header and checksum)."""

    device_id: int
    command: int
    data: bytes = b""


def checksum(command: int, data: bytes) -> int:
    """XOR of the command byte and every data byte."""
    return reduce(int.__xor__, data, command)


def encode_frame(frame: Frame, *, long_length: bool = False) -> bytes:
    """Serialise a frame; ``long_length`` pads the data and writes LEN as length >> 5."""
    if not 0 <= frame.device_id <= 255:
        raise ValueError(f"device_id {frame.device_id} is outside 0..255")
    if not 0 <= frame.command <= 255:
        raise ValueError(f"command {frame.command} is outside 0..255")
    data = bytes(frame.data)
    if long_length:
        unit = 1 << LONG_LENGTH_SHIFT
        real = -(-(len(data) + 2) // unit) * unit
        if real >> LONG_LENGTH_SHIFT > 255:
            raise ValueError(f"{len(data)} data bytes do not fit a long-length frame")
        data += bytes(real - 2 - len(data))
        length_byte = real >> LONG_LENGTH_SHIFT
    else:
        if len(data) > MAX_SHORT_DATA:
            raise ValueError(f"{len(data)} data bytes exceed the {MAX_SHORT_DATA} a frame holds")
        length_byte = len(data) + 2
    return (
        HEADER
        + bytes((frame.device_id, length_byte, frame.command))
        + data
        + bytes((checksum(frame.command, data),))
    )


def decode_frame(raw: bytes, *, long_length: bool = False) -> Frame:
    """Parse exactly one complete frame; raises ``ValueError`` naming what is wrong."""
    if len(raw) < 6:
        raise ValueError(f"{len(raw)} bytes is shorter than the smallest frame (6)")
    if raw[:2] != HEADER:
        raise ValueError(f"header is {raw[:2].hex(' ')}, not 3a 3a")
    length = raw[3] << LONG_LENGTH_SHIFT if long_length else raw[3]
    if length < 2 or (not long_length and length > MAX_LEN):
        raise ValueError(f"LEN {raw[3]} is outside 2..{MAX_LEN}")
    if len(raw) != 4 + length:
        raise ValueError(f"LEN says {4 + length} bytes in all, got {len(raw)}")
    command, data, chk = raw[4], bytes(raw[5:-1]), raw[-1]
    if checksum(command, data) != chk:
        raise ValueError(f"checksum {chk:#04x} does not match {checksum(command, data):#04x}")
    return Frame(raw[2], command, data)


# --- payload helpers (big-endian) ----------------------------------------------------------


def pack_int16(values: Iterable[int]) -> bytes:
    """Big-endian int16 values; raises ``ValueError`` outside -32768..32767."""
    vals = list(values)
    for v in vals:
        if not -32768 <= v <= 32767:
            raise ValueError(f"value {v} does not fit an int16")
    return struct.pack(f">{len(vals)}h", *vals)


def unpack_int16(data: bytes) -> tuple[int, ...]:
    """Big-endian int16 values; raises ``ValueError`` on an odd byte count."""
    if len(data) % 2:
        raise ValueError(f"{len(data)} bytes is not a whole number of int16 values")
    return struct.unpack(f">{len(data) // 2}h", data)


def watchdog_byte(timeout_s: float) -> int:
    """The SET_WATCHDOG byte: timeout in centiseconds / 2, at most 500 cs; 0 disables."""
    if timeout_s < 0 or timeout_s > 5.0:
        raise ValueError(f"watchdog timeout {timeout_s} s is outside 0..5 s")
    return round(timeout_s * 100) // 2


def watchdog_timeout_s(byte: int) -> float:
    """Inverse of ``watchdog_byte``: seconds, 0 when disabled; clipped to 5 s like the firmware."""
    return min(byte * 2, 500) / 100.0


# --- request builders -----------------------------------------------------------------------


def request(device_id: int, command: int, data: bytes = b"") -> bytes:
    """Encode a host request (always the short length form)."""
    return encode_frame(Frame(device_id, command, data))


def set_inputs_data(first: int, second: int = 0) -> bytes:
    """Data of SET_INPUTS / SET_INPUTS_ACK: two int16 inputs (ticks or mA)."""
    return pack_int16((first, second))


def param_set_data(param: Param, value: bytes) -> bytes:
    """Data of GET_PARAM_LIST that sets ``param``: int16 list position (code + 1), then value."""
    return struct.pack(">H", int(param) + 1) + value


PARAM_LIST_READ = struct.pack(">H", 0)
"""Data of GET_PARAM_LIST that asks for the whole list."""


# --- reply schemas --------------------------------------------------------------------------

_EVEN_UP_TO_SHORT = frozenset(range(2, MAX_SHORT_DATA + 1, 2))


def reply_lengths() -> Mapping[int, frozenset[int]]:
    """Data lengths a host accepts per reply command; anything else is a wrong length.

    Checking lengths per command is what lets a decoder refuse a frame whose LEN byte was
    corrupted: XOR alone cannot tell a shortened frame from a genuine one.
    """
    long_any = frozenset(range(30, 255 << LONG_LENGTH_SHIFT, 32))
    return {
        ACK_OK: frozenset({0}),
        # PING reply (legacy: no data; 7.1+: 4-byte serial number) shares code 0 with ACK_ERROR.
        Command.PING: frozenset({0, 4}),
        Command.GET_INFO: long_any,
        Command.GET_PARAM_LIST: long_any,
        Command.GET_ACTIVATE: frozenset({1}),
        Command.GET_INPUTS: frozenset({4}),
        Command.GET_MEASUREMENTS: _EVEN_UP_TO_SHORT,
        Command.GET_CURRENTS: frozenset({4}),
        Command.GET_CURR_AND_MEAS: frozenset(range(6, MAX_SHORT_DATA + 1, 2)),
        Command.GET_VELOCITIES: _EVEN_UP_TO_SHORT,
        Command.GET_ACCEL: _EVEN_UP_TO_SHORT,
        Command.GET_CYCLE_TIME: frozenset({2, 4}),
    }


# --- parameter table ------------------------------------------------------------------------

PARAM_TYPES: Mapping[int, str] = {
    Param.ID: "B",
    Param.CONTROL_MODE: "B",
    Param.POS_LIMIT: "i",
    Param.POS_RESOLUTION: "B",
    Param.CURRENT_LIMIT: "h",
}
"""struct code of each parameter's values (big-endian on the wire)."""

_TYPE_CODES = {"B": 0, "b": 1, "H": 2, "h": 3, "I": 4, "i": 5, "f": 6}
_CODE_TYPES = {v: k for k, v in _TYPE_CODES.items()}


@dataclass(frozen=True, slots=True)
class ParamEntry:
    """One row of the parameter list: code, name and values."""

    param: int
    name: str
    values: tuple[int | float, ...]


def pack_param_values(param: int, values: Iterable[int | float]) -> bytes:
    """Big-endian values of ``param`` in its wire type."""
    vals = tuple(values)
    return struct.pack(f">{len(vals)}{PARAM_TYPES[param]}", *vals)


def encode_param_list(entries: Iterable[ParamEntry]) -> bytes:
    """Data of a GET_PARAM_LIST reply (this project's table layout, see the protocol doc).

    count u8, then per entry: code u8, type u8, n u8, n big-endian values, name length u8,
    ASCII name. The firmware's own table differs between firmware versions; the client only
    relies on this layout when it talks to this project's emulator or a board that matches it.
    """
    rows = list(entries)
    out = bytearray((len(rows),))
    for row in rows:
        kind = PARAM_TYPES.get(row.param, "i")
        name = row.name.encode("ascii")
        out += bytes((row.param, _TYPE_CODES[kind], len(row.values)))
        out += struct.pack(f">{len(row.values)}{kind}", *row.values)
        out += bytes((len(name),)) + name
    return bytes(out)


def decode_param_list(data: bytes) -> dict[int, ParamEntry]:
    """Inverse of ``encode_param_list`` (trailing zero padding ignored); ``ValueError`` if bad."""
    try:
        count, pos, rows = data[0], 1, {}
        for _ in range(count):
            code, kind, n = data[pos], _CODE_TYPES[data[pos + 1]], data[pos + 2]
            pos += 3
            size = struct.calcsize(f">{n}{kind}")
            if pos + size > len(data):
                raise IndexError
            values = struct.unpack(f">{n}{kind}", data[pos : pos + size])
            pos += size
            name_len = data[pos]
            name = data[pos + 1 : pos + 1 + name_len].decode("ascii")
            pos += 1 + name_len
            rows[code] = ParamEntry(code, name, values)
    except (IndexError, KeyError, UnicodeDecodeError, struct.error):
        raise ValueError(f"parameter list is malformed: {data[:48].hex(' ')}") from None
    return rows
