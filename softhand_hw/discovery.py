"""Finding a board: candidate serial ports, and the port on which a device answers."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

from softhand_hw.errors import HandRuntimeError

FTDI_VENDOR_ID = 0x0403
QB_MANUFACTURER = "QB Robotics"


@dataclass(frozen=True)
class PortCandidate:
    """A serial port that looks like a SoftHand board's USB adapter."""

    device: str
    description: str
    manufacturer: str | None
    vid: int | None
    pid: int | None
    serial_number: str | None

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def is_candidate(vid: int | None, manufacturer: str | None) -> bool:
    """FTDI adapters (vendor 0x0403) and adapters reporting manufacturer 'QB Robotics'."""
    return vid == FTDI_VENDOR_ID or (
        manufacturer is not None and manufacturer.strip().lower() == QB_MANUFACTURER.lower()
    )


def candidate_ports(ports: Iterable[Any] | None = None) -> list[PortCandidate]:
    """The serial ports that may be a board (``ports``: pyserial ListPortInfo, default all)."""
    if ports is None:
        from serial.tools import list_ports

        ports = list_ports.comports()
    out = []
    for p in ports:
        if is_candidate(p.vid, p.manufacturer):
            out.append(
                PortCandidate(
                    p.device, p.description, p.manufacturer, p.vid, p.pid, p.serial_number
                )
            )
    return sorted(out, key=lambda c: c.device)


def find_board(
    device_id: int = 1,
    ports: Sequence[str] | None = None,
    *,
    timeout_s: float = 0.05,
    attempts: int = 2,
) -> str:
    """The first port on which ``device_id`` answers a ping; ``DeviceNotFoundError`` if none."""
    from softhand_hw.client import SoftHandClient
    from softhand_hw.errors import DeviceNotFoundError

    tried = list(ports) if ports is not None else [c.device for c in candidate_ports()]
    for port in tried:
        try:
            with SoftHandClient.serial(
                port, device_id, timeout_s=timeout_s, attempts=attempts
            ) as client:
                client.ping()
                return port
        except HandRuntimeError:
            continue
    raise DeviceNotFoundError(tried, device_id)
