"""``softhand plan``, ``report`` and ``grasps list``: campaigns and their results."""

from __future__ import annotations

import contextlib
import json
import shlex
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from softhand_common.errors import InputError, RuntimeFailureError

if TYPE_CHECKING:
    from softhand.stop_signals import StopRequest

DB_HELP = "grasp database file (SQLite)"
DEFAULT_DB = "grasps.sqlite"
LOCK_WAIT_S = 10.0
"""How long a command waits for another process's SQLite lock before it fails (exit 1)."""


def _echo_json(data: Any) -> None:
    typer.echo(json.dumps(data, indent=2, sort_keys=True, allow_nan=False))


def plan(
    ctx: typer.Context,
    object_ref: Annotated[str, typer.Argument(metavar="OBJECT", help="preset name or mesh file")],
    campaign: Annotated[str, typer.Option(help="campaign preset name or YAML path")] = "quick",
    seed: Annotated[int | None, typer.Option(help="override the campaign's seed")] = None,
    strategy: Annotated[
        str | None, typer.Option(help="pose strategy: paper (surface) or sphere (baseline)")
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option(help="local worker processes (default: all cores; 0: in this process)"),
    ] = None,
    dask: Annotated[
        str | None, typer.Option(help="run on a Dask cluster at tcp://HOST:PORT instead")
    ] = None,
    db: Annotated[Path, typer.Option(help=DB_HELP)] = Path(DEFAULT_DB),
    hand: Annotated[str, typer.Option(help="hand model preset name or YAML path")] = "softhand",
    mass_kg: Annotated[
        float | None, typer.Option("--mass-kg", help="object mass (required for mesh files)")
    ] = None,
    scale: Annotated[float, typer.Option(help="scale factor of a mesh file")] = 1.0,
    first_stage_only: Annotated[
        bool, typer.Option("--first-stage-only", help="stop after stage 1 (clouds later)")
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print the summary as JSON")] = False,
) -> None:
    """Run, or resume, a grasp-affordance campaign and print its Tables I and II.

    Stage 1 tries the palm at the campaign's sampled points and rolls; stage 2 searches a cloud
    around every stage-1 point that gave a stable grasp. Every trial is committed to the
    database as it finishes: run the same command again to continue an interrupted campaign.

    Example: softhand plan cup --campaign quick --workers 2
    """
    from planner.campaign import StopFlag, run_campaign
    from planner.campaign_executors import make_executor
    from planner.campaign_setup import prepare_campaign
    from planner.campaign_worker import engine_versions, pybullet_trial_runner
    from planner.grasp_db import (
        GraspDB,
        SchemaVersionError,
        campaign_lock,
        check_database_path,
    )
    from planner.report import campaign_reports, format_tables, report_json
    from softhand.cli.progress import TerminalProgress, signals_stop

    # Every input, the database file and the executor are checked before the first write:
    # a refused command leaves no campaign row, no points and no new file behind.
    if strategy is not None and strategy not in ("paper", "surface", "sphere"):
        raise InputError(f"--strategy {strategy!r}: choose paper or sphere")
    if workers is not None and dask is not None:
        raise InputError("--workers and --dask: give one (a Dask run uses the cluster's workers)")
    if workers is not None and workers < 0:
        raise InputError(f"--workers {workers}: need 1 or more (0 runs in this process)")
    if seed is not None:
        _check_seed(seed, "--seed")
    check_database_path(db)
    if db.exists() and db.stat().st_size:  # foreign, damaged or newer: refused before any work
        try:
            GraspDB(db, read_only=True, timeout_s=LOCK_WAIT_S).close()
        except SchemaVersionError as exc:
            if exc.found > exc.expected:
                raise  # an older schema is migrated when the campaign opens it for writing
    with contextlib.ExitStack() as stack:
        lock = stack.enter_context(campaign_lock(db))
        inputs = prepare_campaign(
            object_ref,
            campaign_ref=campaign,
            seed=seed,
            strategy=strategy,
            hand_ref=hand,
            mass_kg=mass_kg,
            scale=scale,
            trial_factory=getattr(ctx.obj, "trial_factory", None) or pybullet_trial_runner,
        )
        _check_seed(inputs.seed, f"{campaign}: seed")
        executor = make_executor(workers, dask)
        stack.callback(executor.close)
        store = stack.enter_context(GraspDB(db, timeout_s=LOCK_WAIT_S))
        row, created = store.open_campaign(
            inputs.object_record,
            inputs.hand_record,
            name=inputs.name,
            strategy=inputs.strategy,
            seed=inputs.seed,
            params=inputs.params,
            versions=engine_versions(),
        )
        lock.set_campaign(row.id, inputs.object_record.name)
        store.store_points(row.id, inputs.geometry.points_m, inputs.geometry.normals)
        progress = TerminalProgress(f"plan {inputs.object_record.name}")
        if not created:
            progress.message(
                f"resuming campaign {row.id}: {store.count_trials(row.id)} trials already stored"
            )
        progress.message(f"campaign {row.id} on {executor.describe()}, database {db}")
        stop = StopFlag()
        with signals_stop(stop) as signals:  # Ctrl-C and SIGTERM, as in softhand execute
            stop.on_request = lambda: progress.message(_stopping_line(signals))
            try:
                summary = run_campaign(
                    store,
                    row.id,
                    inputs.geometry,
                    inputs.spec,
                    executor,
                    progress=progress,
                    stop=stop,
                    first_stage_only=first_stage_only,
                )
            except KeyboardInterrupt:  # the second signal: stop now, keep what is stored
                executor.abort()
                typer.echo(_aborted_line(signals, store.count_trials(row.id), db), err=True)
                raise typer.Exit(signals.exit_code()) from None
        errors = store.count_errors(row.id)
        reports = [
            r for r in campaign_reports(store, inputs.object_record.name) if r.campaign.id == row.id
        ]
        if as_json:
            data = summary.to_json()
            data["errors"] = errors
            data["complete"] = data["complete"] and errors == 0
            sampling = inputs.sampling.to_json() if inputs.sampling is not None else None
            _echo_json({"summary": data, **report_json(reports), "sampling": sampling})
        else:
            typer.echo(format_tables(reports))
            if inputs.sampling is not None:
                typer.echo(inputs.sampling.describe())
            again = [
                object_ref,
                *(["--mass-kg", str(mass_kg)] if mass_kg is not None else []),
                *(["--scale", str(scale)] if scale != 1.0 else []),
            ]
            typer.echo(where_it_went(db, row.id, inputs.object_record.name, inputs.name, again))
        if summary.interrupted:
            why = "terminated (SIGTERM)" if signals.terminated else "interrupted"
            typer.echo(
                f"{why}: {summary.trials_total} trials stored in {db}; "
                f"run {_resume_command()} to resume",
                err=True,
            )
            raise typer.Exit(signals.exit_code())
        if errors:
            (first,) = store.trials(row.id, verdict="error")[:1]
            raise CampaignTrialsFailedError(
                f"{db}: campaign {row.id} is not complete: {errors} trial(s) ended in error "
                f"(trial {first.id}, {first.task_key}: {first.reason or 'no reason given'})"
            )


def _resume_command() -> str:
    """The command line that resumes this campaign, as the user typed it."""
    if sys.argv[1:2] == ["plan"]:
        return shlex.join(["softhand", *sys.argv[1:]])
    return "the same softhand plan command"


def _stopping_line(signals: StopRequest) -> str:
    """What the first signal prints: the campaign stops after the running trials."""
    if signals.terminated:
        return (
            "terminated (SIGTERM): stopping after the running trials "
            "(SIGTERM or Ctrl-C again to abort at once)"
        )
    return "stopping after the running trials (Ctrl-C again to abort at once)"


def _aborted_line(signals: StopRequest, stored: int, db: Path) -> str:
    """What the second signal prints: stopped at once, the stored trials kept."""
    if signals.first == signals.second == signal.SIGINT:
        return f"aborted: {stored} trials stored in {db}; run the same command again to resume"
    return (
        f"aborted ({signals.signals()}): {stored} trials stored in {db}; "
        f"run {_resume_command()} to resume"
    )


def _check_seed(seed: int, where: str) -> None:
    from planner.grasp_db import SEED_MAX

    if not 0 <= seed <= SEED_MAX:
        raise InputError(f"{where} {seed}: need an integer from 0 to {SEED_MAX}")


class CampaignTrialsFailedError(RuntimeFailureError):
    """Some trials of the campaign ended in ``error``: the simulation itself failed."""


def where_it_went(
    db: Path, campaign_id: int, object_name: str, campaign_name: str, object_args: list[str]
) -> str:
    """Two or three lines after the tables: where the result is and what to run next."""
    q_db, q_obj = shlex.quote(str(db)), shlex.quote(object_name)
    lines = [
        f"stored in {db} as campaign {campaign_id}; the grasps, best first: softhand grasps "
        f"list {q_obj} --db {q_db}",
        f"tables again, with a picture: softhand report --db {q_db} --campaign-id "
        f"{campaign_id} --figure {shlex.quote(object_name + '.png')}",
    ]
    if campaign_name != "paper":
        lines.append(
            f"the paper's campaign (50 points x 8 rolls, every surface point): "
            f"softhand plan {shlex.join(object_args)} --campaign paper --db {q_db}"
        )
    return "\n".join(lines)


def report(
    db: Annotated[Path, typer.Option(help=DB_HELP)] = Path(DEFAULT_DB),
    object_name: Annotated[
        str | None, typer.Option("--object", help="only this object's campaigns")
    ] = None,
    campaign_id: Annotated[
        int | None, typer.Option("--campaign-id", help="only this campaign (ids: see the legend)")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the numbers as JSON")] = False,
    figure: Annotated[
        Path | None,
        typer.Option(help="write a Fig. 9 style picture of one campaign (.png, .pdf or .svg)"),
    ] = None,
    rrd: Annotated[
        Path | None, typer.Option(help="write the palm poses as a rerun recording (.rrd)")
    ] = None,
) -> None:
    """Print Table I (postures, points, clouds, best cloud) and Table II (CQ, CI, NF).

    --figure draws the latest campaign of the object (name it with --object when the
    database holds several objects, or pick one campaign with --campaign-id).

    Example: softhand report --object cup --figure cup.png --rrd cup.rrd
    """
    from planner.grasp_db import GraspDB
    from planner.report import (
        ReportError,
        campaign_reports,
        format_tables,
        report_json,
        write_figure,
        write_rrd,
    )
    from softhand.cli.outputs import FIGURE_KINDS, RRD, check_distinct, check_output

    check_distinct({"--figure": figure, "--rrd": rrd})
    if figure is not None:
        check_output(figure, "--figure", FIGURE_KINDS, inputs=[db])
    if rrd is not None:
        check_output(rrd, "--rrd", (RRD,), inputs=[db])
    with GraspDB(db, read_only=True, timeout_s=LOCK_WAIT_S) as store:
        reports = campaign_reports(store, object_name)
        if campaign_id is not None:
            reports = [r for r in reports if r.campaign.id == campaign_id]
            if not reports:
                known = ", ".join(str(c.id) for c in store.campaigns(object_name))
                raise ReportError(f"{db}: no campaign {campaign_id} (campaigns: {known})")
        if figure is not None:
            names = {r.campaign.object_name for r in reports}
            if len(names) > 1:
                raise ReportError(
                    f"--figure: the database holds {len(names)} objects "
                    f"({', '.join(sorted(names))}): choose one with --object"
                )
            write_figure(store, reports[-1].campaign, figure)
        if rrd is not None:
            write_rrd(store, [r.campaign for r in reports], rrd)
        if as_json:
            data = report_json(reports)
            if figure is not None:
                data["figure"] = str(figure)
            if rrd is not None:
                data["rrd"] = str(rrd)
            _echo_json(data)
        else:
            typer.echo(format_tables(reports))
            if figure is not None:
                typer.echo(f"figure: {figure}")
            if rrd is not None:
                typer.echo(f"rerun recording: {rrd} (open with: rerun {rrd})")


def grasps_list(
    object_name: Annotated[str, typer.Argument(metavar="OBJECT", help="object name")],
    top: Annotated[int | None, typer.Option(help="show only the best K grasps")] = None,
    db: Annotated[Path, typer.Option(help=DB_HELP)] = Path(DEFAULT_DB),
    executable: Annotated[
        bool,
        typer.Option(
            "--executable", help="check each grasp against the cell's table, reach and sweep"
        ),
    ] = False,
    cell: Annotated[str, typer.Option(help="cell config for --executable")] = "lab",
    as_json: Annotated[bool, typer.Option("--json", help="print the grasps as JSON")] = False,
) -> None:
    """List the stable grasps of an object: palm pose, CI, NF and cloud, best first.

    Best first means: grasps from the cloud with the most stable grasps (a robust region of
    palm poses), then the lowest net force (the gentlest grasp).

    With --executable: the grasps a table allows (palm pose, approach and closed-hand sweep
    clear the table, IK reaches them) first, ranked by their robustness score (docs/
    execution.md), then the others with the reason; stale grasps (hand or mesh changed) say so.

    Example: softhand grasps list cup --top 5 --json
    """
    from planner.grasp_db import GraspDB
    from planner.report import ranked_grasps

    if top is not None and top < 1:
        raise InputError(f"--top {top}: need at least 1")
    if executable:
        _executable_list(object_name, top, db, cell, as_json)
        return
    with GraspDB(db, read_only=True, timeout_s=LOCK_WAIT_S) as store:
        grasps = ranked_grasps(store, object_name)
    if top is not None:
        grasps = grasps[:top]
    if as_json:
        _echo_json({"object": object_name, "grasps": grasps})
        return
    if not grasps:
        typer.echo(f"{object_name}: no stable grasp stored")
        return
    typer.echo(
        f"{'trial':>6}  {'campaign':>8}  {'cloud':>5}  {'in cloud':>8}  {'CI %':>5}  "
        f"{'NF N':>6}  palm position in O (m)      palm normal"
    )
    for g in grasps:
        T = g["T_O_P"]
        pos = " ".join(f"{T[i][3]:+.4f}" for i in range(3))
        normal = " ".join(f"{T[i][2]:+.2f}" for i in range(3))
        ci = "-" if g["closure_index_pct"] is None else f"{g['closure_index_pct']:.1f}"
        nf = "-" if g["net_force_N"] is None else f"{g['net_force_N']:.1f}"
        typer.echo(
            f"{g['trial_id']:>6}  {g['campaign_id']:>8}  {g['cloud']:>5}  "
            f"{g['cloud_stable']:>8}  {ci:>5}  {nf:>6}  {pos}  {normal}"
        )


def grasps_salvage(
    damaged: Annotated[Path, typer.Argument(metavar="DAMAGED", help="the damaged database")],
    to: Annotated[Path, typer.Option("--to", help="the new database to write (must not exist)")],
    as_json: Annotated[bool, typer.Option("--json", help="print the row counts as JSON")] = False,
) -> None:
    """Copy every readable row of a damaged grasp database into a new file.

    The damaged file is only read. Rows keep their ids; every campaign is marked incomplete,
    so the same softhand plan command with --db NEW re-runs just the trials that were lost.

    Example: softhand grasps salvage grasps.sqlite --to salvaged.sqlite
    """
    from planner.grasp_db import salvage
    from softhand.cli.outputs import check_distinct

    check_distinct({"DAMAGED": damaged, "--to": to})
    counts = salvage(damaged, to)
    if as_json:
        _echo_json({"source": str(damaged), "target": str(to), "tables": counts})
        return
    for table, c in counts.items():
        typer.echo(f"{table:>16}: {c['kept']} rows kept, {c['lost']} lost")
    typer.echo(f"salvaged into {to}; resume its campaigns with softhand plan ... --db {to}")


def _executable_list(object_name: str, top: int | None, db: Path, cell: str, as_json: bool) -> None:
    from arm_driver.config import load_arm
    from descriptions.cell import load_cell
    from descriptions.objects import load_object
    from planner.campaign_setup import hand_record
    from planner.executable import check_grasps
    from planner.grasp_db import GraspDB

    cell_cfg = load_cell(cell)
    if object_name not in cell_cfg.objects:
        known = ", ".join(sorted(cell_cfg.objects)) or "none"
        raise InputError(
            f"{cell}: objects: {object_name!r} is not placed in this cell (placed: {known})"
        )
    hand_sha = hand_record(cell_cfg.hand).sha256 if cell_cfg.hand else None
    mesh_sha = load_object(object_name, decompose_convex=False).mesh_sha256
    with GraspDB(db, read_only=True, timeout_s=LOCK_WAIT_S) as store:
        checks = check_grasps(
            store,
            object_name,
            cell_cfg,
            load_arm(cell_cfg.arm),
            hand_sha256=hand_sha,
            mesh_sha256=mesh_sha,
        )
    if top is not None:
        checks = checks[:top]
    if as_json:
        _echo_json([c.to_json() for c in checks])
        return
    if not checks:
        typer.echo(f"{object_name}: no stable grasp stored")
        return
    typer.echo(f"{'trial':>6}  {'exec':>4}  {'score':>5}  {'nbrs':>4}  reason")
    for c in checks:
        typer.echo(
            f"{c.trial_id:>6}  {'yes' if c.executable else 'no':>4}  {c.score:5.2f}  "
            f"{c.neighbours:>4}  {c.reason or ''}"
        )


def _help(command: Any) -> str:
    """The docstring with each paragraph on one line, so the terminal's width wraps it."""
    import inspect

    paragraphs = inspect.cleandoc(command.__doc__ or "").split("\n\n")
    return "\n\n".join(" ".join(p.split()) for p in paragraphs)


def register(app: typer.Typer) -> None:
    """Add ``plan``, ``report``, ``grasps list`` and ``grasps salvage`` to the app."""
    app.command("plan", help=_help(plan))(plan)
    app.command("report", help=_help(report))(report)
    grasps = typer.Typer(help="Stored grasps.", no_args_is_help=True)
    grasps.command("list", help=_help(grasps_list))(grasps_list)
    grasps.command("salvage", help=_help(grasps_salvage))(grasps_salvage)
    app.add_typer(grasps, name="grasps")
