"""The machine's own scheduling floor for a periodic real-time loop, with nothing else to do.

A thread sleeps to the next deadline of a fixed period, forever the same, and records how late
it woke (the way ``cyclictest`` measures a kernel). Nothing runs in the loop but the sleep, so
whatever lateness it sees is the machine's: the kernel, other tasks that outrank it, and on a
virtual machine the hypervisor taking the virtual CPU away (steal time, read from /proc/stat).
Every FRI loop of the stack (the remote's answer, the twin cell's packets) sits on top of this
floor, so a figure here bounds what they can reach on the same machine.

The quality line replays the lateness as if it were the answer latency of an FRI remote that
answers the moment it wakes (processing time zero): the controller's quality window
(``arm_driver.quality``) over it gives the share of packets at PERFECT such a remote would
earn, and the misses (late by more than a period). Prints figures; asserts nothing.

    .venv/bin/python benchmarks/wakeup_latency.py --duration-s 60 --realtime-priority 50 [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import threading
import time

import numpy as np

from arm_driver.quality import QualityThresholds, QualityWindow
from arm_driver.realtime import use_realtime_priority
from arm_driver.states import Quality

LATE_BOUNDS_MS = (0.25, 0.5, 1.0, 2.0, 5.0)


def cpu_times() -> dict[str, np.ndarray]:
    """Per-CPU counters of /proc/stat in seconds (user, nice, system, idle, iowait, irq,
    softirq, steal)."""
    tick_s = 1.0 / os.sysconf("SC_CLK_TCK")
    out = {}
    with open("/proc/stat") as f:
        for line in f:
            name, *fields = line.split()
            if name.startswith("cpu") and name != "cpu":
                out[name] = np.array([float(x) for x in fields[:8]]) * tick_s
    return out


def sleep_loop(
    period_s: float, n: int, priority: int, lateness_s: np.ndarray, spin_s: float = 0.0
) -> str:
    """Wake at ``n`` deadlines ``period_s`` apart; lateness into the array. The last ``spin_s``
    before each deadline are spent polling the clock instead of sleeping, so that the CPU never
    goes idle then. Returns why the scheduler refused the priority, or ''."""
    refused = ""
    if priority:
        took, why = use_realtime_priority(priority)
        refused = "" if took else why
    clock = time.perf_counter
    deadline = clock() + period_s
    for i in range(n):
        remaining = deadline - clock() - spin_s
        if remaining > 0:
            time.sleep(remaining)
        while clock() < deadline:
            pass
        lateness_s[i] = clock() - deadline
        deadline += period_s
        if lateness_s[i] > period_s:
            # a missed period is skipped, as a controller's next packet would be
            deadline += period_s * np.floor(lateness_s[i] / period_s)
    return refused


def spin_gaps(duration_s: float, priority: int, burst_s: float = 0.5) -> tuple[np.ndarray, str]:
    """Poll the clock for ``duration_s`` (in bursts of ``burst_s`` with 50 ms pauses, under the
    kernel's real-time throttling of 950 ms per second) and return every gap between two
    readings longer than 0.1 ms (s): time the thread was running and yet did not run."""
    refused = ""
    if priority:
        took, why = use_realtime_priority(priority)
        refused = "" if took else why
    clock = time.perf_counter
    gaps = []
    spun = 0.0
    while spun < duration_s:
        start = last = clock()
        end = start + min(burst_s, duration_s - spun)
        while last < end:
            now = clock()
            if now - last > 1e-4:
                gaps.append(now - last)
            last = now
        spun += last - start
        time.sleep(0.05)
    return np.asarray(gaps), refused


def perfect_share(lateness_s: np.ndarray, period_s: float) -> tuple[float, int]:
    """PERFECT share and misses of a zero-cost remote whose answers take ``lateness_s``."""
    window = QualityWindow()
    thresholds = QualityThresholds()
    perfect = misses = 0
    for late in lateness_s:
        answered = bool(late < period_s)
        misses += not answered
        window.record(answered, max(float(late), 0.0))
        perfect += window.quality(period_s, thresholds) == Quality.PERFECT
    # until the window has filled (its first 99 packets) empty slots count as misses
    counted = max(len(lateness_s) - (window.size - 1), 1)
    return perfect / counted, misses


def gaps_main(args: argparse.Namespace) -> int:
    """The running thread's gaps: what no wake-up or priority can avoid."""
    before = cpu_times()
    load_before = os.getloadavg()
    result: dict = {}
    thread = threading.Thread(
        target=lambda: result.update(
            zip(("gaps", "refused"), spin_gaps(args.gaps_s, args.realtime_priority), strict=True)
        )
    )
    thread.start()
    thread.join()
    after = cpu_times()
    gaps_ms = result["gaps"] * 1e3
    figures = {
        "spun_s": args.gaps_s,
        "realtime_priority": args.realtime_priority,
        "scheduler_refused": result["refused"],
        "gaps_over_ms": {str(b): int(np.count_nonzero(gaps_ms > b)) for b in LATE_BOUNDS_MS},
        "gap_max_ms": round(float(gaps_ms.max()), 3) if gaps_ms.size else 0.0,
        "gap_time_share": round(float(result["gaps"].sum()) / args.gaps_s, 5),
        "steal_s_per_cpu": {cpu: round(float(after[cpu][7] - before[cpu][7]), 3) for cpu in after},
        "load_average_before": [round(x, 2) for x in load_before],
    }
    print(json.dumps(figures) if args.json else "\n".join(f"{k}: {v}" for k, v in figures.items()))
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=60.0)
    parser.add_argument("--period-ms", type=float, default=2.0)
    parser.add_argument(
        "--realtime-priority", type=int, default=50, help="SCHED_FIFO priority (0: normal)"
    )
    parser.add_argument(
        "--spin-ms",
        type=float,
        default=0.0,
        help="poll the clock instead of sleeping for the last SPIN ms of each period",
    )
    parser.add_argument(
        "--gaps-s",
        type=float,
        default=0.0,
        help="instead: poll the clock for this long and count the gaps in a running thread",
    )
    parser.add_argument("--json", action="store_true", help="print the figures as one JSON line")
    args = parser.parse_args()

    if args.gaps_s:
        return gaps_main(args)
    period_s = args.period_ms * 1e-3
    n = int(args.duration_s / period_s)
    lateness_s = np.zeros(n)
    load_before = os.getloadavg()
    before = cpu_times()
    result: dict[str, str] = {}
    t0 = time.perf_counter()
    thread = threading.Thread(
        target=lambda: result.setdefault(
            "refused",
            sleep_loop(period_s, n, args.realtime_priority, lateness_s, args.spin_ms * 1e-3),
        ),
        name="wakeup",
    )
    thread.start()
    thread.join()
    wall_s = time.perf_counter() - t0
    after = cpu_times()
    steal_s = {cpu: round(float(after[cpu][7] - before[cpu][7]), 3) for cpu in after}
    late_ms = lateness_s * 1e3
    share, misses = perfect_share(lateness_s, period_s)
    figures = {
        "period_ms": args.period_ms,
        "wakeups": n,
        "wall_s": round(wall_s, 2),
        "realtime_priority": args.realtime_priority,
        "spin_ms": args.spin_ms,
        "scheduler_refused": result.get("refused", ""),
        "lateness_p50_ms": round(float(np.percentile(late_ms, 50)), 4),
        "lateness_p99_ms": round(float(np.percentile(late_ms, 99)), 4),
        "lateness_p999_ms": round(float(np.percentile(late_ms, 99.9)), 4),
        "lateness_max_ms": round(float(late_ms.max()), 3),
        "late_over_ms": {str(b): int(np.count_nonzero(late_ms > b)) for b in LATE_BOUNDS_MS},
        "zero_cost_remote_perfect_share": round(share, 4),
        "zero_cost_remote_misses": misses,
        "steal_s_per_cpu": steal_s,
        "steal_share": round(sum(steal_s.values()) / (wall_s * len(steal_s)), 5),
        "load_average_before": [round(x, 2) for x in load_before],
        "load_average_after": [round(x, 2) for x in os.getloadavg()],
    }
    if args.json:
        print(json.dumps(figures))
    else:
        for key, value in figures.items():
            print(f"{key}: {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
