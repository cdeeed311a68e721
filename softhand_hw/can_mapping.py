"""This project's mapping of the board's frames onto CAN (there is no public one).

See docs/can_mapping.md. In short: 11-bit identifiers ``0x200 + ID`` (host to board) and
``0x300 + ID`` (board to host); the CAN payload carries CMD and data (CAN's CRC replaces the
XOR checksum) behind a one-byte ISO-TP-style header: single frame ``0x0L`` (L = 1..7 bytes
follow), first frame ``0x1H LL`` (12-bit total length), consecutive frames ``0x2S`` (sequence
1..15, then 0). No flow control: a receiver must keep up, python-can buses queue.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from softhand_hw.protocol import Frame

REQUEST_BASE = 0x200
REPLY_BASE = 0x300
ID_MASK = 0x0FF
KIND_MASK = 0x700
MAX_MESSAGE = 0xFFF
"""Largest CMD + data a segmented message can carry (12-bit length)."""

_SINGLE, _FIRST, _CONSECUTIVE = 0x0, 0x1, 0x2


def request_id(device_id: int) -> int:
    """Arbitration ID of a request to ``device_id`` (0 = broadcast)."""
    return REQUEST_BASE | (device_id & ID_MASK)


def reply_id(device_id: int) -> int:
    """Arbitration ID of a reply from ``device_id``."""
    return REPLY_BASE | (device_id & ID_MASK)


def segment(command: int, data: bytes) -> list[bytes]:
    """CAN payloads (each at most 8 bytes) carrying one command and its data."""
    body = bytes((command,)) + bytes(data)
    if len(body) <= 7:
        return [bytes((_SINGLE << 4 | len(body),)) + body]
    if len(body) > MAX_MESSAGE:
        raise ValueError(f"{len(body)} bytes exceed the {MAX_MESSAGE} a CAN message carries")
    out = [bytes((_FIRST << 4 | len(body) >> 8, len(body) & 0xFF)) + body[:6]]
    seq = 1
    for pos in range(6, len(body), 7):
        out.append(bytes((_CONSECUTIVE << 4 | seq,)) + body[pos : pos + 7])
        seq = (seq + 1) & 0xF
    return out


@dataclass(slots=True)
class ReassemblyCounters:
    """What the reassembler refused since it was made."""

    frames: int = 0
    bad_header: int = 0
    bad_sequence: int = 0
    truncated: int = 0
    error_frames: int = 0

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


class Reassembler:
    """Rebuilds frames from CAN payloads of one sender (one per arbitration ID)."""

    def __init__(self) -> None:
        self.counters = ReassemblyCounters()
        self._parts: dict[int, tuple[int, int, bytearray]] = {}  # can_id -> (total, next seq, body)

    def feed(self, can_id: int, payload: bytes) -> Frame | None:
        """One received CAN payload; returns a frame when one is complete."""
        if not payload:
            self.counters.bad_header += 1
            return None
        kind, low = payload[0] >> 4, payload[0] & 0xF
        device_id = can_id & ID_MASK
        if kind == _SINGLE:
            if can_id in self._parts:
                del self._parts[can_id]
                self.counters.truncated += 1
            if low < 1 or low > len(payload) - 1:
                self.counters.bad_header += 1
                return None
            self.counters.frames += 1
            return Frame(device_id, payload[1], bytes(payload[2 : 1 + low]))
        if kind == _FIRST:
            if can_id in self._parts:
                self.counters.truncated += 1
            if len(payload) < 8:
                self.counters.bad_header += 1
                self._parts.pop(can_id, None)
                return None
            total = low << 8 | payload[1]
            if total <= 7:
                self.counters.bad_header += 1
                self._parts.pop(can_id, None)
                return None
            self._parts[can_id] = (total, 1, bytearray(payload[2:8]))
            return None
        if kind == _CONSECUTIVE:
            state = self._parts.get(can_id)
            if state is None:
                self.counters.bad_sequence += 1
                return None
            total, seq, body = state
            if low != seq:
                del self._parts[can_id]
                self.counters.bad_sequence += 1
                return None
            body += payload[1 : 1 + min(7, total - len(body))]
            if len(body) >= total:
                del self._parts[can_id]
                self.counters.frames += 1
                return Frame(device_id, body[0], bytes(body[1:total]))
            self._parts[can_id] = (total, (seq + 1) & 0xF, body)
            return None
        self.counters.bad_header += 1
        return None

    def reset(self) -> None:
        """Forget partial messages."""
        self.counters.truncated += len(self._parts)
        self._parts.clear()
