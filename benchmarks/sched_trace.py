"""Why a real-time thread woke late: the kernel's scheduler events around each late wake-up.

Reads the text of ``perf script`` for a recording of the scheduler's tracepoints made while a
periodic SCHED_FIFO thread ran (``benchmarks/wakeup_latency.py``), finds that thread by its
kernel priority, and splits each wake-up's delay into two parts:

- **timer late**: the kernel woke the thread (``sched_waking``) later than its period's grid
  (the wakings fitted to ``t0 + k * period``). On a running CPU a high-resolution timer fires
  on time, so this is the CPU not running at all: on a virtual machine, the host had taken the
  virtual CPU away (steal), or interrupts were off.
- **run late**: the thread ran (``sched_switch`` to it) later than it was woken. The task the
  CPU ran until then names the cause: ``swapper`` (the CPU was idle: the virtual CPU, halted,
  had to be run again by the host) or another task that the kernel could not preempt (a guest
  kernel built without preemption finishes a task's kernel work before switching).

    perf record -e sched:sched_switch -e sched:sched_waking -a -o sched.data -- \\
        .venv/bin/python benchmarks/wakeup_latency.py --duration-s 30
    perf script -i sched.data -F comm,tid,cpu,time,event,trace > sched.txt
    .venv/bin/python benchmarks/sched_trace.py sched.txt --priority 50

Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import bisect
import json
import re
from collections import Counter

import numpy as np

EVENT = re.compile(r"\s*(.+?)\s+(\d+)\s+\[(\d+)\]\s+([\d.]+):\s+sched:(\w+):\s+(.*)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("script_text", help="output of perf script (comm,tid,cpu,time,event,trace)")
    parser.add_argument("--priority", type=int, default=50, help="the thread's SCHED_FIFO priority")
    parser.add_argument("--period-ms", type=float, default=2.0)
    parser.add_argument("--late-ms", type=float, default=1.0, help="what counts as late")
    args = parser.parse_args()

    kernel_prio = f"prio={99 - args.priority}"
    wakings: list[float] = []
    switches: list[tuple[float, str]] = []  # (time, task the CPU ran before)
    switched_out: Counter[str] = Counter()  # the thread's own state -> the task that took over
    tid = None
    with open(args.script_text) as f:
        for line in f:
            m = EVENT.match(line)
            if not m:
                continue
            _, _, _, t, event, rest = m.groups()
            if tid is None and event == "sched_waking" and f" {kernel_prio} " in rest:
                tid = re.search(r"pid=(\d+)", rest).group(1)
            elif tid is None and event == "sched_switch" and f"prev_{kernel_prio} " in rest:
                tid = re.search(r"prev_pid=(\d+)", rest).group(1)
            if tid is None:
                continue
            if event == "sched_waking" and f"pid={tid} " in rest:
                wakings.append(float(t))
            elif event == "sched_switch" and f"next_pid={tid} " in rest:
                prev = re.search(r"prev_comm=(.+?) prev_pid", rest).group(1)
                switches.append((float(t), re.sub(r"/\d+$", "", prev)))
            elif event == "sched_switch" and f"prev_pid={tid} " in rest:
                state = re.search(r"prev_state=(\S+)", rest).group(1)
                nxt = re.sub(r"/\d+$", "", re.search(r"next_comm=(.+?) next_pid", rest).group(1))
                switched_out[f"{state} -> {nxt}"] += 1
    if tid is None:
        print(json.dumps({"error": f"no thread at SCHED_FIFO {args.priority} in the trace"}))
        return 1
    if len(wakings) < 2:  # a trace of switches only (a spinning thread, --gaps-s)
        print(json.dumps({"thread": int(tid), "switched_out": dict(switched_out.most_common())}))
        return 0
    period_s = args.period_ms * 1e-3
    w = np.asarray(wakings)
    k = np.round((w - w[0]) / period_s)
    # the trace's clock and the thread's may drift apart by tens of ppm: fit the grid's rate,
    # then put it through the earliest wakings (its 1st percentile)
    slope, offset = np.polyfit(k, w, 1)
    timer_late_s = w - (offset + slope * k)
    timer_late_s -= np.percentile(timer_late_s, 1)
    switch_times = [s[0] for s in switches]
    late = args.late_ms * 1e-3
    run_late_by: Counter[str] = Counter()
    run_late_n = 0
    for t in wakings:
        i = bisect.bisect_left(switch_times, t)
        if i < len(switches) and switches[i][0] - t > late:
            run_late_n += 1
            run_late_by[switches[i][1]] += 1
    figures = {
        "thread": int(tid),
        "wakings": len(wakings),
        "grid_period_ms": round(slope * 1e3, 6),
        "timer_late_over_ms": {
            str(b): int(np.count_nonzero(timer_late_s > b * 1e-3)) for b in (0.5, 1.0, 2.0, 5.0)
        },
        "run_late_over_late_ms": run_late_n,
        "run_late_after": dict(run_late_by.most_common()),
        # S: it slept (its own choice); R: preempted while runnable, and by whom
        "switched_out": dict(switched_out.most_common()),
    }
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
