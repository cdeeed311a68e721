"""Command-and-reply round trips per second between SoftHandClient and the board emulator.

The emulator runs as its own process (``softhand hand-emulator``) on a pty, as a board would
sit behind a USB adapter; the client times each request until its reply is decoded. Target:
at least 1,000 round trips per second with p99 under 2 ms. Prints figures; never pass/fail.

    .venv/bin/python benchmarks/hand_roundtrip.py --count 5000
    .venv/bin/python benchmarks/hand_roundtrip.py --link virtual   # python-can virtual bus
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from softhand_hw.client import SoftHandClient

COMMANDS = {
    "curr_and_meas": lambda c: c.get_currents_and_positions(),
    "measurements": lambda c: c.get_positions(),
    "ping": lambda c: c.ping(),
    "set_inputs_ack": lambda c: c.set_position(1000),
}


def measure(client: SoftHandClient, command: str, count: int) -> np.ndarray:
    call = COMMANDS[command]
    for _ in range(min(200, count)):  # warm up caches and the emulator's loop
        call(client)
    out = np.empty(count)
    clock = time.perf_counter_ns
    for i in range(count):
        t0 = clock()
        call(client)
        out[i] = clock() - t0
    return out / 1e6  # ms


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=5000)
    parser.add_argument("--command", choices=sorted(COMMANDS), default="curr_and_meas")
    parser.add_argument("--link", choices=["pty", "virtual"], default="pty")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    proc = None
    emu = None
    if args.link == "pty":
        softhand = Path(sys.executable).with_name("softhand")
        proc = subprocess.Popen([str(softhand), "hand-emulator"], stdout=subprocess.PIPE, text=True)
        path = proc.stdout.readline().strip()
        client = SoftHandClient.serial(path, timeout_s=0.2)
    else:
        from softhand_hw.emulator.can_runner import CanEmulator

        emu = CanEmulator("softhand-bench", "virtual").start()
        client = SoftHandClient.can("softhand-bench", "virtual", timeout_s=0.2)
    try:
        if args.command == "set_inputs_ack":
            client.activate()
        t_start = time.perf_counter()
        lat_ms = measure(client, args.command, args.count)
        wall_s = time.perf_counter() - t_start
    finally:
        client.close()
        if proc is not None:
            proc.terminate()
            proc.wait(10)
        if emu is not None:
            emu.stop()
    total_s = lat_ms.sum() / 1e3
    result = {
        "link": args.link
        + (" (emulator in its own process)" if args.link == "pty" else " (emulator in a thread)"),
        "command": args.command,
        "count": args.count,
        "round_trips_per_s": args.count / total_s,
        "p50_ms": float(np.percentile(lat_ms, 50)),
        "p99_ms": float(np.percentile(lat_ms, 99)),
        "max_ms": float(lat_ms.max()),
        "retries": client.retries,
        "wall_s": wall_s,
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{result['link']}, {args.command} x {args.count}")
        print(f"  round trips/s {result['round_trips_per_s']:.0f}   (target >= 1000)")
        print(
            f"  p50 {result['p50_ms']:.3f} ms   p99 {result['p99_ms']:.3f} ms   (target < 2)"
            f"   max {result['max_ms']:.3f} ms   retries {result['retries']}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
