"""CAN transport (python-can, any interface): the board's frames mapped per can_mapping.

Traffic can be written to a candump-style log (``log_path``, python-can's own
``CanutilsLogWriter``) so a session can be replayed or read with can-utils.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import can

from softhand_hw.backend import HandBackend
from softhand_hw.can_mapping import (
    KIND_MASK,
    REPLY_BASE,
    Reassembler,
    reply_id,
    request_id,
    segment,
)
from softhand_hw.errors import HandDisconnectedError, HandRuntimeError
from softhand_hw.protocol import Frame


class CanBackend(HandBackend):
    """A python-can bus speaking the board's frames."""

    name = "can"

    def __init__(
        self,
        channel: str,
        interface: str,
        device_id: int | None = None,
        bitrate: int | None = None,
        log_path: str | Path | None = None,
        bus: can.BusABC | None = None,
        **bus_kwargs: Any,
    ) -> None:
        """``device_id`` keeps only that board's replies (None: replies of any board);
        ``bus`` reuses an open bus (the backend then does not shut it down)."""
        self.channel = channel
        self.interface = interface
        self.device_id = device_id
        if device_id is None:
            filters = [{"can_id": REPLY_BASE, "can_mask": KIND_MASK, "extended": False}]
        else:
            filters = [{"can_id": reply_id(device_id), "can_mask": 0x7FF, "extended": False}]
        self._owns_bus = bus is None
        if bus is None:
            kwargs = dict(bus_kwargs)
            if bitrate is not None:
                kwargs["bitrate"] = bitrate
            try:
                bus = can.Bus(channel=channel, interface=interface, can_filters=filters, **kwargs)
            except (can.CanError, OSError, ValueError, ImportError) as exc:
                raise HandRuntimeError(
                    f"cannot open CAN channel {channel!r} on interface {interface!r}: {exc}"
                ) from None
        else:
            bus.set_filters(filters)
        self.bus = bus
        self.reassembler = Reassembler()
        self._log = can.CanutilsLogWriter(log_path, channel=channel) if log_path else None
        self._closed = False

    @property
    def where(self) -> str:
        return f"CAN {self.interface}:{self.channel}"

    def send_frame(self, frame: Frame) -> None:
        if self._closed:
            raise HandDisconnectedError(self.where, reason="bus is closed")
        arb = request_id(frame.device_id)
        try:
            for payload in segment(frame.command, frame.data):
                msg = can.Message(arbitration_id=arb, data=payload, is_extended_id=False)
                self.bus.send(msg, timeout=0.1)
                if self._log is not None:
                    msg.timestamp = time.time()
                    msg.is_rx = False
                    self._log.on_message_received(msg)
        except (can.CanError, OSError) as exc:
            raise HandDisconnectedError(self.where, reason=str(exc)) from None

    def receive_frame(self, timeout_s: float) -> Frame | None:
        if self._closed:
            raise HandDisconnectedError(self.where, reason="bus is closed")
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            try:
                msg = self.bus.recv(timeout=max(remaining, 0.0))
            except (can.CanError, OSError, ValueError) as exc:
                raise HandDisconnectedError(self.where, reason=str(exc)) from None
            if msg is None:
                return None
            if self._log is not None:
                self._log.on_message_received(msg)
            if msg.is_error_frame:
                self.reassembler.counters.error_frames += 1
            elif not msg.is_extended_id and (msg.arbitration_id & KIND_MASK) == REPLY_BASE:
                frame = self.reassembler.feed(msg.arbitration_id, bytes(msg.data))
                if frame is not None and (
                    self.device_id is None or frame.device_id == self.device_id
                ):
                    return frame
            if time.monotonic() >= deadline:
                return None

    def discard_input(self) -> None:
        self.reassembler.reset()
        try:
            while self.bus.recv(timeout=0.0) is not None:
                pass
        except (can.CanError, OSError, ValueError) as exc:
            raise HandDisconnectedError(self.where, reason=str(exc)) from None

    def diagnostics(self) -> tuple[bytes, dict[str, int]]:
        return b"", self.reassembler.counters.as_dict()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._log is not None:
            self._log.stop()
        if self._owns_bus:
            self.bus.shutdown()
