"""Who runs a sweep's samples: this process, a local process pool, or a Dask cluster.

Every executor calls :func:`flexjoint.sweep.evaluate_sample` for each sample index and
returns the results ordered by index; since a sample depends only on the plan and its index,
the results are the same whatever the executor and the number of workers.

``LocalPool`` (the default, no set-up) keeps ``workers`` processes, each loading the plan's
FMUs once and reusing them for every sample it gets, one sample at a time.  A worker that
dies has its sample handed to another (a new process takes its place); a sample that kills
:data:`MAX_DEATHS_PER_SAMPLE` workers stops the sweep with its index.  On Ctrl-C the workers
are stopped and the interrupt goes on to the caller.

``run_on_dask`` submits one task per sample to a ``dask.distributed`` scheduler; the plan is
sent to every worker once.  Dask re-runs the tasks of a worker that dies on the others.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections import deque
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection, wait
from typing import Any

from .errors import UserError
from .process_exit import exit_now
from .sweep import SampleResult, SweepPlan, evaluate_sample

__all__ = ["MAX_DEATHS_PER_SAMPLE", "LocalPool", "run_in_process", "run_on_dask"]

MAX_DEATHS_PER_SAMPLE = 2
"""Workers a sample may kill before the sweep gives up on it."""

OnDone = Callable[[SampleResult], Any]


def run_in_process(plan: SweepPlan, on_done: OnDone | None = None) -> list[SampleResult]:
    """Run every sample in this process, one after the other."""
    results = []
    for index in range(plan.count):
        results.append(evaluate_sample(plan, index))
        if on_done is not None:
            on_done(results[-1])
    return results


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
        pending = deque(range(plan.count))
        results: dict[int, SampleResult] = {}
        deaths: dict[int, int] = {}
        busy: dict[Any, int | None] = {}
        workers = [self._start(plan) for _ in range(min(self.workers, plan.count))]
        self._report(workers)
        try:
            for worker in workers:
                self._give(worker, pending, busy)
            while len(results) < plan.count:
                self._collect(plan, workers, pending, busy, results, deaths, on_done)
        finally:
            for worker in workers:
                _stop(worker)
        return [results[i] for i in range(plan.count)]

    def _collect(self, plan: SweepPlan, workers: list, pending: deque, busy: dict,
                 results: dict, deaths: dict, on_done: OnDone | None) -> None:
        by_handle = {w[1]: w for w in workers} | {w[0].sentinel: w for w in workers}
        for handle in wait(list(by_handle)):
            worker = by_handle[handle]
            if worker not in workers:
                continue
            conn = worker[1]
            try:
                result = conn.recv() if handle is conn else None
            except (EOFError, OSError):
                result = None
            if result is None:
                self._replace(plan, worker, workers, pending, busy, deaths)
                continue
            results[result.index] = result
            busy[worker] = None
            if on_done is not None:
                on_done(result)
            self._give(worker, pending, busy)

    def _replace(self, plan: SweepPlan, worker: tuple, workers: list, pending: deque,
                 busy: dict, deaths: dict) -> None:
        """A worker died: hand its sample back and start another process in its place."""
        workers.remove(worker)
        _stop(worker)
        lost = busy.pop(worker, None)
        if lost is not None:
            deaths[lost] = deaths.get(lost, 0) + 1
            if deaths[lost] >= MAX_DEATHS_PER_SAMPLE:
                raise UserError(f"sample {lost} killed {deaths[lost]} worker processes; "
                                "the sweep stops (run it alone with --workers 1 to see why)")
            pending.appendleft(lost)
        if pending:
            new = self._start(plan)
            workers.append(new)
            self._report(workers)
            self._give(new, pending, busy)

    def _start(self, plan: SweepPlan) -> tuple:
        """Start a worker and send it the plan through its own pipe.

        Not as an argument of the process: spawn writes its arguments into a pipe whose read
        end the parent still holds, so a child that dies before reading them all (the plan
        carries the FMUs, megabytes) would leave ``start()`` blocked for ever.  Sent on our
        pipe, a dead child gives an error here, and the sentinel shows the death.
        """
        parent, child = self._context.Pipe()
        process = self._context.Process(target=_worker_main, args=(child,), daemon=True)
        process.start()
        child.close()
        _send(parent, plan)
        return (process, parent)

    def _give(self, worker: tuple, pending: deque, busy: dict) -> None:
        """Send the next pending index; a worker found dead keeps it, to be handed back."""
        if pending:
            index = pending.popleft()
            busy[worker] = index
            _send(worker[1], index)
        else:
            busy[worker] = None

    def _report(self, workers: Sequence[tuple]) -> None:
        if self.on_started is not None:
            self.on_started([process.pid for process, _ in workers])


def _send(conn: Connection, message: object) -> None:
    """Send to a worker; if it has died, the sentinel tells :meth:`LocalPool._collect`."""
    try:
        conn.send(message)
    except OSError:  # BrokenPipeError: the worker is gone
        pass


def _worker_main(conn: Connection) -> None:
    """A pool worker: receive the plan, then evaluate the indices it receives until the
    pipe closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    try:
        plan: SweepPlan = conn.recv()
    except (EOFError, OSError):
        exit_now(0)
    while True:
        try:
            index = conn.recv()
        except (EOFError, OSError):
            break
        if index is None:
            break
        result = evaluate_sample(plan, index)
        try:
            conn.send(result)
        except OSError:  # the parent has gone (Ctrl-C): nobody wants the result
            break
    conn.close()
    exit_now(0)  # not the C exit handlers: pythonfmu's teardown may abort (process_exit)


def _stop(worker: tuple) -> None:
    process, conn = worker
    try:
        conn.send(None)
    except (OSError, ValueError):
        pass
    conn.close()
    process.join(timeout=2.0)
    if process.is_alive():
        process.kill()
        process.join()


def run_on_dask(plan: SweepPlan, scheduler: str, on_done: OnDone | None = None
                ) -> list[SampleResult]:
    """Run every sample on the Dask cluster whose scheduler is at ``scheduler``.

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
        futures = [client.submit(evaluate_sample, shared, index, pure=False)
                   for index in range(plan.count)]
        results = {}
        for future in as_completed(futures):
            result = future.result()
            results[result.index] = result
            if on_done is not None:
                on_done(result)
        return [results[i] for i in range(plan.count)]
    finally:
        if futures:
            client.cancel(futures)
        client.close()
