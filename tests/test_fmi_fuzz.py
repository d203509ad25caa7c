"""FMI call fuzzing: random call sequences, legal and not, on every FMU in a child process.

Properties, for every sequence: the child never dies or hangs; every status is one FMI 2.0
allows (never fmi2Fatal); a refused call logs an error with its reason; calls that are wrong
by the FMI state machine (``doStep`` before initialization or after ``fmi2Terminate``, a step
size <= 0 or NaN, unknown value references) are refused or at least logged; after
``fmi2Reset`` the instance gives bit for bit the results of a fresh one.
"""

from __future__ import annotations

import queue
import threading
import time
from pathlib import Path

import pytest
from fmi_fuzz import FuzzChild, check_result, n_real_variables, sequences
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flexjoint.build import SPEC_FACTORIES

MODELS = list(SPEC_FACTORIES)


def fuzz(fmu: Path, batches: int, batch_size: int, per_child: int,
         capsys: pytest.CaptureFixture[str]) -> None:
    """Run ``batches`` hypothesis examples of ``batch_size`` sequences each on ``fmu``."""
    n_vars = n_real_variables(fmu)
    child = FuzzChild(fmu, sequences_per_child=per_child)
    started = time.perf_counter()

    @settings(max_examples=batches, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(st.lists(sequences(n_vars), min_size=batch_size, max_size=batch_size))
    def replay(batch: list) -> None:
        results, crash = child.run(batch)
        assert crash is None, str(crash)
        for calls, result in zip(batch, results):
            problems = check_result(calls, result, child.fresh, n_vars)
            assert not problems, "\n".join(problems) + f"\nsequence: {calls}"

    try:
        replay()
    finally:
        child.close()
    assert not child.crashes, "\n\n".join(map(str, child.crashes))
    elapsed = time.perf_counter() - started
    with capsys.disabled():
        print(f"\n{fmu.stem}: {child.sequences_run} sequences in {child.children_started} "
              f"child processes, {len(child.crashes)} crashes, {elapsed:.1f} s "
              f"({child.sequences_run / elapsed:.0f} sequences/s)")


@pytest.mark.parametrize("model", MODELS)
def test_fmi_call_fuzzing(fmu_dir: Path, model: str, capsys: pytest.CaptureFixture[str]) -> None:
    """A few hundred sequences per FMU, in one child process."""
    fuzz(fmu_dir / f"{model}.fmu", batches=20, batch_size=10, per_child=10_000, capsys=capsys)


def fuzz_many(fmu: Path, batches: int, batch_size: int, per_child: int,
              capsys: pytest.CaptureFixture[str], workers: int = 2) -> None:
    """Like :func:`fuzz`, generating in this thread while ``workers`` children replay.

    Hypothesis only generates here (a failure is not shrunk); a crash is still narrowed
    down to its sequence, and every problem is reported with its sequence.
    """
    n_vars = n_real_variables(fmu)
    children = [FuzzChild(fmu, sequences_per_child=per_child) for _ in range(workers)]
    todo: queue.Queue = queue.Queue(maxsize=4 * workers)
    failures: list[str] = []
    started = time.perf_counter()

    def work(child: FuzzChild) -> None:
        while (batch := todo.get()) is not None:
            if failures:
                continue
            results, crash = child.run(batch)
            if crash is not None:
                failures.append(str(crash))
                continue
            for calls, result in zip(batch, results):
                problems = check_result(calls, result, child.fresh, n_vars)
                if problems:
                    failures.append("\n".join(problems) + f"\nsequence: {calls}")
        child.close()

    threads = [threading.Thread(target=work, args=(c,)) for c in children]
    for t in threads:
        t.start()

    @settings(max_examples=batches, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(st.lists(sequences(n_vars), min_size=batch_size, max_size=batch_size))
    def generate(batch: list) -> None:
        todo.put(batch)

    try:
        generate()
    finally:
        for _ in threads:
            todo.put(None)
        for t in threads:
            t.join()
    crashes = [c for child in children for c in child.crashes]
    assert not failures and not crashes, "\n\n".join(failures + [str(c) for c in crashes])
    run = sum(c.sequences_run for c in children)
    elapsed = time.perf_counter() - started
    with capsys.disabled():
        print(f"\n{fmu.stem}: {run} sequences in {sum(c.children_started for c in children)} "
              f"child processes, 0 crashes, {elapsed:.1f} s ({run / elapsed:.0f} sequences/s)")


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_fmi_call_fuzzing_many(fmu_dir: Path, model: str,
                               capsys: pytest.CaptureFixture[str]) -> None:
    """5,000 sequences per FMU, 2,500 per child process, two children at a time.

    10,000 per FMU took 410 s for the four FMUs on 2 cores (74-158 sequences/s, bound by
    hypothesis generating the calls): 5,000 is what fits the slow suite's ~4 minutes.
    """
    fuzz_many(fmu_dir / f"{model}.fmu", batches=250, batch_size=20, per_child=2500,
              capsys=capsys)
