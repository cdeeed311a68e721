"""The emulator on a python-can channel, speaking this project's CAN mapping."""

from __future__ import annotations

from typing import Any

import can

from softhand_hw.can_mapping import (
    KIND_MASK,
    REQUEST_BASE,
    Reassembler,
    reply_id,
    request_id,
    segment,
)
from softhand_hw.emulator.faults import FaultSettings
from softhand_hw.emulator.firmware import BoardSettings, Reply
from softhand_hw.emulator.plant import Plant
from softhand_hw.emulator.runner import EmulatorRunner
from softhand_hw.protocol import BROADCAST_ID, Frame


class CanEmulator(EmulatorRunner):
    """Board emulator on ``channel`` of python-can ``interface`` (virtual, socketcan, ...).

    A ``virtual`` bus only joins buses of the same process: run this in a thread next to the
    client. Raw text replies (the ``?\\r\\n`` dump) have no CAN form and are not sent.
    """

    def __init__(
        self,
        channel: str,
        interface: str,
        settings: BoardSettings | None = None,
        plant: Plant | None = None,
        faults: FaultSettings | None = None,
        **bus_kwargs: Any,
    ) -> None:
        super().__init__(settings, plant, faults)
        self.channel = channel
        self.interface = interface
        filters = [{"can_id": REQUEST_BASE, "can_mask": KIND_MASK, "extended": False}]
        self.bus = can.Bus(channel=channel, interface=interface, can_filters=filters, **bus_kwargs)
        self.reassembler = Reassembler()
        self.send_errors = 0
        self._closed = False

    def _receive(self, timeout_s: float) -> list[Frame]:
        msg = self.bus.recv(timeout=timeout_s)
        frames: list[Frame] = []
        while msg is not None:
            mine = (request_id(self.firmware.device_id), request_id(BROADCAST_ID))
            if not msg.is_error_frame and not msg.is_extended_id and msg.arbitration_id in mine:
                frame = self.reassembler.feed(msg.arbitration_id, bytes(msg.data))
                if frame is not None:
                    frames.append(frame)
            msg = self.bus.recv(timeout=0.0)
        return frames

    def _transmit(self, reply: Reply) -> None:
        if reply.frame is None:
            return
        arb = reply_id(reply.frame.device_id)
        try:
            for payload in segment(reply.frame.command, reply.frame.data):
                self.bus.send(
                    can.Message(arbitration_id=arb, data=payload, is_extended_id=False),
                    timeout=0.05,
                )
        except can.CanError:
            self.send_errors += 1

    def _shutdown(self) -> None:
        if not self._closed:
            self._closed = True
            self.bus.shutdown()

    def stop(self, timeout_s: float = 2.0) -> None:
        super().stop(timeout_s)
        if not self.running:  # never started, or its loop has ended: release here
            self._shutdown()
