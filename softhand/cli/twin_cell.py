"""``softhand twin-cell OBJECT``: the whole cell in PyBullet behind a pty (or CAN) and FRI/UDP."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from softhand.cli.arm_emulator import parse_address

Offset3 = tuple[float, float, float]
RECORD_HZ_MAX = 50.0


def _lenient():
    from arm_driver.quality import QualityThresholds

    return QualityThresholds(perfect_latency=20.0, perfect_jitter=40.0, ok_latency=40.0)


def _words(addresses: dict) -> str:
    hand = (
        f"hand board on {addresses['hand_port']}"
        if addresses["hand_port"]
        else f"hand board on CAN channel {addresses['can_channel']}"
    )
    return (
        f"twin cell: {hand}; FRI controller {addresses['fri_controller']} -> remote "
        f"{addresses['fri_remote']} every {addresses['period_s'] * 1e3:g} ms; "
        f"ground-truth status on {addresses['status']}"
    )


def _start_q(text: str, joints: int) -> list[float]:
    """``--start-q-rad``: one finite angle per joint (InputError naming the option)."""
    import math

    from softhand_common.errors import InputError
    from softhand_common.quantities import Angle_rad, check

    try:
        q = [float(v) for v in text.split(",")]
    except ValueError:
        raise InputError(
            f"--start-q-rad {text!r}: need {joints} numbers, comma-separated"
        ) from None
    if len(q) != joints or not all(math.isfinite(v) for v in q):
        raise InputError(f"--start-q-rad {text!r}: need {joints} finite angles (rad)")
    for k, v in enumerate(q):
        check(Angle_rad, v, f"--start-q-rad joint {k + 1}")
    return q


def twin_cell(
    obj: Annotated[str, typer.Argument(metavar="OBJECT", help="Preset name or mesh file.")],
    mass_kg: Annotated[float | None, typer.Option(help="Object mass (mesh files).")] = None,
    scale: Annotated[float, typer.Option(help="Mesh scale (0.001 for millimetres).")] = 1.0,
    cell: Annotated[str, typer.Option(help="Cell config name or YAML file.")] = "lab",
    hand: Annotated[
        str | None,
        typer.Option(help="Hand config name or YAML file (default: the cell's hand)."),
    ] = None,
    start_q_rad: Annotated[
        str | None,
        typer.Option(
            "--start-q-rad",
            metavar="Q1,Q2,...",
            help="Start the arm here (rad, comma-separated; default: the cell's home_q_rad).",
        ),
    ] = None,
    object_offset: Annotated[
        Offset3 | None,
        typer.Option(
            "--object-offset",
            metavar="DX_M DY_M DYAW_DEG",
            help="Shift the object from its cell pose (table top x, y; yaw about its z).",
        ),
    ] = None,
    remote: Annotated[
        str, typer.Option("--remote", help="HOST:PORT of the FRI remote (the arm driver).")
    ] = "127.0.0.1:49938",
    period_ms: Annotated[
        int,
        typer.Option(
            "--period-ms", min=1, max=100, help="FRI cycle (FRIControl.src opens FRI at 2 ms)."
        ),
    ] = 2,
    can: Annotated[
        str | None,
        typer.Option(
            "--can",
            metavar="CHANNEL",
            help="Serve the board on this python-can channel, not a pty.",
        ),
    ] = None,
    interface: Annotated[
        str | None, typer.Option(help="python-can interface for --can (socketcan).")
    ] = None,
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
            help="Wait this long for an FRI answer (default one period, as the real KRC).",
        ),
    ] = None,
    lenient_quality: Annotated[
        bool,
        typer.Option(
            "--lenient-quality",
            help="Grade FRI latency and jitter leniently (up to 20 and 40 periods count as "
            "PERFECT): for tests on a loaded machine; a real KRC is strict.",
        ),
    ] = False,
    realtime_priority: Annotated[
        int | None,
        typer.Option(
            "--realtime-priority",
            min=1,
            max=99,
            help="Run the controller and physics thread under SCHED_FIFO (CAP_SYS_NICE).",
        ),
    ] = None,
    campaign: Annotated[
        str,
        typer.Option(
            help="Campaign config name or YAML file whose trial physics (time step, solver "
            "iterations) the cell runs, so that a grasp closes here as in its trials.",
        ),
    ] = "paper",
    solver_iterations: Annotated[
        int | None,
        typer.Option(
            "--solver-iterations",
            min=1,
            max=500,
            help="Override the campaign's PyBullet solver iterations (fewer are cheaper; for "
            "benchmarks: the cell then departs from the trials).",
        ),
    ] = None,
    drop: Annotated[float, typer.Option(help="Board: probability of dropping a reply.")] = 0.0,
    corrupt: Annotated[
        float, typer.Option(help="Board: probability of corrupting one reply byte.")
    ] = 0.0,
    delay_ms: Annotated[
        float, typer.Option("--delay-ms", help="Board: extra reply latency.")
    ] = 0.0,
    silent_after_s: Annotated[
        float,
        typer.Option("--silent-after-s", help="Board: stop answering after this long (0: never)."),
    ] = 0.0,
    seed: Annotated[int, typer.Option(help="Seed of the board faults and the wrench noise.")] = 0,
    duration_s: Annotated[
        float,
        typer.Option(
            "--duration-s", min=0.0, help="Stop after this long (0: until Ctrl-C or SIGTERM)."
        ),
    ] = 0.0,
    rrd: Annotated[
        Path | None, typer.Option(help="Record arm, hand, object and contacts here (rerun .rrd).")
    ] = None,
    record_hz: Annotated[
        float,
        typer.Option(
            "--record-hz", min=1.0, max=RECORD_HZ_MAX, help="Recording rate (at most 50 Hz)."
        ),
    ] = 25.0,
    as_json: Annotated[
        bool,
        typer.Option(
            "--json", help="First line: the addresses as JSON; last line: the final status."
        ),
    ] = False,
) -> None:
    """Run the twin cell: arm, SoftHand, table and OBJECT in one PyBullet world.

    The SoftHand board is emulated on a pty (or --can) with the twin hand as its motor; the
    simulated KUKA controller sends FRI packets to --remote with the twin arm as its plant.
    Drive it with `softhand hand --port PTY` and an FRI remote on --remote; Ctrl-C or SIGTERM
    stops it.

    Example: softhand twin-cell cup --json --remote 127.0.0.1:49938
    """
    import signal
    import sys
    import threading
    import time

    from descriptions.cell import load_cell
    from descriptions.objects import load_object
    from planner.campaign_config import load_campaign
    from sim_twin.cell import (
        CellSettings,
        ObjectOffset,
        TwinCell,
        WrenchEstimateSettings,
        physics_steps_per_cycle,
    )
    from softhand.cli.outputs import RRD, check_output
    from softhand_common.errors import InputError, RuntimeFailureError
    from softhand_common.quantities import (
        Angle_deg,
        Position_m,
        Probability,
        Seed,
        Timeout_s,
        Wait_s,
        check,
    )
    from softhand_hw.emulator.faults import FaultSettings

    # every option before the cell is built: a refused command starts nothing
    if interface is not None and can is None:
        raise InputError("--interface: is for a CAN channel (--can); the pty needs none")
    interface = interface or "socketcan"
    check(Probability, drop, "--drop")
    check(Probability, corrupt, "--corrupt")
    check(Wait_s, delay_ms / 1000.0, f"--delay-ms {delay_ms} ->")
    check(Wait_s, silent_after_s, "--silent-after-s")
    check(Wait_s, duration_s, "--duration-s")
    check(Seed, seed, "--seed")
    if answer_timeout_ms is not None:
        check(Timeout_s, answer_timeout_ms / 1000.0, f"--answer-timeout-ms {answer_timeout_ms} ->")
    if object_offset is not None:
        check(Position_m, object_offset[0], "--object-offset DX_M")
        check(Position_m, object_offset[1], "--object-offset DY_M")
        check(Angle_deg, object_offset[2], "--object-offset DYAW_DEG")
    if rrd is not None:
        check_output(rrd, "--rrd", (RRD,))
    remote_addr = parse_address(remote, "--remote")
    physics = load_campaign(campaign).trial_settings.timing
    if solver_iterations is not None:
        physics = physics.model_copy(update={"solver_iterations": solver_iterations})
    try:
        physics_steps_per_cycle(period_ms / 1000.0, physics.time_step_s)
    except ValueError as exc:
        raise InputError(f"--period-ms {period_ms}: {exc} (--campaign {campaign})") from None
    config = load_cell(cell)
    if start_q_rad is not None:
        config = config.model_copy(
            update={"home_q_rad": _start_q(start_q_rad, len(config.home_q_rad))}
        )
    if config.hand is None and hand is None:
        raise InputError(f"--cell {cell}: the cell names no hand (hand: null); the twin needs one")
    try:
        faults = FaultSettings(drop, corrupt, delay_ms / 1000.0, False, seed)
    except ValueError as exc:
        raise InputError(f"fault option: {exc}") from None
    offset = ObjectOffset(*object_offset) if object_offset else ObjectOffset()
    target = load_object(obj, mass_kg=mass_kg, scale=scale)
    settings = CellSettings(
        remote=remote_addr,
        period_s=period_ms / 1000.0,
        entry_cycles=entry_cycles,
        answer_timeout_s=None if answer_timeout_ms is None else answer_timeout_ms / 1000.0,
        can_channel=can,
        can_interface=interface,
        board_faults=faults,
        wrench=WrenchEstimateSettings(seed=seed),
        offset=offset,
        thresholds=_lenient() if lenient_quality else None,
        realtime_priority=realtime_priority,
        physics=physics,
    )
    hand_cfg = None
    if hand is not None:
        from sim_twin.hand_config import load_hand

        hand_cfg = load_hand(hand)
    try:
        twin = TwinCell(config, target, settings, hand=hand_cfg)
    except OSError as exc:
        raise RuntimeFailureError(f"cannot open the cell's wires: {exc}") from None
    except Exception as exc:
        if type(exc).__module__.startswith("can"):
            raise RuntimeFailureError(f"cannot open CAN channel {can!r}: {exc}") from None
        raise
    stop = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    recorder = None
    if realtime_priority is not None:
        # this (main) thread shares the GIL with the cell's threads: keep it from being
        # preempted while holding it
        from arm_driver.realtime import use_realtime_priority

        use_realtime_priority(max(1, realtime_priority - 1))
    try:
        twin.start()
        addresses = twin.addresses()
        typer.echo(json.dumps(addresses) if as_json else _words(addresses))
        sys.stdout.flush()
        if rrd is not None:
            from softhand.twin_recording import CellRecorder

            recorder = CellRecorder(twin, rrd, record_hz).start()
        if silent_after_s > 0:
            timer = threading.Timer(silent_after_s, lambda: setattr(faults, "silent", True))
            timer.daemon = True
            timer.start()
        started = time.monotonic()
        while not stop.is_set():
            if duration_s and time.monotonic() - started >= duration_s:
                break
            stop.wait(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        if recorder is not None:
            recorder.stop()
        final = twin.status() if twin.started else None
        twin.stop()
    if final is not None:
        if as_json:
            typer.echo(json.dumps(final))
        else:
            typer.echo(
                f"stopped after {final['cycles']} cycles ({final['sim_time_s']:.1f} s simulated), "
                f"real-time factor {final['real_time_factor_overall']:.3f}, "
                f"{len(final['slow_stretches'])} stretches below 0.95"
            )


def register(app: typer.Typer) -> None:
    """Add this family's commands to the ``softhand`` app."""
    app.command("twin-cell")(twin_cell)
