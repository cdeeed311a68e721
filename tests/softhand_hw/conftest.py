"""Boards for the driver tests: the emulator on a real pty, a python-can virtual bus (in a
thread of this process: that bus joins only buses of one process) and SocketCAN vcan0 when the
machine has it."""

from __future__ import annotations

import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from softhand_hw.client import SoftHandClient
from softhand_hw.emulator.faults import FaultSettings
from softhand_hw.emulator.firmware import BoardSettings
from softhand_hw.emulator.runner import EmulatorRunner

LINKS = ["pty", "virtual", "vcan0"]
VCAN0 = Path("/sys/class/net/vcan0")


@dataclass
class Board:
    """An emulator and a way to open clients to it."""

    link: str
    emulator: EmulatorRunner
    connect: Callable[..., SoftHandClient]


def start_board(
    link: str, settings: BoardSettings | None = None, faults: FaultSettings | None = None
) -> Board:
    settings = settings or BoardSettings()
    if link == "pty":
        from softhand_hw.emulator.pty_runner import PtyEmulator

        emu = PtyEmulator(settings, faults=faults).start()

        def connect(**kw) -> SoftHandClient:
            kw.setdefault("timeout_s", 0.1)
            return SoftHandClient.serial(emu.device_path, kw.pop("device_id", 1), **kw)

        return Board(link, emu, connect)
    from softhand_hw.emulator.can_runner import CanEmulator

    if link == "vcan0":
        if not VCAN0.exists():
            pytest.skip(
                "SocketCAN vcan0 does not exist here (README 'SoftHand board' says how "
                "to create it)"
            )
        channel, interface = "vcan0", "socketcan"
    else:
        channel, interface = f"softhand-{uuid.uuid4().hex}", "virtual"
    emu = CanEmulator(channel, interface, settings, faults=faults).start()

    def connect_can(**kw) -> SoftHandClient:
        kw.setdefault("timeout_s", 0.1)
        return SoftHandClient.can(channel, interface, kw.pop("device_id", 1), **kw)

    return Board(link, emu, connect_can)


@pytest.fixture(params=LINKS)
def board(request) -> Iterator[Board]:
    b = start_board(request.param)
    yield b
    b.emulator.stop()


@pytest.fixture
def board_factory() -> Iterator[Callable[..., Board]]:
    """Start boards with chosen settings and faults; all are stopped after the test."""
    started: list[Board] = []

    def make(
        link: str, settings: BoardSettings | None = None, faults: FaultSettings | None = None
    ) -> Board:
        b = start_board(link, settings, faults)
        started.append(b)
        return b

    yield make
    for b in started:
        b.emulator.stop()
