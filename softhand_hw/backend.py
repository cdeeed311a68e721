"""The board's transport as the client sees it: send a frame, receive a frame, close.

Modelled on python-can's ``BusABC`` and interface registry: a small abstract core, one module
per backend, chosen by name and imported only when asked for.
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from typing import Any

from softhand_hw.errors import HandInputError
from softhand_hw.protocol import Frame


class HandBackend(ABC):
    """One link to one or more boards. Implementations need not be thread-safe: the client
    serialises every transaction."""

    name: str = "backend"

    @property
    @abstractmethod
    def where(self) -> str:
        """Human-readable endpoint (port path, CAN channel) for messages."""

    @abstractmethod
    def send_frame(self, frame: Frame) -> None:
        """Transmit one request; raises ``HandDisconnectedError`` if the link is gone."""

    @abstractmethod
    def receive_frame(self, timeout_s: float) -> Frame | None:
        """Next valid frame addressed to the host, or None after ``timeout_s``.

        Never blocks longer than the timeout; raises ``HandDisconnectedError`` when the link
        vanishes while waiting.
        """

    @abstractmethod
    def discard_input(self) -> None:
        """Drop whatever has been received but not yet consumed (stale replies)."""

    @abstractmethod
    def diagnostics(self) -> tuple[bytes, dict[str, int]]:
        """Recent raw bytes seen and decoder counters, for protocol errors."""

    @abstractmethod
    def close(self) -> None:
        """Release the link; safe to call twice."""

    def __enter__(self) -> HandBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


BACKENDS: dict[str, tuple[str, str]] = {
    "serial": ("softhand_hw.serial_backend", "SerialBackend"),
    "can": ("softhand_hw.can_backend", "CanBackend"),
}
"""Backend name -> (module, class), imported lazily."""


def open_backend(name: str, **kwargs: Any) -> HandBackend:
    """Make the backend registered under ``name`` with its own keyword arguments."""
    try:
        module_name, class_name = BACKENDS[name]
    except KeyError:
        raise HandInputError(
            f"backend: unknown backend {name!r} (known: {', '.join(sorted(BACKENDS))})"
        ) from None
    cls = getattr(importlib.import_module(module_name), class_name)
    return cls(**kwargs)
