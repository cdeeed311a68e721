"""A deliberately plain FRI remote for tests, written apart from ``arm_driver.client``.

It answers every measurement packet with struct-packed bytes at the published offsets:
mirrors the commanded position in monitor mode, and in command mode sends what ``command``
returns. Tests use it to send what the real client never would (jumps, wrong modes).
"""

from __future__ import annotations

import socket
import struct
import threading
from collections.abc import Callable

import numpy as np

# offsets from the published layout (see test_fri_wire.py)
MSR_KRL_INT = 8 + 64
MSR_STATE = 8 + 132 + 4
MSR_CMD_JNT = 8 + 132 + 40 + 36 + (7 + 12) * 4
MSR_CMD_OFF = MSR_CMD_JNT + 7 * 4
CMD_KRL_INT = 8 + 64
CMD_FLAGS = 8 + 132
CMD_JNT = CMD_FLAGS + 4

Command = Callable[[int, np.ndarray], np.ndarray]  # (cycle in CMD, reported rad) -> rad


class RawRemote:
    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.address = self.sock.getsockname()
        self.request = 0
        self.mode = 1
        self.flags = 0x1
        self.command: Command | None = None
        self.states: list[int] = []
        self.krl: list[tuple[int, int]] = []  # (KRL state, reason) per packet
        self.cmd_cycles = 0
        self._seq = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> RawRemote:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, source = self.sock.recvfrom(2048)
            except TimeoutError:
                continue
            except OSError:
                return
            if len(data) != 916:
                continue
            seq = struct.unpack_from("<H", data, 0)[0]
            state = struct.unpack_from("<H", data, MSR_STATE)[0]
            self.states.append(state)
            self.krl.append(struct.unpack_from("<2i", data, MSR_KRL_INT))
            reported = np.add(
                struct.unpack_from("<7f", data, MSR_CMD_JNT),
                struct.unpack_from("<7f", data, MSR_CMD_OFF),
                dtype=np.float64,
            )
            q = reported
            if state == 2 and self.command is not None:
                q = self.command(self.cmd_cycles, reported)
                self.cmd_cycles += 1
            out = bytearray(376)
            self._seq = (self._seq + 1) & 0xFFFF
            struct.pack_into("<4H", out, 0, self._seq, seq, 376, 0x1005)
            struct.pack_into("<2i", out, CMD_KRL_INT, self.request, self.mode)
            struct.pack_into("<I", out, CMD_FLAGS, self.flags)
            struct.pack_into("<7f", out, CMD_JNT, *q)
            self.sock.sendto(bytes(out), source)
