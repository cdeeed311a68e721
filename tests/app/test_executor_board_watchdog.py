"""The executor never leaves the board silent while its watchdog is set: a live host that goes
quiet for longer than the watchdog (0.5 s) has the board open the hand, with the object
lifted. Checked on the force windows around the lift, on a fake clock (no timing on this
machine decides it)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from descriptions.cell import load_cell
from softhand.execution import runner
from softhand.execution.runner import POLL_S, Executor, ExecutorSettings

SLEEP_GRANULARITY_S = 0.01  # the force window's own sampling step


class FakeClock:
    def __init__(self) -> None:
        self.now_s = 100.0

    def monotonic(self) -> float:
        return self.now_s

    def sleep(self, duration_s: float) -> None:
        self.now_s += duration_s


class FakeBoard:
    def __init__(self, clock: FakeClock) -> None:
        self.clock = clock
        self.heard_at_s: list[float] = []

    def get_currents_and_positions(self):
        self.heard_at_s.append(self.clock.now_s)
        return SimpleNamespace(current_mA=900, position_ticks=12000)


class FakeArm:
    def state(self):
        wrench = np.array([0.0, 0.0, -2.7, 0.0, 0.0, 0.0])
        return SimpleNamespace(external_wrench=wrench, measured_pose=np.eye(4))


@pytest.mark.parametrize("window_s", [0.2, 1.0])
def test_the_board_hears_from_the_executor_while_it_averages_the_force(monkeypatch, window_s):
    clock = FakeClock()
    monkeypatch.setattr(
        runner, "time", SimpleNamespace(monotonic=clock.monotonic, sleep=clock.sleep)
    )
    board = FakeBoard(clock)
    executor = Executor(
        None,
        load_cell("lab"),
        None,
        np.eye(4),
        board,
        FakeArm(),
        ExecutorSettings(backend="real", speed=0.25, end=None),
    )
    start_s = clock.now_s  # the caller polled the board just before
    force = executor._force(window_s)
    assert force is not None and np.isfinite(force)
    heard = [start_s, *board.heard_at_s, clock.now_s]  # and polls it right after
    assert max(np.diff(heard)) <= POLL_S + SLEEP_GRANULARITY_S + 1e-9
