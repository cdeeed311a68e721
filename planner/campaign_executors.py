"""Executors: where a campaign's trials run (this process, a local pool, a Dask cluster).

Every executor runs the same ``run_task`` on the same picklable ``TrialSpec``, so every one of
them gives the same rows.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor
from concurrent.futures import wait as futures_wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol

from planner.campaign_errors import CampaignError, ExecutorError
from planner.campaign_tasks import TaskResult, TrialSpec, TrialTask
from planner.campaign_worker import close_runners, run_task

ABORT_CANCEL_WAIT_S = 0.5  # at most this long for the pool's thread to drop cancelled futures
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""Ctrl-C and SIGTERM: the main process decides what they do; a worker ignores them."""


def _ignore_stop_signals() -> None:
    # Ctrl-C in a terminal reaches the whole process group, and so does the SIGTERM of a
    # batch-system timeout or a service manager: the main process decides when to stop, and
    # workers finish the trial they run. A killed main process takes them along.
    from planner.worker_life import exit_with_parent

    for s in STOP_SIGNALS:
        signal.signal(s, signal.SIG_IGN)
    exit_with_parent()


@contextlib.contextmanager
def _stop_signals_ignored_while_spawning() -> Iterator[None]:
    """Ignore SIGINT and SIGTERM here for a moment, so that a worker started now inherits them
    ignored.

    A spawned worker imports for a second or more before the pool's initializer runs; a signal
    in that window would kill it and break the pool. A signal that is ignored stays ignored
    across exec, and Python then installs no KeyboardInterrupt handler. One sent to this
    process while the worker starts (the fork and exec, milliseconds) is lost.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, signal.SIG_IGN) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


class TrialExecutor(Protocol):
    """Runs tasks somewhere and says when they are done."""

    slots: int  # how many tasks run at once

    def submit(self, spec: TrialSpec, task: TrialTask) -> Any: ...

    def wait_any(self, futures: list[Any], timeout_s: float) -> list[Any]: ...

    def result(self, future: Any) -> TaskResult: ...

    def cancel(self, futures: list[Any]) -> list[Any]: ...

    def close(self) -> None: ...

    def abort(self) -> None: ...

    def describe(self) -> str: ...


class InlineExecutor:
    """Runs tasks one at a time in this process, when waited for (tests, debugging)."""

    slots = 1

    def submit(self, spec: TrialSpec, task: TrialTask) -> Future:
        future: Future = Future()
        future.inline_call = (spec, task)  # type: ignore[attr-defined]
        return future

    def wait_any(self, futures: list[Any], timeout_s: float) -> list[Any]:
        done = [f for f in futures if f.done()]
        if done or not futures:
            return done
        first = futures[0]
        if first.set_running_or_notify_cancel():
            try:
                first.set_result(run_task(*first.inline_call))
            except Exception as exc:
                first.set_exception(exc)
        return [first]

    def result(self, future: Any) -> TaskResult:
        return future.result()

    def cancel(self, futures: list[Any]) -> list[Any]:
        return [f for f in futures if f.cancel()]

    def close(self) -> None:
        close_runners()

    def abort(self) -> None:
        close_runners()

    def describe(self) -> str:
        return "in this process"


class LocalPoolExecutor:
    """A pool of worker processes on this machine, one trial runner per process."""

    def __init__(self, workers: int, start_method: str = "spawn") -> None:
        import multiprocessing

        if workers < 1:
            raise ExecutorError(f"--workers {workers}: need at least 1 worker process")
        self.slots = workers
        self._started = 0
        self._aborted = False
        self._pool = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=multiprocessing.get_context(start_method),
            initializer=_ignore_stop_signals,
        )

    def submit(self, spec: TrialSpec, task: TrialTask) -> Future:
        if self._started < self.slots:  # the pool starts a worker for each of the first tasks
            self._started += 1
            with _stop_signals_ignored_while_spawning():
                return self._pool.submit(run_task, spec, task)
        return self._pool.submit(run_task, spec, task)

    def wait_any(self, futures: list[Any], timeout_s: float) -> list[Any]:
        done, _ = futures_wait(futures, timeout=timeout_s, return_when=FIRST_COMPLETED)
        return list(done)

    def result(self, future: Any) -> TaskResult:
        try:
            return future.result()
        except BrokenProcessPool as exc:
            self.abort()  # the others ignore the SIGTERM the pool sends them when it breaks
            raise CampaignError(f"a worker process died ({exc})") from None

    def cancel(self, futures: list[Any]) -> list[Any]:
        return [f for f in futures if f.cancel()]

    def close(self) -> None:
        if not self._aborted:
            self._pool.shutdown(wait=True, cancel_futures=True)

    def abort(self) -> None:
        """Stop at once (a second Ctrl-C or SIGTERM): running trials are lost, stored ones are
        kept. SIGKILL, as the workers ignore SIGTERM.

        The pool is shut down first and its thread given a moment to drop the futures the
        campaign cancelled: Python 3.11's pool thread, finding a worker dead, marks every
        future it still holds failed and dies with InvalidStateError (a traceback on stderr)
        on a cancelled one (CPython gh-107219).
        """
        self._aborted = True
        processes = list((getattr(self._pool, "_processes", None) or {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        manager = getattr(self._pool, "_executor_manager_thread", None)
        deadline = time.monotonic() + ABORT_CANCEL_WAIT_S
        while (
            manager is not None
            and manager.is_alive()
            and getattr(self._pool, "_cancel_pending_futures", False)
            and time.monotonic() < deadline
        ):
            time.sleep(0.002)
        for process in processes:
            with contextlib.suppress(Exception):
                process.kill()
        for process in processes:
            with contextlib.suppress(Exception):
                process.join(timeout=5)

    def describe(self) -> str:
        return f"{self.slots} local worker process{'es' if self.slots != 1 else ''}"


class DaskExecutor:
    """A Dask distributed cluster reached at ``tcp://HOST:PORT``."""

    def __init__(self, address: str, timeout_s: float = 30.0) -> None:
        if not address.startswith(("tcp://", "tls://", "inproc://")):
            raise ExecutorError(f"--dask {address!r}: expected an address like tcp://HOST:PORT")
        from distributed import Client

        try:
            self._client = Client(address, timeout=timeout_s, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise CampaignError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
        self.address = address
        threads = sum(self._client.nthreads().values())
        if threads < 1:
            raise CampaignError(f"the Dask cluster at {address} has no workers")
        self.slots = threads

    def submit(self, spec: TrialSpec, task: TrialTask) -> Any:
        return self._client.submit(
            run_task,
            spec,
            task,
            pure=False,
            key=f"trial-{task.key}-{spec.identity[:12]}-{time.monotonic_ns()}",
        )

    def wait_any(self, futures: list[Any], timeout_s: float) -> list[Any]:
        from distributed import wait

        try:
            with self._client.as_current():
                done, _ = wait(futures, timeout=timeout_s, return_when="FIRST_COMPLETED")
        except TimeoutError:
            return []
        return list(done)

    def result(self, future: Any) -> TaskResult:
        return future.result()

    def cancel(self, futures: list[Any]) -> list[Any]:
        pending = [f for f in futures if not f.done()]
        if pending:
            self._client.cancel(pending)
        return pending

    def close(self) -> None:
        self._client.close()

    def abort(self) -> None:
        self._client.close(timeout=5)

    def describe(self) -> str:
        return f"Dask cluster {self.address} ({self.slots} worker threads)"


def make_executor(workers: int | None = None, dask_address: str | None = None) -> TrialExecutor:
    """The executor the command line asks for: Dask when given an address, else a local pool."""
    if dask_address:
        return DaskExecutor(dask_address)
    if workers == 0:
        return InlineExecutor()
    return LocalPoolExecutor(workers if workers is not None else (os.cpu_count() or 1))
