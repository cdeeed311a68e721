"""Scheduling of the FRI loops: real-time priority and the interpreter's switch interval.

Both loops (the remote's in ``client``, the simulated controller's in ``emulator``) answer or
send every period; whatever else runs in their process must not hold them up.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator


def use_realtime_priority(priority: int) -> tuple[bool, str]:
    """Put the calling thread under SCHED_FIFO at ``priority``: (took, why not)."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError) as exc:
        return False, str(exc)
    return True, ""


@contextlib.contextmanager
def switch_interval_at_most(interval_s: float | None) -> Iterator[None]:
    """Shorten the process's interpreter switch interval to ``interval_s`` while the block runs.

    Python hands the interpreter lock between threads every 5 ms by default, more than two
    2 ms FRI periods: another thread of the process holding it that long makes the loop miss
    answers. ``None`` leaves the interval alone. The previous interval is restored on exit.
    """
    previous = sys.getswitchinterval()
    if interval_s is not None:
        sys.setswitchinterval(min(previous, interval_s))
    try:
        yield
    finally:
        sys.setswitchinterval(previous)
