"""Who runs a sweep's samples: this process, a local process pool, or a Dask cluster.

Every executor calls :func:`flexjoint.studies.sweep.evaluate_task` for each task of the plan
(one sample for the FMU engine, a chunk of samples as the lanes of one batch for the batch
engine) and returns the results ordered by sample index; since a sample depends only on the
plan and its index, the results are the same whatever the executor, the number of workers
and the chunking.

``LocalPool`` (the default, no set-up) keeps ``workers`` processes, each loading the plan
once (the FMUs extracted once and reused) for every task it gets, one task at a time.  A
worker that dies has its task handed to another (a new process takes its place); a task that
kills :data:`MAX_DEATHS_PER_SAMPLE` workers stops the sweep with its samples, and
:data:`MAX_START_UP_DEATHS` workers dying before they have read the plan stop it too.  On Ctrl-C
the workers are stopped and the interrupt goes on to the caller.

``run_on_dask`` submits each task to a ``dask.distributed`` scheduler; the plan is sent to
every worker once.  Dask re-runs the tasks of a worker that dies on the others.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import traceback
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any, NoReturn

from flexjoint.errors import UserError
from flexjoint.process_exit import exit_now
from flexjoint.studies.sweep import SampleResult, SweepPlan, evaluate_task

__all__ = ["MAX_DEATHS_PER_SAMPLE", "MAX_START_UP_DEATHS", "LocalPool", "run_in_process",
           "run_on_dask"]

MAX_DEATHS_PER_SAMPLE = 2
"""Workers a task (a sample, or a batch's chunk of them) may kill before the sweep gives up."""

MAX_START_UP_DEATHS = 2
"""Workers that may die before reading the plan (not a sample's fault) before the sweep stops."""

_READY = "ready"
"""What a worker sends once it holds the plan."""

OnDone = Callable[[SampleResult], Any]


def run_in_process(plan: SweepPlan, on_done: OnDone | None = None) -> list[SampleResult]:
    """Run every task in this process, one after the other."""
    results = []
    for task in range(len(plan.tasks)):
        for result in evaluate_task(plan, task):
            results.append(result)
            if on_done is not None:
                on_done(result)
    return results


@dataclass(eq=False)
class _Worker:
    """One pool process: its pipe, whether it has read the plan, the task it holds."""

    process: Any
    conn: Connection
    ready: bool = False
    task: int | None = None


class LocalPool:
    """A pool of ``workers`` local processes that survives the death of any of them."""

    def __init__(self, workers: int | None = None,
                 on_started: Callable[[list[int]], Any] | None = None) -> None:
        """``workers`` defaults to the number of cores; ``on_started`` is called with the
        worker PIDs whenever the set changes (for tests that kill one)."""
        self.workers = max(1, workers or os.cpu_count() or 1)
        self.on_started = on_started
        self._context = multiprocessing.get_context("spawn")

    def run(self, plan: SweepPlan, on_done: OnDone | None = None) -> list[SampleResult]:
        """Run every sample of ``plan``; return the results ordered by index."""
        state = _PoolRun(plan, on_done)
        workers: list[_Worker] = []
        try:
            for _ in range(min(self.workers, len(plan.tasks))):
                workers.append(self._start(plan))
            self._report(workers)
            for worker in workers:
                state.give(worker)
            while len(state.results) < plan.count:
                for worker in self._ready(workers):
                    if not state.collect(worker):
                        self._replace(state, worker, workers)
        finally:
            for worker in workers:
                _stop(worker)
        return [state.results[i] for i in range(plan.count)]

    @staticmethod
    def _ready(workers: list[_Worker]) -> list[_Worker]:
        """The workers with a message waiting or that have ended (one of each at most)."""
        by_handle = {w.conn: w for w in workers} | {w.process.sentinel: w for w in workers}
        ready = [by_handle[handle] for handle in wait(list(by_handle))]
        return list(dict.fromkeys(ready))

    def _replace(self, state: _PoolRun, worker: _Worker, workers: list[_Worker]) -> None:
        """A worker died: hand its task back and start another process in its place."""
        workers.remove(worker)
        _stop(worker)
        state.lost(worker)
        if state.pending:
            new = self._start(state.plan)
            workers.append(new)
            self._report(workers)
            state.give(new)

    def _start(self, plan: SweepPlan) -> _Worker:
        """Start a worker and send it the plan through its own pipe.

        Not as an argument of the process: spawn writes its arguments into a pipe whose read
        end the parent still holds, so a child that died before reading them all (the plan
        carries the FMUs, megabytes) left ``start()`` blocked for ever.  On our pipe a dead
        child makes the send fail, and its sentinel shows the death.
        """
        parent, child = self._context.Pipe()
        process = self._context.Process(target=_worker_main, args=(child,), daemon=True)
        process.start()
        child.close()
        _send(parent, plan)
        return _Worker(process, parent)

    def _report(self, workers: Sequence[_Worker]) -> None:
        """Tell ``on_started`` the PIDs of the current workers."""
        if self.on_started is not None:
            self.on_started([w.process.pid for w in workers])


@dataclass
class _PoolRun:
    """What one :meth:`LocalPool.run` keeps: pending tasks, results and deaths."""

    plan: SweepPlan
    on_done: OnDone | None
    pending: deque = field(init=False)
    results: dict[int, SampleResult] = field(default_factory=dict)
    deaths: dict[int, int] = field(default_factory=dict)
    start_up_deaths: int = 0

    def __post_init__(self) -> None:
        self.pending = deque(range(len(self.plan.tasks)))

    def give(self, worker: _Worker) -> None:
        """Send ``worker`` the next pending task; if it is dead, keep the task pending."""
        worker.task = None
        if self.pending:
            task = self.pending.popleft()
            if _send(worker.conn, task):
                worker.task = task
            else:
                self.pending.appendleft(task)

    def collect(self, worker: _Worker) -> bool:
        """Take the worker's message, if any (False when the worker has died).

        A result that arrived before the death is taken, then the death is seen on the
        next wait.
        """
        try:
            message = worker.conn.recv() if worker.conn.poll() else None
        except (EOFError, OSError):
            message = None
        if message is None:
            return False
        if message == _READY:
            worker.ready = True
            return True
        for result in message:
            self.results[result.index] = result
            if self.on_done is not None:
                self.on_done(result)
        self.give(worker)
        return True

    def lost(self, worker: _Worker) -> None:
        """Hand a dead worker's task back, charging it to the task or to start-up."""
        if worker.task is not None:
            self.pending.appendleft(worker.task)
        if not worker.ready:
            self.start_up_deaths += 1
            if self.start_up_deaths >= MAX_START_UP_DEATHS:
                raise UserError(
                    f"{self.start_up_deaths} worker processes died while starting, before "
                    "they had read the sweep's plan; a script that starts a sweep needs the "
                    "`if __name__ == \"__main__\":` guard (the workers are spawned), and "
                    "--in-process shows any other error")
            return
        if worker.task is not None:
            count = self.deaths[worker.task] = self.deaths.get(worker.task, 0) + 1
            if count >= MAX_DEATHS_PER_SAMPLE:
                samples = self.plan.tasks[worker.task]
                which = (f"sample {samples[0]}" if len(samples) == 1 else
                         f"the batch of samples {samples[0]}-{samples[-1]}")
                raise UserError(f"{which} killed {count} worker processes; "
                                "the sweep stops (run it alone with --workers 1 to see why)")


def _send(conn: Connection, message: object) -> bool:
    """Send to a worker; False when it has died (its sentinel tells the pool)."""
    try:
        conn.send(message)
    except OSError:  # BrokenPipeError: the worker is gone
        return False
    return True


def _worker_main(conn: Connection) -> NoReturn:
    """A pool worker: read the plan, say so, then evaluate the tasks it receives until
    the pipe closes; end through :func:`.process_exit.exit_now` (pythonfmu's teardown)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    status = 0
    try:
        _serve(conn)
    except BaseException:  # noqa: BLE001 - reported, then the pool sees the death
        traceback.print_exc()
        status = 1
    conn.close()
    exit_now(status)


def _serve(conn: Connection) -> None:
    """The worker's loop (see :func:`_worker_main`)."""
    try:
        plan: SweepPlan = conn.recv()
        conn.send(_READY)
    except (EOFError, OSError):
        return
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        result = evaluate_task(plan, task)
        try:
            conn.send(result)
        except OSError:  # the parent has gone (Ctrl-C): nobody wants the result
            return


def _stop(worker: _Worker) -> None:
    """Ask a worker to end, then make sure it has."""
    try:
        worker.conn.send(None)
    except (OSError, ValueError):
        pass
    worker.conn.close()
    worker.process.join(timeout=2.0)
    if worker.process.is_alive():
        worker.process.kill()


def run_on_dask(plan: SweepPlan, scheduler: str, on_done: OnDone | None = None
                ) -> list[SampleResult]:
    """Run every task on the Dask cluster whose scheduler is at ``scheduler``.

    Raises
    ------
    UserError
        ``dask.distributed`` is not installed, or the scheduler cannot be reached.
    """
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise UserError("--scheduler needs dask.distributed: pip install "
                        "'flexjoint[dask]'") from None
    try:
        client = Client(scheduler, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise UserError(f"--scheduler {scheduler}: cannot reach the scheduler ({exc})"
                        ) from None
    futures = []
    try:
        shared = client.scatter(plan, broadcast=True, hash=False)
        futures = [client.submit(evaluate_task, shared, task, pure=False)
                   for task in range(len(plan.tasks))]
        results = {}
        for future in as_completed(futures):
            for result in future.result():
                results[result.index] = result
                if on_done is not None:
                    on_done(result)
        return [results[i] for i in range(plan.count)]
    finally:
        if futures:
            client.cancel(futures)
        client.close()
