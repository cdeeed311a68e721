"""``softhand plan / report / grasps list`` end to end on the cheap trial: JSON, resume after
SIGKILL, Ctrl-C and SIGTERM, identity rules, pictures, and exit codes for bad input."""

from __future__ import annotations

import json
import os
import shlex
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from campaign_fakes import fake_factory, fake_verdict

from planner.campaign_setup import prepare_campaign
from softhand.cli import main

HERE = Path(__file__).resolve().parent
FAKE_SOFTHAND = [sys.executable, str(HERE / "fake_softhand.py")]  # softhand, stand-in trial

TINY = """\
name: tiny
seed: 3
strategy: surface
n_rolls: 4
surface:
  n_points: {n_points}
  pool_points: 100
cloud:
  neighbours: 6
  size: 2
"""


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY.format(n_points=10))
    return path


@pytest.fixture
def fake_env(monkeypatch) -> dict[str, str]:
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]))
    return dict(os.environ)


def run_json(capsys, *argv: str) -> dict:
    capsys.readouterr()
    code = main(list(argv), trial_factory=fake_factory)
    out = capsys.readouterr().out
    assert code == 0, out
    return json.loads(out)


def expected_trial_count(campaign: Path) -> int:
    """Stage 1 plus every cloud of a stage-1 point with a stable fake verdict, by hand."""
    g = prepare_campaign("cup", campaign_ref=campaign).geometry
    centers = [p for p in g.stage1_points if any(fake_verdict(T) == "stable" for T in g.poses(p))]
    return len(g.stage1_points) * 4 + len(centers) * 2 * 4


def db_rows(path: Path) -> dict[str, tuple]:
    conn = sqlite3.connect(path)
    try:
        rows = conn.execute(
            "SELECT task_key, id, T_O_P_json, verdict, closure_index_pct, net_force_N FROM trials"
        ).fetchall()
    finally:
        conn.close()
    return {r[0]: r[1:] for r in rows}


def check_rows_complete(path: Path) -> int:
    conn = sqlite3.connect(path)
    try:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        n, distinct = conn.execute(
            "SELECT COUNT(*), COUNT(DISTINCT task_key) FROM trials"
        ).fetchone()
        assert n == distinct
        for pose, verdict, ci, worker, finished in conn.execute(
            "SELECT T_O_P_json, verdict, closure_index_pct, worker, finished_at FROM trials"
        ):
            matrix = json.loads(pose)
            assert len(matrix) == 4 and all(len(r) == 4 for r in matrix)
            assert verdict in ("stable", "unstable", "infeasible", "error")
            assert (ci is None) == (verdict == "infeasible")
            assert worker and finished > 0
        return n
    finally:
        conn.close()


def count_rows(path: Path) -> int:
    if not path.exists():
        return 0
    try:
        conn = sqlite3.connect(path, timeout=1.0)
        try:
            return conn.execute("SELECT COUNT(*) FROM trials").fetchone()[0]
        finally:
            conn.close()
    except sqlite3.OperationalError:
        return 0


def start_plan(env: dict[str, str], db: Path, campaign: Path, sleep_s: float) -> subprocess.Popen:
    env = dict(env, FAKE_TRIAL_SLEEP_S=str(sleep_s))
    return subprocess.Popen(
        [
            *FAKE_SOFTHAND,
            "plan",
            "cup",
            "--campaign",
            str(campaign),
            "--workers",
            "2",
            "--db",
            str(db),
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group: the signal reaches its workers too
    )


def wait_for_rows(db: Path, proc: subprocess.Popen, n: int, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while count_rows(db) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "campaign did not get going"
        time.sleep(0.05)


def test_plan_json_report_and_grasps_agree(tmp_path, tiny, fake_env, capsys):
    db = tmp_path / "g.sqlite"
    planned = run_json(
        capsys, "plan", "cup", "--campaign", str(tiny), "--workers", "0", "--db", str(db), "--json"
    )
    summary = planned["summary"]
    assert summary["complete"] and summary["trials_total"] == expected_trial_count(tiny)
    reported = run_json(capsys, "report", "--db", str(db), "--json")
    assert reported["campaigns"] == planned["campaigns"]
    (camp,) = reported["campaigns"]
    assert camp["object"] == "cup" and camp["strategy"] == "surface" and camp["seed"] == 3
    assert camp["versions"]["pybullet"]
    grasps = run_json(capsys, "grasps", "list", "cup", "--db", str(db), "--json")["grasps"]
    assert len(grasps) == camp["table_I"]["successful_postures"] == summary["stable"]
    keys = [(-g["cloud_stable"], g["net_force_N"]) for g in grasps]
    assert keys == sorted(keys)
    assert max(g["cloud_stable"] for g in grasps) == camp["table_I"]["best_cloud"]
    top = run_json(capsys, "grasps", "list", "cup", "--db", str(db), "--top", "3", "--json")
    assert top["grasps"] == grasps[:3]
    # text forms print the same numbers
    capsys.readouterr()
    assert main(["report", "--db", str(db)]) == 0
    text = capsys.readouterr().out
    assert "TABLE I" in text and "TABLE II" in text
    t1 = camp["table_I"]
    assert f"{t1['successful_postures']}" in text and f"{camp['table_II']['cq_pct']:.1f}" in text


def test_same_command_resumes_a_finished_campaign_without_new_trials(
    tmp_path, tiny, fake_env, capsys
):
    db = tmp_path / "g.sqlite"
    args = ["plan", "cup", "--campaign", str(tiny), "--workers", "0", "--db", str(db), "--json"]
    first = run_json(capsys, *args)["summary"]
    again = run_json(capsys, *args)["summary"]
    assert again["campaign_id"] == first["campaign_id"]
    assert again["trials_new"] == 0 and again["trials_total"] == first["trials_total"]
    other_seed = run_json(capsys, *args, "--seed", "4")["summary"]
    assert other_seed["campaign_id"] != first["campaign_id"] and other_seed["trials_new"] > 0


def test_changed_hand_model_gets_a_new_campaign_never_mixed(tmp_path, tiny, fake_env, capsys):
    from sim_twin.hand_config import hand_config_path

    db = tmp_path / "g.sqlite"
    args = ["plan", "cup", "--campaign", str(tiny), "--workers", "0", "--db", str(db), "--json"]
    first = run_json(capsys, *args)["summary"]
    changed = tmp_path / "softhand_changed.yaml"
    changed.write_text(hand_config_path("softhand").read_text() + "\n# stiffer bands, say\n")
    second = run_json(capsys, *args, "--hand", str(changed))["summary"]
    assert second["campaign_id"] != first["campaign_id"]
    assert second["trials_new"] == second["trials_total"] == first["trials_total"]
    report = run_json(capsys, "report", "--db", str(db), "--object", "cup", "--json")
    hashes = [c["hand_sha256"] for c in report["campaigns"]]
    assert len(set(hashes)) == 2


def test_sigkill_loses_no_finished_trial_and_resume_duplicates_none(
    tmp_path, tiny, fake_env, capsys
):
    reference_db = tmp_path / "ref.sqlite"
    run_json(
        capsys,
        "plan",
        "cup",
        "--campaign",
        str(tiny),
        "--workers",
        "0",
        "--db",
        str(reference_db),
        "--json",
    )
    reference = {k: v[1:] for k, v in db_rows(reference_db).items()}

    db = tmp_path / "g.sqlite"
    proc = start_plan(fake_env, db, tiny, sleep_s=0.05)
    try:
        wait_for_rows(db, proc, 20)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    stored = check_rows_complete(db)
    before = db_rows(db)
    assert 20 <= stored < len(reference)  # killed mid-campaign

    resumed = run_json(
        capsys, "plan", "cup", "--campaign", str(tiny), "--workers", "2", "--db", str(db), "--json"
    )["summary"]
    assert resumed["complete"] and resumed["trials_new"] == len(reference) - stored
    after = db_rows(db)
    assert check_rows_complete(db) == len(reference)
    assert {k: v[1:] for k, v in after.items()} == reference
    assert all(after[k] == v for k, v in before.items())  # finished rows untouched


def signalled_once_rows_stored(proc, db: Path, send) -> tuple[str, str]:
    """Once 6 trials are stored, ``send()`` the signal and wait for the command's end (its
    stdout and stderr); if it does not end within 60 s, SIGKILL to its group."""
    try:
        wait_for_rows(db, proc, 6)
        send()
        return proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()


def test_ctrl_c_stops_after_running_trials_and_says_how_to_resume(tmp_path, tiny, fake_env, capsys):
    db = tmp_path / "g.sqlite"
    total = expected_trial_count(tiny)
    proc = start_plan(fake_env, db, tiny, sleep_s=0.1)
    # what a terminal's Ctrl-C does to the group
    _, err = signalled_once_rows_stored(proc, db, lambda: os.killpg(proc.pid, signal.SIGINT))
    assert proc.returncode == 130, err
    assert "stopping after the running trials" in err
    assert "to resume" in err and "softhand plan cup" in err
    stored = check_rows_complete(db)
    assert stored < total
    conn = sqlite3.connect(db)
    assert conn.execute("SELECT finished_at FROM campaigns").fetchone()[0] is None
    conn.close()
    resumed = run_json(
        capsys, "plan", "cup", "--campaign", str(tiny), "--workers", "0", "--db", str(db), "--json"
    )["summary"]
    assert resumed["complete"] and resumed["trials_total"] == total
    assert resumed["trials_new"] == total - stored


def marks(folder: Path, kind: str) -> set[str]:
    return {p.name.split("-", 1)[1] for p in folder.glob(f"{kind}-*")}


@pytest.mark.parametrize("to", ["group", "main"], ids=["killpg", "kill-pid"])
def test_sigterm_stops_after_running_trials_and_prints_the_command_that_resumes(
    tmp_path, tiny, fake_env, to
):
    """SIGTERM to the process group (a batch-system or ``timeout`` kill: the workers get it
    too) or to the main process only (``kill PID``): the first Ctrl-C's smooth stop, exit 143."""
    db, mark_dir = tmp_path / "g.sqlite", tmp_path / "marks"
    mark_dir.mkdir()
    total = expected_trial_count(tiny)
    proc = start_plan(dict(fake_env, FAKE_TRIAL_MARK_DIR=str(mark_dir)), db, tiny, sleep_s=0.2)
    send = (
        (lambda: os.killpg(proc.pid, signal.SIGTERM))
        if to == "group"
        else (lambda: proc.send_signal(signal.SIGTERM))
    )
    out, err = signalled_once_rows_stored(proc, db, send)
    assert proc.returncode == 143, err
    assert "terminated (SIGTERM): stopping after the running trials" in err
    assert "TABLE I" in out and "TABLE II" in out
    (hint,) = [ln for ln in err.splitlines() if ln.endswith(" to resume")]
    assert hint.startswith("terminated (SIGTERM): ") and f"stored in {db}; run " in hint
    command = shlex.split(hint.split("; run ", 1)[1].removesuffix(" to resume"))
    assert command[:3] == ["softhand", "plan", "cup"]
    stored = check_rows_complete(db)
    started, ended = marks(mark_dir, "started"), marks(mark_dir, "ended")
    assert started == ended  # no trial cut off: the running ones finished...
    assert stored == len(ended) < total  # ...and every finished one is in the database
    before = db_rows(db)

    again = subprocess.run(
        [*FAKE_SOFTHAND, *command[1:]], env=fake_env, capture_output=True, text=True, timeout=120
    )
    assert again.returncode == 0, again.stderr
    assert f"resuming campaign 1: {stored} trials already stored" in again.stderr
    assert check_rows_complete(db) == total
    after = db_rows(db)
    assert all(after[k] == v for k, v in before.items())  # stored rows untouched


def test_progress_is_plain_lines_when_piped(tmp_path, tiny, fake_env):
    proc = subprocess.run(
        [
            *FAKE_SOFTHAND,
            "plan",
            "cup",
            "--campaign",
            str(tiny),
            "--workers",
            "1",
            "--db",
            str(tmp_path / "g.sqlite"),
        ],
        env=fake_env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("plan cup stage")]
    assert lines and all("trials/s" in ln and "stable" in ln for ln in lines)
    assert "\r" not in proc.stderr  # no bar redraws in a log file
    assert "TABLE I" in proc.stdout


def test_figure_and_rerun_recording(tmp_path, tiny, fake_env, capsys):
    from rerun.chunk import RrdReader

    db = tmp_path / "g.sqlite"
    run_json(
        capsys, "plan", "cup", "--campaign", str(tiny), "--workers", "0", "--db", str(db), "--json"
    )
    png, rrd = tmp_path / "fig9.png", tmp_path / "cup.rrd"
    out = run_json(
        capsys,
        "report",
        "--db",
        str(db),
        "--object",
        "cup",
        "--figure",
        str(png),
        "--rrd",
        str(rrd),
        "--json",
    )
    assert out["figure"] == str(png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from matplotlib.image import imread

    from planner.report import GREEN, RED

    pixels = (imread(png)[..., :3] * 255).reshape(-1, 3)
    for colour in (GREEN, RED):  # stable and failed palm poses are both drawn
        assert (np.abs(pixels - np.array(colour)).max(axis=1) < 12).sum() > 50
    trial_ids = set(db_rows(db)[k][0] for k in db_rows(db))
    entities = {str(chunk.entity_path) for chunk in RrdReader(rrd).stream()}
    logged = {int(e.rsplit("/", 1)[1]) for e in entities if "/trials/" in e}
    assert logged == trial_ids  # every palm pose is its own entity, named by its trial id
    assert any(e.endswith("/mesh_points") for e in entities)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["plan", "no_such_object", "--workers", "0"], "no_such_object"),
        (["plan", "cup", "--strategy", "spiral", "--workers", "0"], "spiral"),
        (["plan", "cup", "--campaign", "no_such_campaign", "--workers", "0"], "no_such_campaign"),
        (["plan", "cup", "--dask", "127.0.0.1:1"], "tcp://HOST:PORT"),
        (["plan", "cup", "--dask", "tcp://127.0.0.1:1", "--workers", "2"], "--workers and --dask"),
        (["report"], "softhand plan"),
        (["report", "--object", "pot"], "pot"),
        (["grasps", "list", "pot"], "pot"),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, tiny, fake_env, capsys, argv, needle):
    db = tmp_path / "g.sqlite"
    if "--object" in argv or argv[:2] == ["grasps", "list"]:  # a database with a cup in it
        run_json(
            capsys,
            "plan",
            "cup",
            "--campaign",
            str(tiny),
            "--workers",
            "0",
            "--db",
            str(db),
            "--json",
        )
    capsys.readouterr()
    assert main([*argv, "--db", str(db)], trial_factory=fake_factory) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1, err


def test_foreign_database_is_refused_with_exit_2(tmp_path, capsys):
    db = tmp_path / "other.sqlite"
    conn = sqlite3.connect(db)
    conn.execute("CREATE TABLE recipes (name TEXT)")
    conn.commit()
    conn.close()
    assert main(["report", "--db", str(db)]) == 2
    assert "another application" in capsys.readouterr().err


def test_progress_is_a_bar_on_a_terminal(tmp_path, tiny, fake_env):
    import fcntl
    import pty
    import select
    import struct
    import termios

    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 100, 0, 0))
    proc = subprocess.Popen(
        [
            *FAKE_SOFTHAND,
            "plan",
            "cup",
            "--campaign",
            str(tiny),
            "--workers",
            "0",
            "--db",
            str(tmp_path / "g.sqlite"),
        ],
        env=fake_env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=follower,
    )
    os.close(follower)
    seen = b""
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([leader], [], [], 0.2)
            if ready:
                try:
                    chunk = os.read(leader, 65536)
                except OSError:  # the terminal closed: the command ended
                    break
                if not chunk:
                    break
                seen += chunk
            elif proc.poll() is not None:
                break
    finally:
        os.close(leader)
        proc.wait(timeout=30)
    assert proc.returncode == 0
    text = seen.decode(errors="replace")
    assert "\r" in text  # redrawn in place
    assert "trial/s" in text and "stable" in text and "plan cup stage 2" in text
    assert "<" in text  # tqdm's elapsed<remaining time


def test_sphere_baseline_runs_its_grid_once_with_no_clouds(tmp_path, tiny, fake_env, capsys):
    db = tmp_path / "g.sqlite"
    args = ["plan", "cup", "--campaign", str(tiny), "--workers", "0", "--db", str(db), "--json"]
    sphere = run_json(capsys, *args, "--strategy", "sphere")
    (camp,) = sphere["campaigns"]
    # the default sphere grid: 10 azimuths x 5 elevations, 4 rolls each in the tiny campaign
    assert sphere["summary"]["trials_total"] == 10 * 5 * 4 == camp["counts"]["stage1_attempts"]
    assert camp["strategy"] == "sphere" and camp["table_I"]["clouds"] == 0
    paper = run_json(capsys, *args, "--strategy", "paper")["campaigns"][0]
    assert paper["strategy"] == "surface" and paper["campaign_id"] != camp["campaign_id"]


@pytest.mark.parametrize(
    ("first", "second", "code", "words"),
    [
        (signal.SIGINT, signal.SIGINT, 130, None),
        (signal.SIGTERM, signal.SIGTERM, 143, "SIGTERM, then SIGTERM"),
        (signal.SIGTERM, signal.SIGINT, 143, "SIGTERM, then Ctrl-C"),
        (signal.SIGINT, signal.SIGTERM, 130, "Ctrl-C, then SIGTERM"),
    ],
    ids=["int-int", "term-term", "term-int", "int-term"],
)
def test_a_second_signal_of_either_kind_aborts_at_once_keeping_what_is_stored(
    tmp_path, tiny, fake_env, first, second, code, words
):
    """Two Ctrl-C print what they always printed; any mix with SIGTERM names the signals and
    the command. Nothing after the abort's line: no traceback of the pool's thread."""
    db = tmp_path / "g.sqlite"
    proc = start_plan(fake_env, db, tiny, sleep_s=60.0)  # trials far longer than the wait below
    try:
        deadline = time.monotonic() + 60
        while "campaign 1 on" not in (proc.stderr.readline() or ""):
            assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(1.0)  # the workers are inside their first trials
        os.killpg(proc.pid, first)
        time.sleep(0.3)
        os.killpg(proc.pid, second)
        _, err = proc.communicate(timeout=30)  # a wait for the running trials would take 60 s
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    assert proc.returncode == code, err  # the first signal's code, as in softhand execute
    if words is None:
        assert f"aborted: 0 trials stored in {db}; run the same command again to resume" in err
    else:
        assert f"aborted ({words}): 0 trials stored in {db}; run softhand plan cup" in err
    assert err.rstrip().endswith(" to resume")
    assert check_rows_complete(db) == 0
    deadline = time.monotonic() + 10  # its worker processes are gone too (they ignore SIGTERM)
    while True:
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        assert time.monotonic() < deadline, "worker processes left behind"
        time.sleep(0.1)


def test_stand_in_trial_results_never_join_a_real_campaign(tiny):
    real = prepare_campaign("cup", campaign_ref=tiny)
    fake = prepare_campaign("cup", campaign_ref=tiny, trial_factory=fake_factory)
    assert fake.identity != real.identity
    assert fake.params["trial_factory"] == "campaign_fakes:fake_factory"
    assert "trial_factory" not in real.params


def test_report_of_one_campaign_by_id(tmp_path, tiny, fake_env, capsys):
    db = tmp_path / "g.sqlite"
    args = ["plan", "cup", "--campaign", str(tiny), "--workers", "0", "--db", str(db), "--json"]
    run_json(capsys, *args)
    second = run_json(capsys, *args, "--seed", "4")["summary"]["campaign_id"]
    both = run_json(capsys, "report", "--db", str(db), "--json")["campaigns"]
    assert [c["seed"] for c in both] == [3, 4]
    (only,) = run_json(capsys, "report", "--db", str(db), "--campaign-id", str(second), "--json")[
        "campaigns"
    ]
    assert only == both[1]
    capsys.readouterr()
    assert main(["report", "--db", str(db), "--campaign-id", "99"]) == 2
    assert "no campaign 99" in capsys.readouterr().err
