"""Link statistics over the last packets and the quality level they give, as FRI reports them.

For every measurement packet the controller sends it records whether the matching answer came
back before the next packet was due and, if so, how long it took. Over the window (100
packets): answer rate, mean latency, jitter (spread of the latencies: max - min), miss rate;
plus a miss counter since the connection opened. Until the window has filled, its empty slots
count as unanswered: a fresh connection climbs from UNACCEPTABLE to PERFECT over 100 packets,
so one early hiccup cannot weigh more than one packet in a hundred. The thresholds that turn
these into a quality level are not published by KUKA; ours are in ``QualityThresholds``
(docs/fri.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arm_driver.states import Quality


@dataclass(frozen=True)
class QualityThresholds:
    """Limits per level; latencies as fractions of the period, miss rates as fractions."""

    perfect_miss_rate: float = 0.0
    perfect_latency: float = 0.5
    perfect_jitter: float = 0.5
    ok_miss_rate: float = 0.02
    ok_latency: float = 0.75
    bad_miss_rate: float = 0.10


class QualityWindow:
    """Ring of the last ``size`` packets: answered flag and latency (s); O(size) per update."""

    def __init__(self, size: int = 100) -> None:
        self.size = size
        self._answered = np.zeros(size, dtype=bool)
        self._latency_s = np.zeros(size)
        self._i = 0
        self.count = 0  # packets recorded in the window (< size at the start)
        self.miss_counter = 0  # since the connection opened
        self.answer_rate = 0.0
        self.miss_rate = 0.0
        self.latency_s = 0.0
        self.jitter_s = 0.0

    def reset(self) -> None:
        self._answered[:] = False
        self._latency_s[:] = 0.0
        self._i = 0
        self.count = 0
        self.miss_counter = 0
        self.answer_rate = self.miss_rate = self.latency_s = self.jitter_s = 0.0

    def record(self, answered: bool, latency_s: float) -> None:
        """Account for one packet: its answer arrived in time (with its latency) or not."""
        i = self._i
        self._answered[i] = answered
        self._latency_s[i] = latency_s if answered else 0.0
        self._i = (i + 1) % self.size
        if self.count < self.size:
            self.count += 1
        if not answered:
            self.miss_counter += 1
        ans, lat = self._answered, self._latency_s
        n_ok = int(np.count_nonzero(ans))
        self.answer_rate = n_ok / self.size
        self.miss_rate = 1.0 - self.answer_rate
        if n_ok:
            self.latency_s = float(lat.sum()) / n_ok
            self.jitter_s = float(np.max(lat, where=ans, initial=-np.inf)) - float(
                np.min(lat, where=ans, initial=np.inf)
            )
        else:
            self.latency_s = 0.0
            self.jitter_s = 0.0

    def quality(self, period_s: float, th: QualityThresholds) -> Quality:
        """The level the current window earns."""
        if self.count == 0:
            return Quality.UNACCEPTABLE
        miss = self.miss_rate - 1e-9  # 1 - 98/100 is 0.020000000000000018 in floats
        if miss <= th.bad_miss_rate:
            if miss <= th.ok_miss_rate and self.latency_s <= th.ok_latency * period_s:
                if (
                    miss <= th.perfect_miss_rate
                    and self.latency_s <= th.perfect_latency * period_s
                    and self.jitter_s <= th.perfect_jitter * period_s
                ):
                    return Quality.PERFECT
                return Quality.OK
            return Quality.BAD
        return Quality.UNACCEPTABLE
