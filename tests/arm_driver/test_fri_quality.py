"""Link statistics over the last packets and the quality levels they earn."""

from __future__ import annotations

import pytest

from arm_driver.quality import QualityThresholds, QualityWindow
from arm_driver.states import Quality

T = 0.001
TH = QualityThresholds()


def test_statistics_over_the_last_100_packets_only() -> None:
    w = QualityWindow(100)
    for _ in range(10):
        w.record(False, 0.0)  # these ten fall out of the window later
    for i in range(100):
        w.record(True, 0.0001 if i % 2 else 0.0003)
    assert w.count == 100
    assert w.answer_rate == 1.0 and w.miss_rate == 0.0
    assert w.latency_s == pytest.approx(0.0002)
    assert w.jitter_s == pytest.approx(0.0002)
    assert w.miss_counter == 10  # since the connection opened, not per window
    assert w.quality(T, TH) is Quality.PERFECT


@pytest.mark.parametrize(
    ("misses", "expected"),
    [(0, Quality.PERFECT), (1, Quality.OK), (2, Quality.OK), (3, Quality.BAD),
     (10, Quality.BAD), (11, Quality.UNACCEPTABLE), (100, Quality.UNACCEPTABLE)],
)  # fmt: skip
def test_quality_from_the_miss_rate(misses: int, expected: Quality) -> None:
    w = QualityWindow(100)
    for i in range(100):
        w.record(i >= misses, 0.0001)
    assert w.miss_rate == pytest.approx(misses / 100)
    assert w.quality(T, TH) is expected


def test_slow_or_jittery_answers_cost_quality() -> None:
    slow = QualityWindow(100)
    for _ in range(100):
        slow.record(True, 0.0006)  # above 0.5 T, below 0.75 T
    assert slow.quality(T, TH) is Quality.OK
    slower = QualityWindow(100)
    for _ in range(100):
        slower.record(True, 0.0008)
    assert slower.quality(T, TH) is Quality.BAD
    jitter = QualityWindow(100)
    for i in range(100):
        jitter.record(True, 0.00005 if i else 0.0006)
    assert jitter.jitter_s == pytest.approx(0.00055)
    assert jitter.quality(T, TH) is Quality.OK


def test_no_packets_is_unacceptable() -> None:
    assert QualityWindow(100).quality(T, TH) is Quality.UNACCEPTABLE


def test_a_fresh_window_climbs_to_perfect_over_100_packets() -> None:
    w = QualityWindow(100)
    levels = []
    for _ in range(100):
        w.record(True, 0.0001)
        levels.append(w.quality(T, TH))
    assert levels[88] is Quality.UNACCEPTABLE  # 89 of 100 answered
    assert levels[89] is Quality.BAD  # 90 of 100
    assert levels[97] is Quality.OK  # 98 of 100
    assert levels[98] is Quality.OK
    assert levels[99] is Quality.PERFECT
    assert w.miss_counter == 0  # empty slots are not misses
