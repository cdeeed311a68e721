"""``softhand arm-emulator``: the simulated KUKA controller speaking FRI 1.x over UDP."""

from __future__ import annotations

import json
from typing import Annotated

import typer

from softhand_common.errors import InputError


def parse_address(text: str, option: str) -> tuple[str, int]:
    """``HOST:PORT`` into a tuple; a bad value is an ``InputError`` naming the option."""
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise InputError(f"{option} {text!r}: expected HOST:PORT")
    try:
        number = int(port)
    except ValueError:
        raise InputError(f"{option} {text!r}: port {port!r} is not a number") from None
    if not 0 <= number <= 65535:
        raise InputError(f"{option} {text!r}: port {number} outside 0..65535")
    return host, number


def _status_dict(emulator) -> dict:
    st = emulator.status()
    return {
        "address": f"{emulator.address[0]}:{emulator.address[1]}",
        "remote": f"{emulator.remote[0]}:{emulator.remote[1]}",
        "period_ms": emulator.settings.period_s * 1e3,
        "state": st.state.name,
        "quality": st.quality.name,
        "krl_status": int(st.krl_status),
        "strategy": int(st.strategy),
        "program_running": st.program_running,
        "reason": st.reason.name,
        "cycles": st.cycle,
        "miss_counter": st.miss_counter,
        "bridged_misses": st.bridged_misses,
        "late_answers": st.late_answers,
        "invalid_datagrams": st.invalid_datagrams,
        "overruns": st.overruns,
        "late_sends": emulator.late_sends,
        "missed_cycles": emulator.missed_cycles[:1000],
        "late_send_cycles": emulator.late_send_cycles[:1000],
        "fallbacks": emulator.fallbacks,
        "realtime": emulator.realtime_active,
        "answer_rate": st.answer_rate,
        "latency_ms": st.latency_s * 1e3,
        "jitter_ms": st.jitter_s * 1e3,
        "commanded_rad": [round(float(v), 6) for v in st.commanded_rad],
        "transitions": [
            {"cycle": t.cycle, "from": t.old.name, "to": t.new.name, "reason": t.reason.name}
            for t in emulator.transitions
        ],
    }


def arm_emulator(
    remote: Annotated[
        str, typer.Option("--remote", help="HOST:PORT of the remote PC (the FRI client).")
    ],
    period_ms: Annotated[
        int, typer.Option("--period-ms", min=1, max=100, help="FRI cycle, 1..100 ms.")
    ] = 1,
    bind: Annotated[
        str, typer.Option("--bind", help="HOST:PORT of the controller's own socket.")
    ] = "127.0.0.1:0",
    arm: Annotated[str, typer.Option("--arm", help="Arm config name or YAML file.")] = "lwr4",
    entry_cycles: Annotated[
        int,
        typer.Option(
            "--entry-cycles", min=1, help="Packets at PERFECT quality before command mode."
        ),
    ] = 100,
    answer_timeout_ms: Annotated[
        float | None,
        typer.Option(
            "--answer-timeout-ms",
            min=1.0,
            help="Wait this long for an answer before counting a miss (default: one period; "
            "longer stretches the cycle, unlike a real controller: for slow plants).",
        ),
    ] = None,
    realtime_priority: Annotated[
        int | None,
        typer.Option(
            "--realtime-priority",
            min=1,
            max=99,
            help="Run the controller thread under SCHED_FIFO at this priority (CAP_SYS_NICE).",
        ),
    ] = None,
    duration_s: Annotated[
        float | None, typer.Option("--duration-s", min=0.0, help="Stop after this long.")
    ] = None,
    status_every_s: Annotated[
        float, typer.Option("--status-every-s", min=0.0, help="Print a status line this often.")
    ] = 0.0,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the final status as JSON.")
    ] = False,
) -> None:
    """Run the simulated FRI controller: measurement packets to --remote every --period-ms.

    It runs FRIControl.src's hand-over (docs/fri.md): command mode on request, once timing
    is kept.

    It stops the arm on bad quality or bad commands. Ctrl-C or SIGTERM ends it.

    Example: softhand arm-emulator --remote 127.0.0.1:49938 --period-ms 1
    """
    import gc
    import signal
    import threading
    import time

    from arm_driver.config import load_arm
    from arm_driver.emulator import ControllerEmulator, EmulatorSettings
    from softhand_common.quantities import Timeout_s, Wait_s, check

    if duration_s is not None:
        check(Wait_s, duration_s, "--duration-s")
    check(Wait_s, status_every_s, "--status-every-s")
    if answer_timeout_ms is not None:
        check(Timeout_s, answer_timeout_ms / 1000.0, f"--answer-timeout-ms {answer_timeout_ms} ->")
    remote_addr = parse_address(remote, "--remote")
    bind_addr = parse_address(bind, "--bind")
    config = load_arm(arm)
    settings = EmulatorSettings(
        period_s=period_ms / 1000.0,
        entry_cycles=entry_cycles,
        answer_timeout_s=None if answer_timeout_ms is None else answer_timeout_ms / 1000.0,
        realtime_priority=realtime_priority,
    )
    emulator = ControllerEmulator(remote_addr, settings, arm=config, bind=bind_addr)
    stop = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    if realtime_priority is not None:
        # this thread shares the GIL with the controller thread: keep it from being preempted
        # while holding it (priority inversion)
        from arm_driver.realtime import use_realtime_priority

        use_realtime_priority(max(1, realtime_priority - 1))
    gc.freeze()
    emulator.start()
    if not as_json:
        typer.echo(
            f"FRI controller on {emulator.address[0]}:{emulator.address[1]} -> "
            f"remote {emulator.remote[0]}:{emulator.remote[1]}, period {period_ms} ms",
        )
    started = time.monotonic()
    next_status = started + status_every_s
    try:
        while not stop.is_set():
            now = time.monotonic()
            if duration_s is not None and now - started >= duration_s:
                break
            if status_every_s > 0 and now >= next_status:
                next_status += status_every_s
                st = emulator.status()
                typer.echo(
                    f"{st.state.name} {st.quality.name} KRL status {int(st.krl_status)} "
                    f"cycles {st.cycle} misses {st.miss_counter} bridged {st.bridged_misses}"
                )
            stop.wait(0.05)
    except KeyboardInterrupt:
        pass
    finally:
        emulator.stop()
        signal.signal(signal.SIGTERM, previous)
    summary = _status_dict(emulator)
    if as_json:
        typer.echo(json.dumps(summary))
    else:
        typer.echo(
            f"stopped after {summary['cycles']} cycles: {summary['state']} "
            f"{summary['quality']}, misses {summary['miss_counter']}, "
            f"fallbacks {summary['fallbacks']}"
        )


def register(app: typer.Typer) -> None:
    """Add this family's commands to the ``softhand`` app."""
    app.command("arm-emulator")(arm_emulator)
