"""Ctrl-C and SIGTERM as one two-step stop, for commands that can stop gently.

Why one handler for both: a batch system, a CI timeout or a service manager stops a command
with SIGTERM, a person at a terminal with Ctrl-C; both want the same gentle stop first and
the same hard stop on a second signal. ``softhand execute`` (the run's executor) and
``softhand plan`` (the campaign's stop flag) share this class.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""What stops a command: Ctrl-C, or SIGTERM (``kill``, a service manager, a CI timeout)."""


class StopRequest:
    """The handler of SIGINT and SIGTERM: ``count`` is 1 after the first, 2 after the second.

    The first calls ``on_first`` with its number (the gentle stop); the second, of either
    signal, raises ``KeyboardInterrupt`` (the hard stop); later ones are only counted, so they
    cannot interrupt the hard stop's cleanup. The first decides the reason and the exit code
    (128 + its number: 130 or 143).
    """

    def __init__(self, on_first: Callable[[int], None] | None = None) -> None:
        self.count = 0
        self.first: int | None = None  # the first signal's number
        self.second: int | None = None
        self.on_first = on_first

    def __call__(self, signum: int = signal.SIGINT, frame: object = None) -> None:
        self.count += 1
        if self.first is None:
            self.first = signum
            if self.on_first is not None:
                self.on_first(signum)
        elif self.second is None:
            self.second = signum
        if self.count == 2:
            raise KeyboardInterrupt

    @contextlib.contextmanager
    def handling(self) -> Iterator[StopRequest]:
        """Within the block this is the handler of both signals; the previous ones after.

        Only the main thread can own signal handlers; elsewhere the block installs none.
        """
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        previous = {s: signal.signal(s, self) for s in STOP_SIGNALS}
        try:
            yield self
        finally:
            for s, handler in previous.items():
                signal.signal(s, handler)

    @property
    def terminated(self) -> bool:
        """The first signal was SIGTERM."""
        return self.first == signal.SIGTERM

    def exit_code(self) -> int:
        return 128 + int(self.first if self.first is not None else signal.SIGINT)

    def signals(self) -> str:
        """The first two signals in words: ``SIGTERM, then Ctrl-C``."""
        words = [signal_word(s) for s in (self.first, self.second) if s is not None]
        return ", then ".join(words)


def signal_word(signum: int | None) -> str:
    """``SIGTERM`` or ``Ctrl-C`` (SIGINT)."""
    return "SIGTERM" if signum == signal.SIGTERM else "Ctrl-C"
