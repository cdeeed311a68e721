"""Serial transport (pyserial): qbrobotics framing over a USB-serial adapter or a pty.

pyserial opens and configures the port (2,000,000 baud, 8N1, no flow control); on POSIX the
hot path then waits with ``select`` on the port's descriptor and reads with ``os.read``, which
avoids re-configuring the port for every timeout and lets a vanished port (EIO, or readable
with no data) surface at once as ``HandDisconnectedError`` instead of a silent timeout.
"""

from __future__ import annotations

import contextlib
import os
import select
import time

import serial

from softhand_hw.backend import HandBackend
from softhand_hw.decoder import FrameDecoder
from softhand_hw.errors import HandDisconnectedError, HandRuntimeError
from softhand_hw.protocol import LONG_REPLY_COMMANDS, Frame, encode_frame, reply_lengths

DEFAULT_BAUDRATE = 2_000_000


class SerialBackend(HandBackend):
    """A serial port speaking the board's frames."""

    name = "serial"

    def __init__(
        self, port: str, baudrate: int = DEFAULT_BAUDRATE, device_id: int | None = None
    ) -> None:
        """``device_id`` keeps only replies from that board (None: any board on the port)."""
        self.port = port
        try:
            self._serial = serial.Serial(
                port,
                baudrate=baudrate,
                bytesize=serial.EIGHTBITS,
                parity=serial.PARITY_NONE,
                stopbits=serial.STOPBITS_ONE,
                timeout=0,
                write_timeout=1.0,
                exclusive=True,
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            raise HandRuntimeError(f"cannot open serial port {port}: {exc}") from None
        self._fd: int | None
        try:
            self._fd = self._serial.fileno()
        except (AttributeError, NotImplementedError, serial.SerialException):
            self._fd = None
        self.decoder = FrameDecoder(
            device_id=device_id,
            lengths=reply_lengths(),
            long_length_commands=LONG_REPLY_COMMANDS,
        )
        self._ready: list[Frame] = []
        self._closed = False

    @property
    def where(self) -> str:
        return self.port

    def send_frame(self, frame: Frame) -> None:
        self._write(encode_frame(frame))

    def _write(self, data: bytes) -> None:
        if self._closed:
            raise HandDisconnectedError(self.port, reason="port is closed")
        try:
            if self._fd is not None:
                view = memoryview(data)
                while view:
                    n = os.write(self._fd, view)
                    view = view[n:]
            else:
                self._serial.write(data)
        except (OSError, serial.SerialException) as exc:
            raise HandDisconnectedError(self.port, reason=str(exc)) from None

    def _read_some(self, timeout_s: float) -> bytes:
        """Bytes available within ``timeout_s`` (b'' if none); raises when the port is gone."""
        if self._closed:
            raise HandDisconnectedError(self.port, reason="port is closed")
        try:
            if self._fd is not None:
                readable, _, _ = select.select([self._fd], [], [], max(timeout_s, 0.0))
                if not readable:
                    return b""
                chunk = os.read(self._fd, 4096)
                if not chunk:
                    raise HandDisconnectedError(self.port, reason="port readable but no data")
                return chunk
            self._serial.timeout = max(timeout_s, 0.0)
            first = self._serial.read(1)
            return first + self._serial.read(self._serial.in_waiting) if first else b""
        except (OSError, serial.SerialException) as exc:
            raise HandDisconnectedError(self.port, reason=str(exc)) from None

    def receive_frame(self, timeout_s: float) -> Frame | None:
        if self._ready:
            return self._ready.pop(0)
        deadline = time.monotonic() + timeout_s
        while True:
            chunk = self._read_some(deadline - time.monotonic())
            if chunk:
                self._ready.extend(self.decoder.feed(chunk))
                if self._ready:
                    return self._ready.pop(0)
            if time.monotonic() >= deadline:
                return None

    def discard_input(self) -> None:
        self._ready.clear()
        self.decoder.reset()
        while self._fd is not None and not self._closed:
            chunk = self._read_some(0.0)
            if not chunk:
                break
        if self._fd is None and not self._closed:
            self._serial.reset_input_buffer()

    def diagnostics(self) -> tuple[bytes, dict[str, int]]:
        return self.decoder.recent_bytes(), self.decoder.counters.as_dict()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            with contextlib.suppress(OSError, serial.SerialException):
                self._serial.close()
