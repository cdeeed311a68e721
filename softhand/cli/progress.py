"""Terminal side of long commands: a progress bar (plain lines when piped), Ctrl-C, SIGTERM.

The planner reports progress through its ``Progress`` protocol and stops on a ``StopFlag``;
this module is what a person at a terminal sees and how their Ctrl-C (or a batch system's
SIGTERM) reaches the flag.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from planner.campaign import StopFlag
from softhand.stop_signals import StopRequest


@contextmanager
def signals_stop(flag: StopFlag) -> Iterator[StopRequest]:
    """Ctrl-C or SIGTERM: the first sets ``flag`` (stop after the running work), the second, of
    either kind, raises KeyboardInterrupt; ``softhand execute`` shares the handler.

    The request it yields says which signal came first (the message and the exit code).
    """
    request = StopRequest(on_first=lambda signum: flag.request())
    with request.handling():
        yield request


class TerminalProgress:
    """A tqdm bar on a terminal; when piped, a plain line every 5 % (at most one a second, at
    least one every 10 s) and at the end of each stage."""

    def __init__(self, label: str, stream: Any = None, tty: bool | None = None) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self._bar: Any = None
        self._stage = 0
        self._total = self._done = self._stable = self._new = 0
        self._t0 = time.monotonic()
        self._last_line_s = 0.0
        self._last_line_done = 0

    def start(self, stage: int, total: int, done: int, stable: int) -> None:
        self.close()
        self._stage, self._total, self._done, self._stable = stage, total, done, stable
        self._new = 0
        self._t0 = time.monotonic()
        if self.tty:
            from tqdm import tqdm

            try:
                width = os.get_terminal_size(self.stream.fileno()).columns
            except (OSError, ValueError, AttributeError):
                width = 0
            self._bar = tqdm(
                total=total,
                initial=done,
                desc=f"{self.label} stage {stage}",
                unit="trial",
                file=self.stream,
                dynamic_ncols=width > 0,
                ncols=None if width > 0 else 100,
                smoothing=0.1,
            )
            self._bar.set_postfix_str(f"stable {stable}")
        else:
            self._line()

    def advance(self, stable: bool) -> None:
        self._done += 1
        self._new += 1
        self._stable += int(stable)
        if self._bar is not None:
            self._bar.update(1)
            self._bar.set_postfix_str(f"stable {self._stable}", refresh=False)
            return
        step = max(1, self._total // 20)
        now = time.monotonic()
        since_s = now - self._last_line_s
        if (
            self._done == self._total
            or since_s >= 10.0
            or (self._done - self._last_line_done >= step and since_s >= 1.0)
        ):
            self._line()

    def _line(self) -> None:
        elapsed = time.monotonic() - self._t0
        rate = self._new / elapsed if elapsed > 0 and self._new else 0.0
        left = (self._total - self._done) / rate if rate > 0 else float("nan")
        left_text = f"{left:.0f} s left" if left == left else "time left unknown"
        print(
            f"{self.label} stage {self._stage}: {self._done}/{self._total} trials, "
            f"{self._stable} stable, {rate:.2f} trials/s, {left_text}",
            file=self.stream,
            flush=True,
        )
        self._last_line_s = time.monotonic()
        self._last_line_done = self._done

    def message(self, text: str) -> None:
        if self._bar is not None:
            self._bar.write(text, file=self.stream)
        else:
            print(text, file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
