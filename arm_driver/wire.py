"""FRI 1.x datagrams for the LWR4+ as numpy structured dtypes, byte for byte.

The layout is the published one (FRI workshop paper, Stanford FRILibrary's
``FRICommunication.h``; see docs/fri.md): little-endian, 4-byte floats, every field in order,
no padding. A packet object owns one preallocated buffer; the socket reads into it and sends
from it, and its fields are numpy views onto that buffer, so packing and unpacking in the
control loop is a memory copy done by the kernel, with no per-field Python work.
"""

from __future__ import annotations

import struct

import numpy as np

from arm_driver.errors import WireFormatError

N_JOINTS = 7
MSR_DATAGRAM_ID = 0x2006
CMD_DATAGRAM_ID = 0x1005
SEQUENCE_MODULUS = 1 << 16

HEADER_DTYPE = np.dtype(
    [("sendSeqCount", "<u2"), ("reflSeqCount", "<u2"), ("packetSize", "<u2"), ("datagramId", "<u2")]
)
KRL_DTYPE = np.dtype(
    [("realData", "<f4", (16,)), ("intData", "<i4", (16,)), ("boolData", "<u2"), ("fill", "<u2")]
)
INTERFACE_STATE_DTYPE = np.dtype(
    [
        ("timestamp", "<u4"),
        ("state", "<u2"),
        ("quality", "<u2"),
        ("desiredMsrSampleTime", "<f4"),
        ("desiredCmdSampleTime", "<f4"),
        ("safetyLimits", "<f4"),
        ("answerRate", "<f4"),
        ("latency", "<f4"),
        ("jitter", "<f4"),
        ("missRate", "<f4"),
        ("missCounter", "<u4"),
    ]
)
ROBOT_STATE_DTYPE = np.dtype(
    [
        ("power", "<u2"),
        ("control", "<u2"),
        ("error", "<u2"),
        ("warning", "<u2"),
        ("temperature", "<f4", (N_JOINTS,)),
    ]
)
ROBOT_DATA_DTYPE = np.dtype(
    [
        ("msrJntPos", "<f4", (N_JOINTS,)),
        ("msrCartPos", "<f4", (12,)),
        ("cmdJntPos", "<f4", (N_JOINTS,)),
        ("cmdJntPosFriOffset", "<f4", (N_JOINTS,)),
        ("cmdCartPos", "<f4", (12,)),
        ("cmdCartPosFriOffset", "<f4", (12,)),
        ("msrJntTrq", "<f4", (N_JOINTS,)),
        ("estExtJntTrq", "<f4", (N_JOINTS,)),
        ("estExtTcpFT", "<f4", (6,)),
        ("jacobian", "<f4", (6 * N_JOINTS,)),
        ("massMatrix", "<f4", (N_JOINTS * N_JOINTS,)),
        ("gravity", "<f4", (N_JOINTS,)),
    ]
)
MSR_DTYPE = np.dtype(
    [
        ("head", HEADER_DTYPE),
        ("krl", KRL_DTYPE),
        ("intf", INTERFACE_STATE_DTYPE),
        ("robot", ROBOT_STATE_DTYPE),
        ("data", ROBOT_DATA_DTYPE),
    ]
)
CMD_BODY_DTYPE = np.dtype(
    [
        ("cmdFlags", "<u4"),
        ("jntPos", "<f4", (N_JOINTS,)),
        ("cartPos", "<f4", (12,)),
        ("addJntTrq", "<f4", (N_JOINTS,)),
        ("addTcpFT", "<f4", (6,)),
        ("jntStiffness", "<f4", (N_JOINTS,)),
        ("jntDamping", "<f4", (N_JOINTS,)),
        ("cartStiffness", "<f4", (6,)),
        ("cartDamping", "<f4", (6,)),
    ]
)
CMD_DTYPE = np.dtype([("head", HEADER_DTYPE), ("krl", KRL_DTYPE), ("cmd", CMD_BODY_DTYPE)])

MSR_SIZE = MSR_DTYPE.itemsize
CMD_SIZE = CMD_DTYPE.itemsize
assert MSR_SIZE == 916 and CMD_SIZE == 376, "FRI layout changed: sizes must be 916 and 376"

_HEADER = struct.Struct("<4H")


def next_sequence(count: int) -> int:
    """The 16-bit sequence counter after ``count`` (wraps 65535 -> 0)."""
    return (count + 1) & 0xFFFF


def sequence_delta(new: int, old: int) -> int:
    """Packets from ``old`` to ``new`` on the 16-bit counter, in -32768..32767 (wrap-safe)."""
    d = (new - old) & 0xFFFF
    return d - SEQUENCE_MODULUS if d >= 0x8000 else d


class _Packet:
    """One datagram's preallocated buffer with named numpy views onto its fields."""

    dtype: np.dtype
    datagram_id: int

    def __init__(self) -> None:
        self.array = np.zeros(1, dtype=self.dtype)
        self.record = self.array[0]
        self.buffer = memoryview(self.array).cast("B")
        self.size = self.dtype.itemsize
        self.krl_real = self.array["krl"]["realData"][0]
        self.krl_int = self.array["krl"]["intData"][0]
        self.krl_bool = self.array["krl"]["boolData"]  # shape (1,) view

    # header access through struct: four ints in one call, cheaper than four numpy scalars
    def read_header(self) -> tuple[int, int, int, int]:
        """(sendSeqCount, reflSeqCount, packetSize, datagramId) as Python ints."""
        return _HEADER.unpack_from(self.buffer, 0)

    def write_header(self, send_seq: int, refl_seq: int) -> None:
        """Fill the header: counters given, size and datagram ID of this packet kind."""
        _HEADER.pack_into(self.buffer, 0, send_seq, refl_seq, self.size, self.datagram_id)

    def header_error(self, nbytes: int) -> str | None:
        """Why the first ``nbytes`` received are not this kind of packet, or None if they are."""
        if nbytes != self.size:
            return f"{nbytes} bytes, expected {self.size}"
        _, _, size, datagram_id = self.read_header()
        if datagram_id != self.datagram_id:
            return f"datagram ID 0x{datagram_id:04x}, expected 0x{self.datagram_id:04x}"
        if size != self.size:
            return f"packetSize field {size}, expected {self.size}"
        return None

    def load(self, data: bytes | bytearray | memoryview) -> None:
        """Copy ``data`` into the buffer, refusing anything that is not this packet kind."""
        n = len(data)
        if n != self.size:
            raise WireFormatError(f"{n} bytes, expected {self.size}", size=n)
        self.buffer[:] = data
        reason = self.header_error(n)
        if reason is not None:
            raise WireFormatError(reason, size=n)

    def to_bytes(self) -> bytes:
        """A copy of the datagram's bytes (for tests and tools, not the loop)."""
        return self.buffer.tobytes()


class MeasurementPacket(_Packet):
    """Robot to remote, datagram 0x2006, 916 bytes."""

    dtype = MSR_DTYPE
    datagram_id = MSR_DATAGRAM_ID

    def __init__(self) -> None:
        super().__init__()
        a = self.array
        self.intf = a["intf"]  # shape (1,) structured view
        data = a["data"]
        self.msr_jnt_pos = data["msrJntPos"][0]
        self.msr_cart_pos = data["msrCartPos"][0]
        self.cmd_jnt_pos = data["cmdJntPos"][0]
        self.cmd_jnt_pos_offset = data["cmdJntPosFriOffset"][0]
        self.cmd_cart_pos = data["cmdCartPos"][0]
        self.cmd_cart_pos_offset = data["cmdCartPosFriOffset"][0]
        self.msr_jnt_trq = data["msrJntTrq"][0]
        self.est_ext_jnt_trq = data["estExtJntTrq"][0]
        self.est_ext_tcp_ft = data["estExtTcpFT"][0]
        self.jacobian = data["jacobian"][0]
        self.mass_matrix = data["massMatrix"][0]
        self.gravity = data["gravity"][0]
        self.temperature = a["robot"]["temperature"][0]
        self.robot = a["robot"]  # shape (1,) structured view


class CommandPacket(_Packet):
    """Remote to robot, datagram 0x1005, 376 bytes."""

    dtype = CMD_DTYPE
    datagram_id = CMD_DATAGRAM_ID

    def __init__(self) -> None:
        super().__init__()
        body = self.array["cmd"]
        self.cmd_flags = body["cmdFlags"]  # shape (1,) view
        self.jnt_pos = body["jntPos"][0]
        self.cart_pos = body["cartPos"][0]
        self.add_jnt_trq = body["addJntTrq"][0]
        self.add_tcp_ft = body["addTcpFT"][0]
        self.jnt_stiffness = body["jntStiffness"][0]
        self.jnt_damping = body["jntDamping"][0]
        self.cart_stiffness = body["cartStiffness"][0]
        self.cart_damping = body["cartDamping"][0]


def field_offsets(dtype: np.dtype, prefix: str = "") -> dict[str, tuple[int, int]]:
    """Flattened ``{"intf.quality": (offset_bytes, size_bytes)}`` of a (nested) dtype."""
    out: dict[str, tuple[int, int]] = {}
    assert dtype.names is not None
    for name in dtype.names:
        sub, offset = dtype.fields[name][:2]
        if sub.names is not None:
            for key, (o, s) in field_offsets(sub).items():
                out[f"{prefix}{name}.{key}"] = (offset + o, s)
        else:
            out[f"{prefix}{name}"] = (offset, sub.itemsize)
    return out
