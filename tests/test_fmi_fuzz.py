"""FMI call fuzzing: random call sequences, legal and not, on every FMU in a child process.

Properties, for every sequence: the child never dies or hangs; every status is one FMI 2.0
allows (never fmi2Fatal); a refused call logs an error with its reason; calls that are wrong
by the FMI state machine (``doStep`` before initialization or after ``fmi2Terminate``, a step
size <= 0 or NaN, unknown value references) are refused or at least logged; after
``fmi2Reset`` the instance gives bit for bit the results of a fresh one, and a fresh one
gives the same results in every batch and child process (slow test).

The fast test draws a few hundred sequences per FMU from hypothesis (which shrinks a
failure); the slow one 10,000 per FMU from the seeded :class:`RandomSequences`, a child
process per core at a time, and prints per FMU the count, the crashes and which of the
fuzzer's listed situations (:data:`SITUATIONS`) were reached.  A crash is narrowed down to
the sequence that killed the child, which the failure prints.
"""

from __future__ import annotations

import json
import os
import queue
import random
import threading
import time
from collections import Counter
from pathlib import Path

import pytest
from fmi_fuzz import (
    SITUATIONS,
    FuzzChild,
    RandomSequences,
    check_result,
    n_real_variables,
    parameter_references,
    sequences,
    situations,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flexjoint.build import SPEC_FACTORIES, build_script_fmu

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


WORKERS = max(2, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
              else os.cpu_count() or 2)  # the parent mostly waits: a child per core


def fuzz_many(fmu: Path, count: int, batch_size: int, per_child: int,
              capsys: pytest.CaptureFixture[str], workers: int = WORKERS) -> None:
    """Replay ``count`` seeded random sequences on ``fmu``, ``workers`` children at a time.

    This thread generates the sequences (:class:`RandomSequences`, seeded from
    ``FMI_FUZZ_SEED`` or at random, the seed printed) while a thread per child sends them in
    batches of ``batch_size`` and checks the results.  A crash is narrowed down to its
    sequence; every problem is reported with its sequence; the count of sequences, of
    crashes and of the :data:`SITUATIONS` reached are printed, and each situation must have
    been reached.
    """
    n_vars = n_real_variables(fmu)
    parameters = parameter_references(fmu)
    seed = int(os.environ.get("FMI_FUZZ_SEED", random.randrange(2**32)))
    generate = RandomSequences(n_vars, seed)
    children = [FuzzChild(fmu, sequences_per_child=per_child) for _ in range(workers)]
    todo: queue.Queue = queue.Queue(maxsize=4 * workers)
    failures: list[str] = []
    stop = threading.Event()
    reference: dict[str, object] = {}
    reached: Counter[str] = Counter()
    started = time.perf_counter()

    def work(child: FuzzChild) -> None:
        try:
            while (batch := todo.get()) is not None:
                if stop.is_set():
                    continue
                results, crash = child.run(batch)
                if crash is not None:  # in child.crashes, narrowed down to its sequence
                    stop.set()
                    continue
                if reference.setdefault("fresh", child.fresh) != child.fresh:
                    failures.append("a fresh instance ran the canonical trajectory "
                                    "differently in another batch or child process")
                for calls, result in zip(batch, results):
                    problems = check_result(calls, result, child.fresh, n_vars)
                    if problems:
                        failures.append("\n".join(problems)
                                        + f"\nsequence: {json.dumps(calls)}")
                if failures:
                    stop.set()
        except Exception as exc:  # noqa: BLE001 - reported; keep taking batches off the queue
            failures.append(f"worker failed: {exc!r}")
            stop.set()
            while todo.get() is not None:
                pass
        finally:
            child.close()

    threads = [threading.Thread(target=work, args=(c,)) for c in children]
    for t in threads:
        t.start()
    try:
        for _ in range(count // batch_size):
            if stop.is_set():
                break
            batch = generate(batch_size)
            for calls in batch:
                reached.update(situations(calls, n_vars, parameters))
            todo.put(batch)
    finally:
        for _ in threads:
            todo.put(None)
        for t in threads:
            t.join()
    elapsed = time.perf_counter() - started
    crashes = [c for child in children for c in child.crashes]
    run = sum(c.sequences_run for c in children)
    rarest = min(SITUATIONS, key=lambda name: reached[name])
    with capsys.disabled():
        print(f"\n{fmu.stem}: {run} sequences (seed {seed}) in "
              f"{sum(c.children_started for c in children)} child processes, {workers} at a "
              f"time, {len(crashes)} crashes, {len(failures)} failures, {elapsed:.1f} s "
              f"({run / elapsed:.0f} sequences/s); "
              f"{sum(reached[name] > 0 for name in SITUATIONS)}/{len(SITUATIONS)} situations "
              f"reached, the rarest '{rarest}' {reached[rarest]} times")
    assert not failures and not crashes, "\n\n".join(failures + [str(c) for c in crashes])
    assert run == count
    assert all(reached[name] for name in SITUATIONS), reached


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_fmi_call_fuzzing_many(fmu_dir: Path, model: str,
                               capsys: pytest.CaptureFixture[str]) -> None:
    """10,000 sequences per FMU, in batches of 100, a child process per core at a time.

    300 to 370 s of CPU for the four FMUs, so 2.5 to 3 minutes on 2 idle cores; nearly all
    of it is the FMUs' own work (the canonical run after each sequence's fmi2Reset, the
    instantiation and the reset), the parent generating and checking a sequence in 0.25 ms.
    """
    fuzz_many(fmu_dir / f"{model}.fmu", count=10_000, batch_size=100, per_child=5000,
              capsys=capsys)


def test_random_sequences_reach_every_situation() -> None:
    """The seeded generator reaches each listed situation, and a seed gives its sequences."""
    n_vars, parameters = 21, set(range(7, 21))
    reached: Counter[str] = Counter()
    for calls in RandomSequences(n_vars, seed=1)(2000):
        reached.update(situations(calls, n_vars, parameters))
    assert {name for name in SITUATIONS if not reached[name]} == set()
    first, again = RandomSequences(n_vars, 7)(50), RandomSequences(n_vars, 7)(50)
    assert json.dumps(first) == json.dumps(again)


CRASHER = '''
import os

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

QUARTER_STEPS = [0]


class Crasher(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input,
                                    variability=Fmi2Variability.continuous))

    def do_step(self, current_time, step_size):
        if step_size == 0.125:
            os.abort()
        if step_size == 0.25:
            QUARTER_STEPS[0] += 1
            if QUARTER_STEPS[0] == 2:
                os.abort()
        return True
'''
LEGAL = [["setup", 0.0], ["enter"], ["exit"], ["step", 0.0, 0.005]]


@pytest.fixture(scope="module")
def crasher_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An FMU that aborts on a step of 0.125, and on the second step of 0.25 in a process."""
    return build_script_fmu(CRASHER, "Crasher", tmp_path_factory.mktemp("crasher"))


def test_crash_is_narrowed_to_its_sequence(crasher_fmu: Path) -> None:
    """A batch whose second sequence kills the child is narrowed down to that sequence."""
    deadly = [*LEGAL, ["step", 0.0, 0.125], ["get", [0]]]
    child = FuzzChild(crasher_fmu)
    results, crash = child.run([LEGAL, deadly, []])
    assert results is None and crash is not None
    assert crash.sequence == deadly and "signal" in crash.how and not crash.note
    assert json.dumps(deadly) in str(crash)
    results, crash = child.run([LEGAL])
    child.close()
    assert crash is None and len(results) == 1
    assert len(child.crashes) == 1


def test_crash_after_earlier_sequences_names_them(crasher_fmu: Path) -> None:
    """A sequence that kills a child only after another is reported with the ones before."""
    second = [*LEGAL, ["step", 0.0, 0.25]]
    child = FuzzChild(crasher_fmu)
    results, crash = child.run([[], second, second])
    child.close()
    assert results is None and crash is not None
    assert crash.sequence == second and "signal" in crash.how
    assert crash.note.endswith(json.dumps([[], second]))
