"""Speed of ``flexjoint tune``: the tuner on the batch engine against the scalar one.

Prints, measured in the same run, for each controller (PID, FuzzyPID) on the shipped tuning
scenarios (``scenarios/tune_nominal.toml`` and ``scenarios/tune_noise.toml``, their cases as
:func:`flexjoint.studies.tuning_cases.tuning_cases` reads them), a nominal tuning and a robust
one over the default sampled plants (``--plants`` 8, K and J2 within +-30 %), each with the
same budget (``--population``, ``--generations``, ``--seed``) two ways, both in this process:

* batch: :func:`flexjoint.studies.tuning_cases.tune_controller`, the tuner of
  ``flexjoint tune``, on one worker: a generation's candidates (times the plants) as the
  lanes of one batch per case, the trials that cannot replace their parent stopped early;
* scalar: scipy's differential evolution with the same settings and initial population,
  each candidate costed on its own on the scalar closed loop
  (:func:`flexjoint.studies.tuning.case_cost`, :func:`~flexjoint.studies.tuning.robust_cost`):
  the search without the batch engine, the nominal one with scipy's immediate updating, the
  robust one with deferred updating.

For each: the evaluations (candidates costed; a robust one runs every case on every plant),
CPU seconds (``time.process_time``: a shared machine's load changes the wall time by a
factor of several, not the CPU time) and wall seconds, the CPU milliseconds per evaluation,
and the best cost.  Then the ratios scalar / batch of the CPU time per evaluation and of the
CPU time of the whole budget (immediate and deferred updating take different paths, so for
the nominal search the first is the like-for-like figure; target >= 10).  Deferred updating
takes the same path both ways and each lane is the scalar loop to the bit, so the robust
searches' best costs must be equal: checked and printed, exit status 1 if not
(``--check-nominal`` runs the scalar nominal search with deferred updating as well and
checks it the same way).

Run: ``python benchmarks/tuning.py [--population 20] [--generations 3] [--plants 8]
[--controller PID --controller FuzzyPID] [--check-nominal]`` (about 7 CPU minutes at the
defaults, most of them the scalar robust searches).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT)]

import numpy as np
from scipy.optimize import differential_evolution
from scipy.stats import qmc

from flexjoint.process_exit import run_then_exit
from flexjoint.scenarios.schema import load_scenario
from flexjoint.studies.batch_tuning import PopulationCosts
from flexjoint.studies.tuning import BOUNDS, ScalarCost, TuningCase, case_cost
from flexjoint.studies.tuning_cases import TunedController, tune_controller, tuning_cases

SCENARIOS = [ROOT / "scenarios" / "tune_nominal.toml", ROOT / "scenarios" / "tune_noise.toml"]
CONTROLLERS = ("PID", "FuzzyPID")
T = TypeVar("T")


@dataclass(frozen=True)
class Timed:
    """One search: its evaluations, CPU and wall seconds, and the best cost it found."""

    evaluations: int
    cpu: float
    wall: float
    cost: float

    @property
    def per_evaluation_ms(self) -> float:
        """CPU milliseconds per evaluation."""
        return 1e3 * self.cpu / self.evaluations


def timed(search: Callable[..., tuple[int, float, T]], *args: object) -> tuple[Timed, T]:
    """Run ``search(*args)`` (its evaluations, best cost and what else it gives) and time it."""
    wall, cpu = time.perf_counter(), time.process_time()
    evaluations, cost, made = search(*args)
    seconds = time.process_time() - cpu, time.perf_counter() - wall
    return Timed(evaluations, *seconds, cost), made


def scalar_search(tuned: TunedController, population: int, generations: int, seed: int,
                  updating: str) -> tuple[int, float, None]:
    """The search of :func:`flexjoint.studies.tuning.tune` (its initial population, seed,
    tolerance, no polish) on the cases, plants and noise terms of ``tuned``, each candidate
    costed by :class:`flexjoint.studies.tuning.ScalarCost` one at a time."""
    controller, plants = tuned.result.controller, tuned.plants
    names = tuple(BOUNDS[controller])
    bounds = np.array([BOUNDS[controller][n] for n in names])
    unit = qmc.LatinHypercube(d=len(names), seed=seed).random(population)
    initial = bounds[:, 0] + unit * (bounds[:, 1] - bounds[:, 0])
    cost = ScalarCost(controller, names, tuple(tuned.cases),
                      None if plants is None else tuple(dict(p) for p in plants), 100.0,
                      tuned.noise)
    result = differential_evolution(cost, bounds, init=initial, maxiter=generations, seed=seed,
                                    tol=1e-10, polish=False, updating=updating, workers=1)
    return int(result.nfev), float(result.fun), None


def batch_search(controller: str, robust: bool, plants: int, population: int,
                 generations: int, seed: int) -> tuple[int, float, TunedController]:
    """The tuner of ``flexjoint tune`` on one worker: its evaluations, cost and tuning."""
    tuned = tune_controller(SCENARIOS, controller, population=population,
                            generations=generations, seed=seed, robust=robust, plants=plants,
                            workers=1)
    return tuned.result.evaluations, tuned.result.cost, tuned


def warm_up(controller: str, cases: Sequence[TuningCase]) -> None:
    """One run of each case on both paths, so neither search pays the first-run costs."""
    middle = {n: 0.5 * (low + high) for n, (low, high) in BOUNDS[controller].items()}
    for case in cases:
        case_cost(controller, middle, case)
    PopulationCosts(controller, tuple(middle), cases)([np.array(list(middle.values()))])


def report(label: str, run: Timed) -> None:
    """One search's line."""
    print(f"  {label:30s} {run.evaluations:5d} {run.cpu:9.2f} {run.wall:9.2f} "
          f"{run.per_evaluation_ms:9.1f}   {run.cost!r}")


def main() -> None:
    """Measure and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--population", type=int, default=20, help="default 20")
    parser.add_argument("--generations", type=int, default=3, help="default 3")
    parser.add_argument("--seed", type=int, default=1, help="default 1")
    parser.add_argument("--plants", type=int, default=8,
                        help="sampled plants of the robust searches (default 8)")
    parser.add_argument("--controller", action="append", choices=CONTROLLERS,
                        help="a controller to measure (repeatable; default both)")
    parser.add_argument("--check-nominal", action="store_true",
                        help="also run the scalar nominal search with deferred updating and "
                             "check its best cost against the batch search's")
    args = parser.parse_args()
    budget = (args.population, args.generations, args.seed)
    print(f"flexjoint tune on {', '.join(p.name for p in SCENARIOS)}: population "
          f"{args.population}, {args.generations} generations, seed {args.seed}; robust over "
          f"{args.plants} plants (K and J2 within +-30 %); one process each")
    failures = []
    for controller in args.controller or CONTROLLERS:
        warm_up(controller, [case for path in SCENARIOS
                             for case in tuning_cases(load_scenario(path), controller)])
        for kind, updating in (("nominal", "immediate"), ("robust", "deferred")):
            batch, tuned = timed(batch_search, controller, kind == "robust", args.plants,
                                 *budget)
            scalar, _ = timed(scalar_search, tuned, *budget, updating)
            runs = len(tuned.cases) * len(tuned.plants or [{}])
            print(f"\n{controller}, {kind} ({runs} loop runs per evaluation):")
            print(f"  {'search':30s} {'evals':>5s} {'CPU s':>9s} {'wall s':>9s} "
                  f"{'CPU ms/ev':>9s}   best cost")
            report("batch (deferred, 1 worker)", batch)
            report(f"scalar ({updating})", scalar)
            checks = [(scalar, updating)]
            if kind == "nominal" and args.check_nominal:
                deferred, _ = timed(scalar_search, tuned, *budget, "deferred")
                report("scalar (deferred)", deferred)
                checks.append((deferred, "deferred"))
            print(f"  ratio scalar / batch: CPU per evaluation "
                  f"{scalar.per_evaluation_ms / batch.per_evaluation_ms:5.1f}, CPU for the "
                  f"budget {scalar.cpu / batch.cpu:5.1f}, wall {scalar.wall / batch.wall:5.1f} "
                  f"(target >= 10)")
            for run, mode in checks:
                if mode == "deferred":
                    same = run.cost == batch.cost
                    print(f"  best cost, deferred updating: batch {batch.cost!r}, scalar "
                          f"{run.cost!r}: {'equal' if same else 'DIFFERENT'}")
                    if not same:
                        failures.append(f"{controller} {kind}")
    if failures:
        print(f"\nthe batch and scalar searches disagree: {', '.join(failures)}")
        raise SystemExit(1)


if __name__ == "__main__":
    run_then_exit(main)
