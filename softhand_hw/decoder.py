"""Finding frames in a noisy byte stream.

Garbage, truncated frames, bad checksums, wrong lengths and frames for other devices are
skipped and counted, never delivered. After any rejection the decoder moves on by one byte, so
a genuine frame that started inside the rejected bytes is still found. When the frame at the
head of the buffer is incomplete, a complete valid frame further on wins (the head was a
truncated frame or noise that happened to contain the header), so a valid frame is never held
back behind junk.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Collection, Mapping
from dataclasses import asdict, dataclass

from softhand_hw.protocol import (
    HEADER,
    INFO_QUERY,
    LONG_LENGTH_SHIFT,
    MAX_LEN,
    Frame,
    checksum,
)

INFO_QUERY_FRAME = Frame(-1, -1, INFO_QUERY)
"""Delivered (when enabled) for the ASCII ``?\\r\\n`` query the firmware answers."""

_RECENT_BYTES = 64


@dataclass(slots=True)
class DecoderCounters:
    """What the decoder has seen since it was made (or last reset)."""

    frames: int = 0
    garbage_bytes: int = 0
    bad_checksum: int = 0
    bad_length: int = 0
    wrong_id: int = 0
    truncated: int = 0

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


class FrameDecoder:
    """Streaming decoder: ``feed`` bytes, get back the complete valid frames in them."""

    def __init__(
        self,
        *,
        device_id: int | None = None,
        lengths: Mapping[int, Collection[int]] | None = None,
        long_length_commands: Collection[int] = (),
        max_len: int = MAX_LEN,
        info_query: bool = False,
    ) -> None:
        """``device_id`` keeps only that device's frames; ``lengths`` maps a command to its
        accepted data lengths (commands missing from it are refused); ``info_query`` also
        delivers ``INFO_QUERY_FRAME`` for ``?\\r\\n``."""
        self.device_id = device_id
        self.lengths = lengths
        self.long_length_commands = frozenset(long_length_commands)
        self.max_len = max_len
        self.info_query = info_query
        self.counters = DecoderCounters()
        self._buf = bytearray()
        self._recent: deque[bytes] = deque()
        self._recent_len = 0

    # -- public -----------------------------------------------------------------------------

    def feed(self, data: bytes) -> list[Frame]:
        """Add received bytes; return the frames completed by them, in stream order."""
        if data:
            self._remember(data)
            self._buf += data
        out: list[Frame] = []
        while self._buf:
            frame = self._next()
            if frame is None:
                break
            out.append(frame)
        return out

    def reset(self) -> None:
        """Forget buffered bytes (counters are kept)."""
        if self._buf:
            self.counters.garbage_bytes += len(self._buf)
            self._buf.clear()

    @property
    def buffered(self) -> bytes:
        """Bytes waiting to complete a frame."""
        return bytes(self._buf)

    def recent_bytes(self) -> bytes:
        """The last bytes fed (up to 64), for error diagnostics."""
        return b"".join(self._recent)[-_RECENT_BYTES:]

    # -- internals --------------------------------------------------------------------------

    def _remember(self, data: bytes) -> None:
        self._recent.append(bytes(data[-_RECENT_BYTES:]))
        self._recent_len += len(self._recent[-1])
        while self._recent_len - len(self._recent[0]) >= _RECENT_BYTES:
            self._recent_len -= len(self._recent.popleft())

    def _drop(self, n: int) -> None:
        del self._buf[:n]

    def _next(self) -> Frame | None:
        """Deliver one frame from the buffer head, dropping junk; None when more bytes needed."""
        buf = self._buf
        while True:
            start = buf.find(HEADER)
            if self.info_query:
                q = buf.find(INFO_QUERY)
                if q != -1 and (start == -1 or q < start):
                    self.counters.garbage_bytes += q
                    self._drop(q + len(INFO_QUERY))
                    return INFO_QUERY_FRAME
            if start == -1:
                # Keep a trailing ':' (and '?', '?\r' for the info query): they may start something.
                keep = 1 if buf.endswith(b":") else 0
                if self.info_query and (buf.endswith(b"?") or buf.endswith(b"?\r")):
                    keep = 1 if buf.endswith(b"?") else 2
                self.counters.garbage_bytes += len(buf) - keep
                self._drop(len(buf) - keep)
                return None
            if start:
                self.counters.garbage_bytes += start
                self._drop(start)
            verdict = self._check_head()
            if isinstance(verdict, Frame):
                self.counters.frames += 1
                self._drop(self._frame_size(0, verdict.command))
                return verdict
            if verdict == "incomplete":
                found = self._look_ahead()
                if found is None:
                    return None
                skip, frame, total = found
                self.counters.truncated += 1
                self.counters.garbage_bytes += skip
                self._drop(skip + total)
                self.counters.frames += 1
                return frame
            # rejected: move on by one byte and search again
            self.counters.garbage_bytes += 1
            self._drop(1)

    def _check_head(self, offset: int = 0) -> Frame | str:
        """Judge the candidate frame at ``offset`` (which starts with the header)."""
        buf = self._buf
        avail = len(buf) - offset
        if avail < 5:
            return "incomplete"
        length = buf[offset + 3]
        command = buf[offset + 4]
        if command in self.long_length_commands:
            length <<= LONG_LENGTH_SHIFT
            if length < 2:
                return self._reject("bad_length", offset)
        elif length <= 1 or length > self.max_len:
            return self._reject("bad_length", offset)
        total = 4 + length
        if avail < total:
            return "incomplete"
        data = bytes(buf[offset + 5 : offset + total - 1])
        if checksum(command, data) != buf[offset + total - 1]:
            return self._reject("bad_checksum", offset)
        if self.lengths is not None:
            allowed = self.lengths.get(command)
            if allowed is None or len(data) not in allowed:
                return self._reject("bad_length", offset)
        device_id = buf[offset + 2]
        if self.device_id is not None and device_id != self.device_id:
            return self._reject("wrong_id", offset)
        return Frame(device_id, command, data)

    def _frame_size(self, offset: int, command: int) -> int:
        length = self._buf[offset + 3]
        if command in self.long_length_commands:
            length <<= LONG_LENGTH_SHIFT
        return 4 + length

    def _reject(self, counter: str, offset: int) -> str:
        if offset == 0:
            setattr(self.counters, counter, getattr(self.counters, counter) + 1)
        return "rejected"

    def _look_ahead(self) -> tuple[int, Frame, int] | None:
        """A complete valid frame after the incomplete head: (offset, frame, its length)."""
        buf = self._buf
        pos = buf.find(HEADER, 1)
        while pos != -1:
            verdict = self._check_head(pos)
            if isinstance(verdict, Frame):
                return pos, verdict, self._frame_size(pos, verdict.command)
            pos = buf.find(HEADER, pos + 1)
        return None
