"""A simulated FRI controller as its own process, started at a given joint configuration.

Usage: python fri_controller_proc.py REMOTE_PORT PERIOD_MS Q1 .. Q7
Prints its own address on the first line, then runs until SIGTERM.

It runs with the loaded-machine settings of the other rigs (the twin cell's
``--answer-timeout-ms 250 --lenient-quality --entry-cycles 50``, tests/arm_driver/fri_rig.py):
the suite shares two cores with PyBullet tests, and the remote under test (``softhand
execute`` in its own process) is then not scheduled for tens of milliseconds at a time. With
a real controller's timing that stall is two missed answers, or a quality below OK, and the
controller leaves command mode (or refuses to enter it): the run aborts in whichever phase the
stall hit, which says nothing about the executor. A real KRC waits one period; the rig waits
longer so that a test sees only the faults it injects (SIGSTOP of a process, Ctrl-C).
"""

from __future__ import annotations

import signal
import sys
import threading

from arm_driver.emulator import ControllerEmulator, EmulatorSettings
from arm_driver.quality import QualityThresholds

ANSWER_TIMEOUT_S = 0.25  # below the executor's --fri-link-timeout-s 0.5 in exec_rig
ENTRY_CYCLES = 50
# latency and jitter up to 20 and 40 periods still PERFECT, 40 periods OK (miss rates unchanged)
LENIENT = QualityThresholds(perfect_latency=20.0, perfect_jitter=40.0, ok_latency=40.0)


def main() -> None:
    port, period_ms = int(sys.argv[1]), float(sys.argv[2])
    q0 = tuple(float(v) for v in sys.argv[3:10])
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    settings = EmulatorSettings(
        period_s=period_ms / 1000.0,
        initial_position_rad=q0,
        answer_timeout_s=ANSWER_TIMEOUT_S,
        entry_cycles=ENTRY_CYCLES,
        thresholds=LENIENT,
    )
    emulator = ControllerEmulator(("127.0.0.1", port), settings).start()
    print(f"{emulator.address[0]}:{emulator.address[1]}", flush=True)
    try:
        stop.wait()
    finally:
        emulator.stop()


if __name__ == "__main__":
    main()
