"""The campaign machinery on a cheap deterministic trial: tasks, resume, executors, failures."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from campaign_fakes import fake_spec, fake_verdict, sphere_geometry
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.campaign import StopFlag, run_campaign
from planner.campaign_errors import TrialCrashedError, WorkerMismatchError
from planner.campaign_executors import InlineExecutor, LocalPoolExecutor
from planner.campaign_tasks import stage1_tasks, stage2_tasks
from planner.campaign_worker import engine_versions
from planner.grasp_db import GraspDB, HandModelRecord, ObjectRecord

HERE = Path(__file__).resolve().parent
OBJ = ObjectRecord("sphere", "test", "a" * 64, 0.2, 0.8, 1.0, {})
HAND = HandModelRecord("softhand", "b" * 64, "name: softhand\n")


def open_campaign(db: GraspDB, versions: dict[str, str] | None = None, seed: int = 7) -> int:
    row, _ = db.open_campaign(
        OBJ,
        HAND,
        name="test",
        strategy="paper",
        seed=seed,
        params={"n_rolls": 4},
        versions=versions if versions is not None else engine_versions(),
    )
    return row.id


def rows_by_key(db: GraspDB, campaign_id: int) -> dict[str, tuple]:
    return {
        t.task_key: (
            t.stage,
            t.cloud,
            t.point_index,
            t.roll_index,
            t.T_O_P,
            t.verdict,
            t.closure_index_pct,
            t.net_force_N,
        )
        for t in db.trials(campaign_id)
    }


class StopAfter:
    """A progress sink that asks the campaign to stop after n stored trials."""

    def __init__(self, stop: StopFlag, n: int) -> None:
        self.stop, self.n, self.seen = stop, n, 0

    def start(self, stage, total, done, stable):
        pass

    def advance(self, stable):
        self.seen += 1
        if self.seen >= self.n:
            self.stop.request()

    def message(self, text):
        pass

    def close(self):
        pass


def expected_keys(geometry) -> set[str]:
    """Stage-1 keys plus the cloud keys of every stage-1 point with a stable roll (by hand)."""
    keys = set()
    centers = set()
    for p in geometry.stage1_points:
        for r, T in enumerate(geometry.poses(p)):
            keys.add(f"s1:p{p}:r{r}")
            if fake_verdict(T) == "stable":
                centers.add(p)
    for c in centers:
        for p in geometry.cloud_members(c):
            for r in range(len(geometry.poses(p))):
                keys.add(f"s2:c{c}:p{p}:r{r}")
    return keys


def test_task_keys_are_stable_unique_and_cover_points_times_rolls():
    g = sphere_geometry()
    t1, again = stage1_tasks(g), stage1_tasks(sphere_geometry())
    assert [t.key for t in t1] == [t.key for t in again]
    assert [t.T_O_P for t in t1] == [t.T_O_P for t in again]
    assert len(t1) == 6 * 4 == len({t.key for t in t1})
    assert {(t.point_index, t.roll_index) for t in t1} == {
        (p, r) for p in g.stage1_points for r in range(4)
    }
    t2 = stage2_tasks(g, [g.stage1_points[0], g.stage1_points[0]])
    assert len(t2) == 3 * 4  # one cloud: m members x rolls, the duplicate centre ignored
    assert all(t.cloud == g.stage1_points[0] and t.stage == 2 for t in t2)


def test_cloud_does_not_depend_on_which_other_clouds_run():
    g = sphere_geometry()
    a, b = g.stage1_points[:2]
    both = stage2_tasks(g, [b, a])
    only_b = stage2_tasks(g, [b])
    assert [t for t in both if t.cloud == b] == only_b


def test_inline_campaign_stores_every_task_once_and_a_rerun_adds_nothing(tmp_path):
    g = sphere_geometry()
    with GraspDB(tmp_path / "g.sqlite") as db:
        cid = open_campaign(db)
        summary = run_campaign(db, cid, g, fake_spec(), InlineExecutor())
        keys = expected_keys(g)
        assert summary.complete and not summary.interrupted
        assert summary.trials_new == summary.trials_total == len(keys)
        assert set(rows_by_key(db, cid)) == keys
        assert summary.stage2_total == len(keys) - 24 > 0  # the fake gives some clouds
        again = run_campaign(db, cid, g, fake_spec(), InlineExecutor())
        assert again.trials_new == 0 and again.trials_total == len(keys)
        assert db.campaigns()[0].finished_at is not None


def test_stopped_campaign_resumes_to_the_same_rows_as_an_uninterrupted_one(tmp_path):
    g = sphere_geometry()
    with GraspDB(tmp_path / "ref.sqlite") as ref:
        cid = open_campaign(ref)
        run_campaign(ref, cid, g, fake_spec(), InlineExecutor())
        reference = rows_by_key(ref, cid)
    with GraspDB(tmp_path / "g.sqlite") as db:
        cid = open_campaign(db)
        for stop_after in (5, 20):  # once inside stage 1, once inside stage 2
            stop = StopFlag()
            s = run_campaign(
                db,
                cid,
                g,
                fake_spec(),
                InlineExecutor(),
                progress=StopAfter(stop, stop_after),
                stop=stop,
            )
            assert s.interrupted and not s.complete
            assert db.campaigns()[0].finished_at is None
        assert db.count_trials(cid) == 25
        final = run_campaign(db, cid, g, fake_spec(), InlineExecutor())
        assert final.complete and final.trials_new == len(reference) - 25
        assert rows_by_key(db, cid) == reference


def test_process_pool_gives_the_same_rows_as_inline(tmp_path, monkeypatch):
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]))
    g = sphere_geometry()
    with GraspDB(tmp_path / "a.sqlite") as a, GraspDB(tmp_path / "b.sqlite") as b:
        ca, cb = open_campaign(a), open_campaign(b)
        run_campaign(a, ca, g, fake_spec(), InlineExecutor())
        marker = tmp_path / "runners"
        marker.mkdir()
        pool = LocalPoolExecutor(2)
        try:
            run_campaign(b, cb, g, fake_spec(runner_marker_dir=str(marker)), pool)
        finally:
            pool.close()
        assert rows_by_key(a, ca) == rows_by_key(b, cb)
        workers = {t.worker for t in b.trials(cb)}
        assert 1 <= len(workers) <= 2
        # one runner (one PyBullet connection) per worker process, not one per trial
        assert 1 <= len(list(marker.iterdir())) <= 2


def test_a_crashing_trial_stops_the_campaign_and_stores_nothing_for_it(tmp_path):
    g = sphere_geometry()
    with GraspDB(tmp_path / "g.sqlite") as db:
        cid = open_campaign(db)
        with pytest.raises(TrialCrashedError) as info:
            run_campaign(db, cid, g, fake_spec(crash_below=0.05), InlineExecutor())
        assert "fake physics blew up" in str(info.value)
        assert info.value.task_key not in db.done_task_keys(cid)
        assert db.campaigns()[0].finished_at is None


def test_trial_crash_travels_back_from_a_worker_process(tmp_path, monkeypatch):
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]))
    g = sphere_geometry()
    with GraspDB(tmp_path / "g.sqlite") as db:
        cid = open_campaign(db)
        pool = LocalPoolExecutor(1)
        try:
            with pytest.raises(TrialCrashedError) as info:
                run_campaign(db, cid, g, fake_spec(crash_below=0.05), pool)
        finally:
            pool.close()
        assert "fake physics blew up" in info.value.detail
        assert info.value.task_key not in db.done_task_keys(cid)
        assert db.count_trials(cid) > 0  # what finished before the crash is kept


def test_worker_with_other_engine_versions_is_refused(tmp_path):
    versions = engine_versions()
    versions["pybullet"] = "0.0.1"
    g = sphere_geometry()
    with GraspDB(tmp_path / "g.sqlite") as db:
        cid = open_campaign(db, versions=versions)
        with pytest.raises(WorkerMismatchError) as info:
            run_campaign(db, cid, g, fake_spec(), InlineExecutor())
        assert "pybullet" in str(info.value)
        assert db.count_trials(cid) == 0


def test_poses_are_stored_exactly(tmp_path):
    g = sphere_geometry()
    with GraspDB(tmp_path / "g.sqlite") as db:
        cid = open_campaign(db)
        run_campaign(db, cid, g, fake_spec(), InlineExecutor())
        for t in db.trials(cid):
            assert np.array_equal(np.array(t.T_O_P), g.poses(t.point_index)[t.roll_index])


def test_first_stage_only_then_the_clouds_gives_the_full_campaign(tmp_path):
    g = sphere_geometry()
    with GraspDB(tmp_path / "g.sqlite") as db:
        cid = open_campaign(db)
        survey = run_campaign(db, cid, g, fake_spec(), InlineExecutor(), first_stage_only=True)
        assert not survey.complete and survey.stage2_total is None
        assert {k.split(":")[0] for k in db.done_task_keys(cid)} == {"s1"}
        assert db.campaigns()[0].finished_at is None
        full = run_campaign(db, cid, g, fake_spec(), InlineExecutor())
        assert full.complete and set(rows_by_key(db, cid)) == expected_keys(g)
        assert full.trials_new == len(expected_keys(g)) - survey.trials_total


@settings(max_examples=15, deadline=None)
@given(stops=st.lists(st.integers(min_value=1, max_value=30), min_size=1, max_size=4))
def test_any_sequence_of_interruptions_resumes_to_the_reference(tmp_path_factory, stops):
    g = sphere_geometry()
    folder = tmp_path_factory.mktemp("resume")
    with GraspDB(folder / "ref.sqlite") as ref:
        cid = open_campaign(ref)
        run_campaign(ref, cid, g, fake_spec(), InlineExecutor())
        reference = rows_by_key(ref, cid)
    with GraspDB(folder / "g.sqlite") as db:
        cid = open_campaign(db)
        for n in stops:
            stop = StopFlag()
            run_campaign(
                db, cid, g, fake_spec(), InlineExecutor(), progress=StopAfter(stop, n), stop=stop
            )
        final = run_campaign(db, cid, g, fake_spec(), InlineExecutor())
        assert final.complete
        assert rows_by_key(db, cid) == reference
        assert db.count_trials(cid) == len(reference)


def test_an_abort_after_cancelling_queued_trials_prints_no_thread_traceback(monkeypatch):
    """A second Ctrl-C or SIGTERM: the campaign has cancelled its queued trials, then the abort
    kills the workers. Python 3.11's pool thread then marks every pending future failed and
    raised InvalidStateError on the cancelled ones (CPython gh-107219): a traceback on stderr
    after the abort's own message."""
    import threading
    import time

    seen: list[type] = []
    monkeypatch.setattr(threading, "excepthook", lambda args: seen.append(args.exc_type))
    pool = LocalPoolExecutor(1)
    futures = [pool._pool.submit(time.sleep, 30) for _ in range(6)]  # 1 running, 1 in the queue
    deadline = time.monotonic() + 30
    while not futures[1].running():  # the worker runs the first, the second waits in its queue
        assert time.monotonic() < deadline
        time.sleep(0.05)
    assert len(pool.cancel(futures)) == 4  # the ones the pool's thread still holds as pending
    manager = pool._pool._executor_manager_thread
    shutdown = pool._pool.shutdown

    def slow_shutdown(*args, **kwargs):  # a main thread that is slow to get there, as it may be
        time.sleep(0.5)
        return shutdown(*args, **kwargs)

    monkeypatch.setattr(pool._pool, "shutdown", slow_shutdown)
    pool.abort()
    manager.join(timeout=10)
    assert not manager.is_alive()
    assert seen == []
