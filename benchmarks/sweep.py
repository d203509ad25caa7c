"""Throughput of ``flexjoint sweep``: 1 against 2 local workers, and the cost per sample.

Prints, measured in the same run, for a sweep of ``scenarios/fig8_step.toml`` (its three
runs per sample) over K and J2 within +-30 %:

* samples per second with 1 worker and with 2 workers (the pool of the default executor,
  worker start-up included), and their ratio (target >= 1.7 on 2 cores): the sweeps run in
  interleaved rounds (one sample in process, 1 worker, 2 workers, the ceiling below), so the
  figures of a round see the same moments of a shared machine; each round's ratios are
  printed, and their medians;
* the time per sample with 1 worker against one in-process run of the same sample on a
  warm master (the best of several), and the overhead (target <= 20 %);
* the machine's own ceiling: a pure-Python loop in 1 and 2 processes (no FMU, no IPC), so the
  sweep's scaling can be read against what the cores give at all.

Run: ``python benchmarks/sweep.py [--samples 200] [--stop-time 10] [--rounds 5]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT)]

from flexjoint.build import FMU_DIR
from flexjoint.cli.ranges import parse_vary
from flexjoint.process_exit import run_then_exit
from flexjoint.scenarios.runner import prepare
from flexjoint.studies.executors import LocalPool
from flexjoint.studies.sweep import (
    evaluate_sample,
    make_plan,
    nominal_value,
    sample_table,
)

SINGLE_REPEATS = 7
ROUNDS = 5


def plan_for(samples: int, stop_time: float, fmu_dir: Path, folder: Path):
    """The benchmark's sweep plan: fig8 cut to ``stop_time``, K and J2 within +-30 %."""
    text = (ROOT / "scenarios" / "fig8_step.toml").read_text()
    scenario_file = folder / "fig8_step.toml"
    scenario_file.write_text(text.replace("stop_time = 10.0", f"stop_time = {stop_time}"))
    [(scenario, infos)] = prepare([scenario_file], fmu_dir)
    variations = [parse_vary("plant.K=0.7:1.3"), parse_vary("plant.J2=0.7:1.3")]
    nominals = [nominal_value(scenario, infos, v.name) for v in variations]
    values = sample_table(variations, nominals, samples, seed=1)
    return make_plan(scenario, infos, [v.name for v in variations], values)


def pool_seconds(plan, workers: int) -> float:
    """Wall time of the whole sweep on a fresh pool of ``workers`` processes."""
    start = time.perf_counter()
    LocalPool(workers).run(plan)
    return time.perf_counter() - start


def single_sample_seconds(plan) -> float:
    """The best time of one sample run in this process on a warm master."""
    evaluate_sample(plan, 0)  # extraction and instantiation, not part of a sample
    best = float("inf")
    for repeat in range(SINGLE_REPEATS):
        start = time.perf_counter()
        evaluate_sample(plan, repeat % plan.count)
        best = min(best, time.perf_counter() - start)
    return best


def _spin(_: int) -> int:
    total = 0
    for i in range(3_000_000):
        total += i * i % 7
    return total


def machine_scaling() -> float:
    """How much faster 2 processes do 4 pure-Python loops than 1 process (the ceiling)."""
    import multiprocessing

    start = time.perf_counter()
    for item in range(4):
        _spin(item)
    one = time.perf_counter() - start
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        pool.map(_spin, [0, 1])  # start-up
        start = time.perf_counter()
        pool.map(_spin, range(4))
        two = time.perf_counter() - start
    return one / two


def main() -> None:
    """Measure and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=200)
    parser.add_argument("--stop-time", type=float, default=10.0)
    parser.add_argument("--rounds", type=int, default=ROUNDS,
                        help=f"interleaved rounds of every measurement (default {ROUNDS})")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        plan = plan_for(args.samples, args.stop_time, FMU_DIR, Path(folder))
        rounds = [(single_sample_seconds(plan), pool_seconds(plan, 1), pool_seconds(plan, 2),
                   machine_scaling()) for _ in range(args.rounds)]
    print(f"sweep of fig8_step ({args.stop_time:g} s, 3 runs per sample), {args.samples} "
          f"samples, K and J2 within +-30 %, {args.rounds} interleaved rounds")
    scaling, overhead = [], []
    for k, (single, one, two, ceiling) in enumerate(rounds, 1):
        scaling.append(one / two)
        overhead.append(100 * (one / args.samples / single - 1))
        print(f"round {k}: one sample in process {single * 1e3:6.1f} ms; 1 worker {one:6.2f} s "
              f"({args.samples / one:5.2f} samples/s, overhead {overhead[-1]:+5.1f} %); "
              f"2 workers {two:6.2f} s ({args.samples / two:5.2f} samples/s); ratio "
              f"{scaling[-1]:.2f}; machine ceiling {ceiling:.2f}")
    print(f"ratio 2/1 workers, median of rounds: {statistics.median(scaling):.2f} "
          f"(range {min(scaling):.2f}-{max(scaling):.2f}; target >= 1.7)")
    print(f"machine ceiling, pure-Python loop in 2/1 processes, median: "
          f"{statistics.median(r[3] for r in rounds):.2f}")
    print(f"per-sample overhead of the 1-worker pool, median of rounds: "
          f"{statistics.median(overhead):+.1f} % (range {min(overhead):+.1f} to "
          f"{max(overhead):+.1f} %; target <= 20 %)")


if __name__ == "__main__":
    run_then_exit(main)
