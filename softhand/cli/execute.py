"""``softhand execute`` and ``softhand executions list``: run a stored grasp, read the records."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Annotated, Any

import typer

from softhand_common.errors import InputError, RuntimeFailureError

DB_HELP = "grasp database (SQLite) written by `softhand plan`"
Offset3 = tuple[float, float, float]
DEFAULT_CANDIDATES = 3
"""Grasps tried in ranking order without --grasp when the planner refuses the better ones."""
TWIN_LOADED = ["--answer-timeout-ms", "250", "--lenient-quality", "--entry-cycles", "50"]
"""Twin-cell options for a loaded machine (those of the twin cell's own tests)."""
TWIN_LOADED_LINK_TIMEOUT_S = 0.5
"""FRI link timeout of the remote then: the cell may wait 250 ms for an answer before its next
packet, longer than the driver's default 0.1 s of silence."""


def _echo_json(data: Any) -> None:
    typer.echo(json.dumps(data, sort_keys=True, allow_nan=False))


def _typed_yes(what: str) -> bool:
    """Show what will happen and wait for a typed ``yes`` (anything else: no)."""
    typer.echo(f"about to {what}", err=True)
    typer.echo("type yes to go on: ", err=True, nl=False)
    line = sys.stdin.readline()
    return line.strip() == "yes"


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    from softhand import __version__

    out = {"softhand": __version__}
    for dist in ("pybullet", "pin", "ruckig", "pyserial", "python-can", "numpy"):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            out[dist] = "absent"
    return out


def _twin_truth(status: dict[str, Any]) -> dict[str, Any]:
    return {
        "held": bool(status.get("held")),
        "height_gained_m": status.get("height_gained_m"),
        "distance_from_palm_m": status.get("distance_from_palm_m"),
    }


def execute(
    object_name: Annotated[str, typer.Argument(metavar="OBJECT", help="object placed in the cell")],
    grasp: Annotated[
        int | None,
        typer.Option(
            "--grasp", metavar="TRIAL_ID", help="stored grasp (default: the best executable)"
        ),
    ] = None,
    candidates: Annotated[
        int | None,
        typer.Option(
            "--candidates",
            metavar="N",
            help="without --grasp: plan up to N executable grasps in ranking order, until the "
            f"planner accepts one (default {DEFAULT_CANDIDATES})",
        ),
    ] = None,
    db: Annotated[Path, typer.Option(help=DB_HELP)] = Path("grasps.sqlite"),
    cell: Annotated[str, typer.Option(help="cell config name or YAML file")] = "lab",
    registration: Annotated[
        Path | None,
        typer.Option(
            help="where the object was found (softhand calibrate object) instead of the cell's"
        ),
    ] = None,
    twin: Annotated[bool, typer.Option("--twin", help="execute on a twin cell")] = False,
    twin_at: Annotated[
        str | None,
        typer.Option(
            "--twin-at", metavar="STATUS_ADDR", help="a running twin cell (its status HOST:PORT)"
        ),
    ] = None,
    object_offset: Annotated[
        Offset3 | None,
        typer.Option(
            "--object-offset",
            metavar="DX_M DY_M DYAW_DEG",
            help="twin: displace the object from where the executor believes it is",
        ),
    ] = None,
    fri_link_timeout_s: Annotated[
        float | None,
        typer.Option(
            "--fri-link-timeout-s",
            min=0.01,
            max=1.0,
            help="silence of the controller that stops the run (default: the driver's 0.1 s)",
        ),
    ] = None,
    twin_loaded: Annotated[
        bool,
        typer.Option(
            "--twin-loaded",
            help="twin on a loaded machine: the cell waits 250 ms for FRI answers, grades "
            "quality leniently, enters command mode after 50 packets; the FRI link timeout is "
            "0.5 s (with --twin-at: only the link timeout)",
        ),
    ] = False,
    realtime_priority: Annotated[
        int | None,
        typer.Option(
            "--realtime-priority",
            min=2,
            max=99,
            metavar="N",
            help="SCHED_FIFO: this command's threads (the FRI loop among them) at N, a twin "
            "cell it starts at N-1 (needs CAP_SYS_NICE)",
        ),
    ] = None,
    allow_unstable: Annotated[
        bool,
        typer.Option("--allow-unstable", help="twin: execute a grasp the campaign rated unstable"),
    ] = False,
    hand: Annotated[
        str | None,
        typer.Option("--hand", help="twin: hand config to use even if the trial's differs"),
    ] = None,
    replay: Annotated[
        int | None,
        typer.Option(
            "--replay",
            metavar="EXECUTION_ID",
            help="twin: stream the arm trajectory and hand profile that execution commanded",
        ),
    ] = None,
    hand_calibration: Annotated[
        Path | None,
        typer.Option(
            "--hand-calibration",
            help="real cell: the board's hand range file (default: the one `softhand "
            "calibrate hand` stored under the board's serial)",
        ),
    ] = None,
    port: Annotated[str | None, typer.Option(help="hand board serial port")] = None,
    can: Annotated[str | None, typer.Option(help="hand board CAN channel")] = None,
    interface: Annotated[str | None, typer.Option(help="python-can interface for --can")] = None,
    fri_port: Annotated[
        int, typer.Option("--fri-port", min=0, max=65535, help="local UDP port of the FRI remote")
    ] = 49938,
    speed: Annotated[
        float | None,
        typer.Option(
            help="scale of joint velocity/acceleration/jerk limits (default 0.25 real, 1.0 twin)"
        ),
    ] = None,
    place: Annotated[
        bool, typer.Option("--place", help="after verifying: lower, open, retreat")
    ] = False,
    hold: Annotated[
        bool,
        typer.Option(
            "--hold", help="after verifying: stay holding, wait for the operator (release/Enter)"
        ),
    ] = False,
    dry_run: Annotated[
        bool, typer.Option("--dry-run", help="plan and run the pre-flight checks; nothing moves")
    ] = False,
    yes: Annotated[bool, typer.Option("--yes", help="twin only: no confirmations")] = False,
    rrd: Annotated[
        Path | None,
        typer.Option(help="rerun recording (default: executions/<id>.rrd next to the database)"),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Execute a stored grasp on the twin (--twin) or the real cell (--port or --can).

    Plans the transfer, approach and lift at the controller's period, checks limits,
    collisions and both links, opens the hand, moves, closes with the campaign's torque
    profile, lifts and verifies from the robot's own signals (held, empty, slipped,
    unknown). Every run is recorded in the database's executions table, aborted ones too.

    Example: softhand execute cup --twin --grasp 17 --json
    """
    from arm_driver.config import load_arm
    from descriptions.cell import load_cell
    from planner.grasp_db import GraspDB
    from softhand.execution.plan import (
        hand_hash_and_mesh,
        load_grasp,
        load_registration,
        object_pose_in_base,
    )
    from softhand_hw.config import load_hand_board

    links = [bool(twin or twin_at), port is not None, can is not None]
    if sum(links) != 1:
        raise InputError("choose one backend: --twin (or --twin-at), --port P, or --can C")
    backend = "twin" if links[0] else "real"
    if can is not None and interface is None:
        raise InputError("--can needs --interface (socketcan, pcan, virtual, ...)")
    if backend == "real":
        if yes:
            raise InputError("--yes: refused on the real cell; every motion is confirmed there")
        for flag, given in (
            ("--object-offset", object_offset),
            ("--allow-unstable", allow_unstable),
            ("--hand", hand),
            ("--twin-loaded", twin_loaded),
            ("--replay", replay),
        ):
            if given:
                raise InputError(f"{flag}: for the twin only (--twin)")
    elif hand_calibration is not None:
        raise InputError("--hand-calibration: for the real cell (the twin has its own range)")
    if place and hold:
        raise InputError("choose --place or --hold, not both")
    if candidates is not None:
        if candidates < 1:
            raise InputError(f"--candidates {candidates}: need at least 1 grasp")
        if grasp is not None or replay is not None:
            raise InputError("--candidates: only without --grasp and --replay")
    max_candidates = candidates or DEFAULT_CANDIDATES
    speed = speed if speed is not None else (1.0 if backend == "twin" else 0.25)
    if not 0.0 < speed <= 1.0:
        raise InputError(f"--speed {speed}: need a value in (0, 1]")
    cell_cfg = load_cell(cell)
    arm_cfg = load_arm(cell_cfg.arm)
    hand_ref = hand or cell_cfg.hand or "softhand"
    hand_cfg, hand_sha, mesh_sha, _mass = hand_hash_and_mesh(hand_ref, object_name)
    reg = (
        load_registration(registration, cell, cell_cfg, object_name, mesh_sha)
        if registration is not None
        else None
    )
    T_B_O, pose_source = object_pose_in_base(cell_cfg, object_name, reg)
    board_cfg = load_hand_board()

    def log(message: str) -> None:
        typer.echo(f"execute: {message}", err=True)

    with GraspDB(db, create=False) as store:
        replay_commands, replay_chosen_by = None, "--grasp"
        if replay is not None:
            replay_commands, grasp, replay_chosen_by = _load_replay(
                store, db, replay, object_name, grasp, list(arm_cfg.joint_names)
            )
        if grasp is None:
            from planner.executable import check_grasps

            checks = check_grasps(
                store, object_name, cell_cfg, arm_cfg, hand_sha256=hand_sha, mesh_sha256=mesh_sha
            )
            ranked = [c for c in checks if c.executable][:max_candidates]
            if not ranked:
                raise InputError(
                    f"{db}: no executable grasp of {object_name!r} in cell "
                    f"{cell_cfg.name} (see softhand grasps list {object_name} "
                    "--executable)"
                )
            chosen_by = {c.trial_id: _ranked_chosen_by(k, c.score) for k, c in enumerate(ranked)}
            trial_ids = [c.trial_id for c in ranked]
            log(f"chose trial {trial_ids[0]}: {chosen_by[trial_ids[0]]}")
            if len(trial_ids) > 1:
                log(f"if the planner refuses it: trials {', '.join(map(str, trial_ids[1:]))}")
        else:
            trial_ids = [grasp]
            chosen_by = {grasp: replay_chosen_by}
        grasps = [
            load_grasp(
                store,
                trial_id,
                object_name,
                current_hand_sha256=hand_sha,
                current_mesh_sha256=mesh_sha,
                twin=backend == "twin",
                allow_unstable=allow_unstable,
                hand_file=hand,
            )
            for trial_id in trial_ids
        ]
        loaded = grasps[0]
        overrides = dict(loaded.overrides)
        if object_offset is not None:
            overrides["object_offset"] = list(object_offset)
        overrides["speed"] = speed
        if twin_loaded:
            overrides["twin_loaded"] = True
        if dry_run:
            overrides["dry_run"] = True
        if reg is not None:
            overrides["registration"] = str(registration)
        if replay is not None:
            overrides["replay_of"] = replay
        if realtime_priority is not None:
            overrides["realtime_priority"] = realtime_priority

        run = dict(
            store=store,
            cell=cell,
            cell_cfg=cell_cfg,
            arm_cfg=arm_cfg,
            hand_cfg=hand_cfg,
            T_B_O=T_B_O,
            board_cfg=board_cfg,
            log=log,
            speed=speed,
            place=place,
            hold=hold,
            rrd=rrd,
            db=db,
            chosen_by=chosen_by,
            pose_source=pose_source,
            object_name=object_name,
            interface=interface,
            twin_extra=(TWIN_LOADED if twin_loaded else [])
            + (["--hand", hand] if hand else [])
            + (["--realtime-priority", str(realtime_priority - 1)] if realtime_priority else [])
            + (_start_at(replay_commands) if replay_commands is not None else []),
            replay=replay_commands,
            hand_calibration=hand_calibration,
            link_timeout_s=fri_link_timeout_s
            or (TWIN_LOADED_LINK_TIMEOUT_S if twin_loaded else None),
            realtime_priority=realtime_priority,
        )
        if realtime_priority is not None:
            _use_realtime_priority(realtime_priority, log)
        data, result = _run_once(
            **run,
            grasps=grasps,
            backend=backend,
            fri_port=fri_port,
            twin_at=twin_at,
            port=port,
            can=can,
            object_offset=object_offset,
            dry_run=dry_run,
            overrides=overrides,
        )
        if dry_run and backend == "real" and result.outcome != "aborted":
            log("pre-flight passed on the real cell; replaying the whole run on a twin cell")
            try:
                executed = next(g for g in grasps if g.trial.id == data["trial_id"])
                replay, replay_result = _run_once(
                    **run,
                    grasps=[executed],
                    backend="twin",
                    fri_port=0,
                    twin_at=None,
                    port=None,
                    can=None,
                    object_offset=None,
                    dry_run=False,
                    overrides={**overrides, "dry_run_replay_of": data["execution_id"]},
                )
            except RuntimeFailureError as exc:  # no twin cell: the real pre-flight still stands
                replay, replay_result = {"error": str(exc)}, None
                result.exit_code = 1
            data["twin_replay"] = replay
            if replay_result is not None and replay_result.exit_code:
                result = replay_result
    if as_json:
        _echo_json(data)
    else:
        line = (
            f"execution {data['execution_id']} of trial {data['trial_id']} on the {backend}: "
            f"{result.outcome}"
        )
        if result.reason:
            line += f" ({result.reason})"
        typer.echo(line)
        if data.get("twin_truth") is not None:
            typer.echo(
                f"twin truth: held {data['twin_truth']['held']}, height gained "
                f"{data['twin_truth']['height_gained_m']}"
            )
    if result.exit_code:
        if result.outcome == "aborted" and not as_json:
            typer.echo(f"softhand: aborted in phase {result.phase}: {result.reason}", err=True)
        raise typer.Exit(result.exit_code)


def _ranked_chosen_by(rank: int, score: float) -> str:
    """``chosen_by`` of the executable grasp at ``rank`` (0: the best) of the ranking."""
    if rank == 0:
        return f"best executable (score {score:.2f})"
    return (
        f"executable number {rank + 1} (score {score:.2f}), the planner refused the "
        f"{rank} ranked before it"
    )


def _use_realtime_priority(priority: int, log) -> None:
    """This thread (and the threads it starts) under SCHED_FIFO at the FRI loop's priority:
    they share the interpreter with the loop, and one preempted while holding it (by a twin
    cell's physics, say) would stall the loop."""
    from arm_driver.realtime import use_realtime_priority

    took, why = use_realtime_priority(priority)
    if not took:
        log(f"--realtime-priority: not applied ({why}); running at normal priority")


def _run_once(
    *,
    store,
    grasps,
    cell,
    cell_cfg,
    arm_cfg,
    hand_cfg,
    T_B_O,
    board_cfg,
    log,
    speed,
    place,
    hold,
    rrd,
    db,
    chosen_by,
    pose_source,
    object_name,
    interface,
    backend,
    fri_port,
    twin_at,
    port,
    can,
    object_offset,
    dry_run,
    overrides,
    twin_extra,
    link_timeout_s,
    replay=None,
    hand_calibration=None,
    realtime_priority=None,
):
    """Open the links of one backend, run the executor, store the row; (JSON object, result).

    ``grasps``: the grasp to plan, then those to plan in turn if the planner refuses it;
    ``chosen_by`` says, per trial id, how each was chosen.
    """
    loaded = grasps[0]
    from arm_driver.client import Arm, ClientSettings
    from softhand.execution.backends import TwinCellProcess, query_status
    from softhand.execution.runner import Executor, ExecutorSettings
    from softhand.stop_signals import StopRequest
    from softhand_hw.client import SoftHandClient

    fields = {}
    if link_timeout_s is not None:
        fields["link_timeout_s"] = link_timeout_s
    if realtime_priority is not None:
        fields["realtime_priority"] = realtime_priority
    client = ClientSettings(**fields) if fields else None
    arm = Arm(port=fri_port, arm=arm_cfg, settings=client)
    twin_proc = None
    board = None
    status_addr = None
    try:
        arm.bind()
        if backend == "twin":
            if twin_at is not None:
                addresses = query_status(twin_at).get("addresses", {})
                status_addr = twin_at
            else:
                log("starting the twin cell")
                twin_proc = TwinCellProcess(
                    object_name,
                    ("127.0.0.1", arm.address[1]),
                    cell=cell,
                    object_offset=object_offset,
                    extra=twin_extra,
                )
                addresses = twin_proc.addresses
                status_addr = addresses.get("status")
            if addresses.get("hand_port"):
                board = SoftHandClient.serial(
                    addresses["hand_port"],
                    board_cfg.device_id,
                    timeout_s=board_cfg.timeout_s,
                    attempts=board_cfg.attempts,
                )
            else:
                board = SoftHandClient.can(
                    addresses["can_channel"],
                    interface or "socketcan",
                    board_cfg.device_id,
                    timeout_s=board_cfg.timeout_s,
                    attempts=board_cfg.attempts,
                )
        elif port is not None:
            board = SoftHandClient.serial(
                port,
                board_cfg.device_id,
                timeout_s=board_cfg.timeout_s,
                attempts=board_cfg.attempts,
            )
        else:
            board = SoftHandClient.can(
                can,
                interface,
                board_cfg.device_id,
                timeout_s=board_cfg.timeout_s,
                attempts=board_cfg.attempts,
            )
        calibration = _hand_calibration(board, backend, port, can, interface, hand_calibration)
        arm.connect(timeout_s=10.0)
        execution_id = store.add_execution(
            loaded.trial.id,
            backend=backend,
            cell=cell_cfg.name,
            outcome="running",
            log_file=None,
            versions=_versions(),
            calibration="twin board" if calibration is None else calibration[2],
            overrides=overrides,
        )
        rrd_path = rrd or (db.absolute().parent / "executions" / f"{execution_id}.rrd")
        rrd_path.parent.mkdir(parents=True, exist_ok=True)
        store.set_execution_log_file(execution_id, str(rrd_path))
        from softhand.execution.recording import ExecutionRecording

        recording = ExecutionRecording(rrd_path, backend, list(arm_cfg.joint_names))
        stop = StopRequest()
        settings = ExecutorSettings(
            backend=backend,
            speed=speed,
            end="place" if place else ("hold" if hold else None),
            hand_calibration=None if calibration is None else calibration[1],
            hand_calibration_source=None if calibration is None else calibration[2],
            watchdog_s=board_cfg.watchdog_s,
            dry_run=dry_run,
        )
        executor = Executor(
            loaded,
            cell_cfg,
            hand_cfg,
            T_B_O,
            board,
            arm,
            settings,
            confirm=None if backend == "twin" else _typed_yes,
            recording=recording,
            log=log,
            stop=stop,
            replay=replay,
            fallbacks=grasps[1:],
        )
        with stop.handling():  # Ctrl-C and SIGTERM: softhand.stop_signals
            result = executor.run()
        executed = executor.grasp  # a fallback when the planner refused the ones before it
        data: dict[str, Any] = {
            "execution_id": execution_id,
            "trial_id": executed.trial.id,
            "backend": backend,
            "object": object_name,
            "chosen_by": chosen_by[executed.trial.id],
            "outcome": result.outcome,
            "signals": result.signals,
            "phases": result.phases,
            "fri_perfect_share": result.fri_perfect_share,
            "overrides": overrides,
            "object_pose_from": pose_source,
            "hand_range": result.hand_range,
            "plan": {
                k: result.plan_summary.get(k)
                for k in (
                    "duration_s",
                    "period_s",
                    "speed",
                    "peak_joint_speed_rad_s",
                    "checks",
                    "failed_attempts",
                    "refused_candidates",
                )
            },
            "rrd": str(rrd_path),
            "campaign_verdict": executed.trial.verdict,
        }
        if result.outcome == "aborted":
            data["phase"], data["reason"] = result.phase, result.reason
        else:
            data["reason"] = result.reason
        store.finish_execution(
            execution_id,
            outcome=result.outcome,
            phase=result.phase,
            reason=result.reason,
            signals=result.signals,
            phases=result.phases,
            fri_perfect_share=result.fri_perfect_share,
            result=data,
            calibration=result.hand_range.get("source"),
            trial_id=executed.trial.id,
        )
        if executor.commands is not None:
            store.set_execution_commands(execution_id, executor.commands)
        recording.result(time.monotonic() - executor.t0, data)
        # only now, with the verifier's outcome stored, look at what really happened
        if backend == "twin":
            truth = None
            try:
                truth = _twin_truth(query_status(status_addr)) if status_addr else None
            except (OSError, ValueError) as exc:
                log(f"twin status unavailable: {exc}")
            data["twin_truth"] = truth
            store.set_twin_truth(execution_id, truth)
            if truth is not None:
                recording.twin_truth(
                    time.monotonic() - executor.t0,
                    query_status(status_addr) if status_addr else {},
                )
        replay = "dry_run_replay_of" in overrides  # a dry run's replay holds nothing real
        if hold and not dry_run and not replay and result.outcome != "aborted":
            data["after_hold"], interrupted_code = _wait_for_operator(
                board, int(result.hand_range.get("open_ticks", 0)), log
            )
            store.set_execution_result(execution_id, data)
            if interrupted_code and not result.exit_code:
                result.exit_code = interrupted_code
        recording.close()
    finally:
        if board is not None:
            board.close()
        arm.close()
        if twin_proc is not None:
            twin_proc.stop()
    return data, result


def _start_at(commands) -> list[str]:
    """Twin-cell options that start its arm where the replayed run started."""
    first = commands.segments["transfer"][0]
    return ["--start-q-rad", ",".join(repr(float(v)) for v in first)]


def _load_replay(store, db: Path, replay: int, object_name: str, grasp, joint_names):
    """The stored commands of execution ``replay``, its trial and how it was chosen."""
    from softhand.execution.replay import ReplayCommands

    row = store.execution(replay)
    if row is None:
        raise InputError(f"{db}: --replay: no execution with id {replay}")
    if row["object"] != object_name:
        raise InputError(f"{db}: --replay {replay}: is an execution of {row['object']!r}")
    if grasp is not None and grasp != row["trial_id"]:
        raise InputError(f"--grasp {grasp}: execution {replay} ran trial {row['trial_id']}")
    record = store.execution_commands(replay)
    if record is None:
        raise InputError(
            f"{db}: --replay {replay}: the execution stored no commands (it ended before its "
            "pre-flight, or was recorded by an older softhand)"
        )
    commands = ReplayCommands.from_record(replay, record, joint_names)
    return commands, row["trial_id"], f"--replay {replay}"


def _wait_for_operator(board, open_ticks: int, log) -> tuple[str, int]:
    """``--hold``: the hand keeps the object until the operator says what to do.

    A typed ``release`` opens the hand (position mode, the open end); an empty line, the end
    of stdin, Ctrl-C or SIGTERM leave it holding. The board's watchdog is already off (the
    executor's last act), so the board keeps its last command when this process ends. Returns
    what the hand does now (``released`` or ``holding``) and the exit code of the signal that
    ended the wait (130 Ctrl-C, 143 SIGTERM; 0 without one).
    """
    from softhand.cli.interrupts import Terminated
    from softhand_hw.protocol import ControlMode

    try:  # the prompt too: a signal sent once it is seen may arrive before the read
        typer.echo(
            "holding: type release (and Enter) to open the hand, Enter alone to leave it holding",
            err=True,
        )
        line = sys.stdin.readline()
    except KeyboardInterrupt:
        log("Ctrl-C: the hand keeps holding")
        return "holding", 130
    except Terminated:
        log("SIGTERM: the hand keeps holding")
        return "holding", 143
    if line.strip() == "release":
        board.set_control_mode(ControlMode.POSITION)
        board.set_position(open_ticks)
        log("released: the hand opens (the object is no longer held)")
        return "released", 0
    log("the hand keeps holding (board watchdog off)")
    return "holding", 0


def _hand_calibration(board, backend, port, can, interface, path):
    """The real board's hand range calibration: (file, calibration, what the row records);
    None on the twin. No file, or another board's: ``InputError`` (exit 2) naming the
    command that makes one."""
    if backend == "twin":
        return None
    from calibration.hand_range import CALIBRATE_COMMAND, find_calibration
    from softhand_common.loading import file_sha256

    link = f"--port {port}" if port is not None else f"--can {can} --interface {interface}"
    found, calib = find_calibration(board, path, how_to_make=f"{CALIBRATE_COMMAND} {link}")
    source = (
        f"hand calibration {found} (board {calib.board.id}, serial {calib.board.serial}, "
        f"measured {calib.measured_at}, sha256 {file_sha256(found)[:12]})"
    )
    return found, calib, source


def executions_list(
    db: Annotated[Path, typer.Option(help=DB_HELP)] = Path("grasps.sqlite"),
    object_name: Annotated[str | None, typer.Option("--object", help="only this object")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print a JSON list")] = False,
) -> None:
    """List the stored executions: trial, backend, outcome, phase and reason.

    Example: softhand executions list --json
    """
    from planner.grasp_db import GraspDB

    with GraspDB(db, read_only=True) as store:
        rows = store.executions(object_name)
    if as_json:
        _echo_json(rows)
        return
    if not rows:
        typer.echo("no execution stored")
        return
    typer.echo(
        f"{'id':>4}  {'trial':>6}  {'object':<9} {'backend':<7} {'outcome':<8} {'truth':<6} reason"
    )
    for r in rows:
        truth = "-" if r["twin_truth"] is None else ("held" if r["twin_truth"]["held"] else "lost")
        reason = r["reason"] or ""
        if r["outcome"] == "aborted" and r["phase"]:
            reason = f"[{r['phase']}] {reason}"
        typer.echo(
            f"{r['execution_id']:>4}  {r['trial_id']:>6}  {r['object']:<9} "
            f"{r['backend']:<7} {r['outcome']:<8} {truth:<6} {reason[:90]}"
        )


def register(app: typer.Typer) -> None:
    """Add ``execute`` and ``executions list`` to the ``softhand`` app."""
    app.command("execute")(execute)
    executions = typer.Typer(help="Stored executions.", no_args_is_help=True)
    executions.command("list")(executions_list)
    app.add_typer(executions, name="executions")
