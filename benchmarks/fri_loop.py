"""FRI remote loop against the simulated controller: answer latency, misses, quality.

Runs ``softhand arm-emulator`` in its own process (as a separate controller would be) at the
given period, enters command mode through FRIControl.src's KRL hand-over (joint position
control, or joint impedance with ``--strategy 30``), and moves the arm back and forth
for the given time (after one warm-up move). Prints the client's answer latency (packet in ->
answer out) percentiles, its late answers (later than one period), the controller's missed
answers, fallbacks and the quality seen in every packet. Figures depend on the machine's load;
nothing here is a test.

    .venv/bin/python benchmarks/fri_loop.py --duration-s 60 --period-ms 1 [--strategy 30]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np

from arm_driver.client import Arm, ClientSettings
from arm_driver.errors import (
    CommandModeRefusedError,
    ConnectionTimeoutError,
    MotionAbortedError,
)
from arm_driver.realtime import use_realtime_priority
from arm_driver.safety import synchronized_move
from arm_driver.states import InterfaceState, KrlStrategy


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=60.0)
    parser.add_argument("--period-ms", type=int, default=1)
    parser.add_argument(
        "--realtime-priority",
        type=int,
        default=None,
        help="SCHED_FIFO priority for the client loop and the controller thread (opt in)",
    )
    parser.add_argument(
        "--strategy",
        type=int,
        choices=[10, 30],
        default=10,
        help="FRIControl.src strategy: 10 joint position, 30 joint impedance (stiffness 1000)",
    )
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()

    sys.setswitchinterval(0.0002)  # the main thread must never hold the GIL for long
    rt = args.realtime_priority
    if rt:
        # every thread of this process shares the GIL with the loop: a normal thread preempted
        # while holding it would stall the real-time loop (priority inversion)
        use_realtime_priority(max(1, rt - 1))
    arm = Arm(port=0, settings=ClientSettings(disable_gc=True, realtime_priority=rt))
    host, port = arm.bind()
    emulator = subprocess.Popen(
        [sys.executable, "-m", "softhand", "arm-emulator", "--remote", f"{host}:{port}",
         "--period-ms", str(args.period_ms), "--json",
         *(["--realtime-priority", str(rt)] if rt else [])],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        arm.connect(20.0)
        arm.wait_for_monitor(10.0)
        t0 = time.monotonic()
        strategy = KrlStrategy(args.strategy)
        arm.start_command_mode(30.0, mode=strategy)
        entry_s = time.monotonic() - t0
        home = arm.state().commanded_position_rad
        away = home + np.array([0.4, -0.3, 0.3, 0.5, -0.4, 0.3, 0.5])
        period = arm.period_s
        out = synchronized_move(home, away, arm.limits, period, 0.5)
        back = synchronized_move(away, home, arm.limits, period, 0.5)
        # one warm-up move out and back: first calls of every code path are not measured
        aborts: list[str] = []
        try:
            arm.follow_trajectory(out)
            arm.follow_trajectory(back)
        except MotionAbortedError as exc:  # a loaded machine: note it, start from where it is
            aborts.append(f"warm-up: {exc}")
            arm.stop()
            arm.start_command_mode(30.0, mode=strategy)
            start = arm.state().commanded_position_rad
            arm.follow_trajectory(synchronized_move(start, home, arm.limits, period, 0.5))
        start_misses = arm.state().miss_counter
        arm.reset_statistics()
        load_before = os.getloadavg()
        moves = total_moves = 0
        started = time.monotonic()
        end = started + args.duration_s
        replan = False
        while time.monotonic() < end:
            try:
                if arm.state().interface is not InterfaceState.CMD:
                    if not replan:
                        aborts.append(f"{time.monotonic() - started:.1f} s: fell back at rest")
                    arm.start_command_mode(30.0, mode=strategy)
                    replan = True
                if replan:  # from wherever the arm stopped back to "away", then on as before
                    start = arm.state().commanded_position_rad
                    arm.follow_trajectory(synchronized_move(start, away, arm.limits, period, 0.5))
                    moves, replan = 1, False
                    total_moves += 1
                    continue
                arm.follow_trajectory(out if moves % 2 == 0 else back)
                moves += 1
                total_moves += 1
            except MotionAbortedError as exc:
                aborts.append(f"{time.monotonic() - started:.1f} s: {exc}")
                arm.stop()  # wait for rest (if the controller did not stop the arm itself)
                replan = True
            except (CommandModeRefusedError, ConnectionTimeoutError) as exc:
                aborts.append(f"{time.monotonic() - started:.1f} s: {exc}")  # try again
                replan = True
        stats = arm.statistics()
        st = arm.state()
        misses = st.miss_counter - start_misses
        arm.stop_command_mode()
    finally:
        arm.close()
        emulator.send_signal(signal.SIGTERM)
        stdout, stderr = emulator.communicate(timeout=20)
    summary = json.loads(stdout) if stdout.strip() else {"error": stderr.strip()}
    figures = {
        "period_ms": args.period_ms,
        "strategy": args.strategy,
        "duration_s": args.duration_s,
        "command_mode_entry_s": round(entry_s, 3),
        "moves": total_moves,
        "packets": stats.packets,
        "latency_p50_ms": stats.latency_p50_s * 1e3,
        "latency_p99_ms": stats.latency_p99_s * 1e3,
        "latency_p999_ms": stats.latency_p999_s * 1e3,
        "latency_max_ms": stats.latency_max_s * 1e3,
        "processing_p50_ms": stats.processing_p50_s * 1e3,
        "processing_p999_ms": stats.processing_p999_s * 1e3,
        "processing_max_ms": stats.processing_max_s * 1e3,
        "client_late_answers": stats.late_answers,
        "missing_measurements": stats.missing_packets,
        "controller_missed_answers": misses,
        "controller_fallbacks": summary.get("fallbacks"),
        "motion_aborts": aborts,
        "controller_late_answers": summary.get("late_answers"),
        "controller_overruns": summary.get("overruns"),
        "controller_late_sends": summary.get("late_sends"),
        "controller_transitions": [
            f"{t['from']}->{t['to']} {t['reason']} @{t['cycle']}"
            for t in summary.get("transitions", [])
        ],
        "quality_in_command_mode": stats.command_quality_counts,
        "controller_missed_cycles": summary.get("missed_cycles", [])[:50],
        "controller_late_send_cycles": summary.get("late_send_cycles", [])[:50],
        "load_average_1_5_15": [round(x, 2) for x in load_before],
        "realtime_client": arm.realtime_active,
        "realtime_controller": summary.get("realtime"),
        "cpus": os.cpu_count(),
    }
    if args.json:
        print(json.dumps(figures))
    else:
        for key, value in figures.items():
            print(f"{key:28s} {value:.4f}" if isinstance(value, float) else f"{key:28s} {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
