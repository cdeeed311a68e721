"""Faults the emulator injects into its replies, for tests of the driver's recovery."""

from __future__ import annotations

import random
from dataclasses import dataclass


@dataclass
class FaultSettings:
    """Mutable while the emulator runs (tests flip them between commands)."""

    drop_reply_probability: float = 0.0
    corrupt_probability: float = 0.0
    """Chance that one byte of a reply is changed (serial only: CAN has its own CRC)."""
    delay_s: float = 0.0
    """Extra latency before each reply."""
    silent: bool = False
    """The board stops answering (and stops hearing: a hung board)."""
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("drop_reply_probability", "corrupt_probability"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"{name}: {p} is outside 0..1")
        if self.delay_s < 0:
            raise ValueError(f"delay_s: {self.delay_s} is negative")


@dataclass
class FaultCounters:
    dropped: int = 0
    corrupted: int = 0
    delayed: int = 0
    ignored_while_silent: int = 0


class FaultInjector:
    """Applies ``FaultSettings`` to outgoing replies with a seeded random source."""

    def __init__(self, settings: FaultSettings | None = None) -> None:
        self.settings = settings or FaultSettings()
        self.counters = FaultCounters()
        self._rng = random.Random(self.settings.seed)

    def drop(self) -> bool:
        p = self.settings.drop_reply_probability
        if p and self._rng.random() < p:
            self.counters.dropped += 1
            return True
        return False

    def corrupt(self, raw: bytes) -> bytes:
        p = self.settings.corrupt_probability
        if not raw or not p or self._rng.random() >= p:
            return raw
        out = bytearray(raw)
        i = self._rng.randrange(len(out))
        out[i] ^= self._rng.randrange(1, 256)
        self.counters.corrupted += 1
        return bytes(out)

    def delay_s(self) -> float:
        d = self.settings.delay_s
        if d:
            self.counters.delayed += 1
        return d
