"""The tuner's cost for a whole population at once, on the batch engine.

Differential evolution with deferred updating evaluates a generation's candidates together:
:class:`PopulationCosts` runs the tuning cases as batches (:mod:`flexjoint.batch`) of
``candidates x plants`` lanes per case, the cases with the same step and sensing in one batch
(each lane stops at its own case's end), and charges every lane the documented cost
(:func:`flexjoint.studies.tuning.response_cost`, the cost of
:func:`~flexjoint.studies.tuning.case_cost` on the same rows), summed over the cases and,
for robust tuning, taken as the percentile over the plants (infinite when a plant's response
is not).  Each lane is the scalar closed loop to the bit (``tests/test_batch.py``; on the
rig, the loop with the case's encoders, ``tests/test_batch_encoder.py``), so a candidate
costs what :func:`~flexjoint.studies.tuning.case_cost` and
:func:`~flexjoint.studies.tuning.robust_cost` charge it.

:class:`PopulationMap` is the map-like that scipy's ``workers`` takes: it hands the whole
population to :class:`PopulationCosts`, in this process or split into contiguous chunks of
candidates over worker processes; the lanes do not depend on each other, so the costs do
not depend on the split.

A trial of a generation replaces its parent (member ``i`` of the population) only when it
costs no more; once the cost it has run up (a lower bound of its final cost,
:func:`flexjoint.studies.tuning.response_cost_floor`) exceeds its parent's, it cannot, and
its lanes stop there (cost ``inf``).  The search is the same, step for step: every trial
that could be accepted runs to the end, and the population, its costs and the result are
those of the trials run whole.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import multiprocessing
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Self

import numpy as np

from flexjoint.batch.loop import BatchLoop
from flexjoint.batch.plant import PlantLanes
from flexjoint.cosim.events import first_step_at
from flexjoint.errors import UserError
from flexjoint.studies.tuning import (
    FIXED,
    NoiseTerms,
    TuningCase,
    limit_penalty,
    limit_penalty_floor,
    response_cost,
    response_cost_floor,
    robust_plant_set,
)

__all__ = ["STOP_EVERY", "PopulationCosts", "PopulationMap"]

STOP_EVERY = 25
"""Steps between two looks at whether a candidate can still beat its parent."""


class PopulationCosts:
    """The cost of each of many parameter vectors (see the module docstring).

    Parameters
    ----------
    controller : {"FuzzyPID", "PID"}
    names : sequence of str
        The searched parameters, in the order of a vector's entries.
    cases : sequence of TuningCase
    plants : sequence of mappings, optional
        Robust tuning: plant parameters over each case's own; None: each case's own plant.
    percentile : float
        Of the cost over the plants (100: the worst).
    noise : NoiseTerms, optional
        How the RMS deviation under noise is charged (default ``NoiseTerms()``).
    """

    def __init__(self, controller: str, names: Sequence[str], cases: Sequence[TuningCase],
                 plants: Sequence[Mapping[str, float]] | None = None,
                 percentile: float = 100.0, noise: NoiseTerms | None = None) -> None:
        self.controller = controller
        self.names = tuple(names)
        self.cases = tuple(cases)
        self.plants = None if plants is None else tuple(
            dict(p) for p in robust_plant_set(cases, plants))
        # robust tuning with limits: the plants are the nominal one (first) and the sampled
        # ones; the cost's percentile is over them without the limits, plus the nominal
        # plant's penalty (flexjoint.studies.tuning.robust_cost)
        self.held = self.plants is not None and any(case.limits for case in cases)
        self.percentile = percentile
        self.noise = noise or NoiseTerms()
        self._lanes: dict[tuple[tuple[int, ...], int], PlantLanes] = {}  # (cases, candidates)
        self._groups = _case_groups(self.cases)

    def __call__(self, vectors: Iterable[np.ndarray], parents: np.ndarray | None = None
                 ) -> list[float]:
        """The cost of each vector (a candidate's values of :attr:`names`).

        With ``parents`` (the cost each candidate must not exceed to replace its parent in
        the population), a candidate whose cost is certain to exceed it (its
        :func:`~flexjoint.studies.tuning.response_cost_floor` does) is stopped there and
        costs ``inf``: differential evolution rejects it either way.
        """
        candidates = [dict(zip(self.names, np.asarray(v, dtype=float).tolist()))
                      for v in vectors]
        plants = self.plants or ({},)
        shape = (len(candidates), len(plants))
        case_costs: dict[int, np.ndarray] = {}
        case_penalties: dict[int, np.ndarray] = {}
        for group in self._groups:
            known = (sum(case_costs.values(), np.zeros(shape)),
                     sum(case_penalties.values(), np.zeros(len(candidates))))
            for number, (group_costs, penalties) in zip(group, self._group_costs(
                    group, candidates, plants, known, parents)):
                case_costs[number], case_penalties[number] = group_costs, penalties
        costs, penalties = np.zeros(shape), np.zeros(len(candidates))
        for number in range(len(self.cases)):  # summed in the cases' order
            costs += case_costs[number]
            penalties += case_penalties[number]
        return [self._candidate(row, penalty) for row, penalty in zip(costs, penalties)]

    def _candidate(self, row: np.ndarray, penalty: float = 0.0) -> float:
        """A candidate's cost from its cost on each plant (and, robust with limits, the
        nominal plant's penalty)."""
        if self.plants is None:
            return float(row[0])
        if np.isinf(row).any() or math.isinf(penalty):
            return math.inf
        return float(np.percentile(row, self.percentile)) + float(penalty)

    def _group_costs(self, group: tuple[int, ...], candidates: list[dict[str, float]],
                     plants: Sequence[Mapping[str, float]],
                     known: tuple[np.ndarray, np.ndarray], parents: np.ndarray | None
                     ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Each case's lane costs (candidates, plants) (``inf`` where stopped) and each
        candidate's penalty at the nominal plant (robust with limits; else 0), for the cases
        ``group`` run as one batch (:class:`_GroupRun`)."""
        cases = [self.cases[number] for number in group]
        key = (group, len(candidates))
        if key not in self._lanes:
            self._lanes[key] = PlantLanes([{**case.plant_params, **plant} for case in cases
                                           for _ in candidates for plant in plants],
                                          cases[0].h)
        return _GroupRun(self, cases, len(candidates), len(plants), known, parents).run(
            self._lanes[key], candidates)

def _case_groups(cases: Sequence[TuningCase]) -> list[tuple[int, ...]]:
    """The cases run as one batch (by their number): those with the same step and the same
    sensing, in the cases' order."""
    groups: dict[tuple, list[int]] = {}
    for number, case in enumerate(cases):
        sensing = tuple(sorted((speed, tuple(sorted(encoder.items())))
                               for speed, encoder in (case.sensing or {}).items()))
        groups.setdefault((case.h, sensing), []).append(number)
    return [tuple(numbers) for numbers in groups.values()]


class _GroupRun:
    """One batch of cases with the same step and sensing, ``candidates x plants`` lanes per
    case, case after case: the inputs of :class:`_GroupLanes`, each lane stopped at its
    case's end, and (with ``parents``) every lane of a candidate stopped once its cost is
    certain to exceed its parent's: the cost ``known`` of its other cases, the whole cost of
    the cases of the batch already ended, the floor of the others so far."""

    def __init__(self, costs: PopulationCosts, cases: Sequence[TuningCase], candidates: int,
                 plants: int, known: tuple[np.ndarray, np.ndarray],
                 parents: np.ndarray | None) -> None:
        self.costs, self.cases = costs, list(cases)
        self.candidates, self.plants = candidates, plants
        self.known, self.parents = known, parents
        self.inputs = _GroupLanes(cases, candidates * plants)
        self.count = self.inputs.count  # lanes per case
        self.charged = [dataclasses.replace(case, limits=()) if costs.held else case
                        for case in cases]
        self.time = np.arange(self.inputs.steps + 1) * cases[0].h
        self.finished: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # once a case ended
        self.halted = np.zeros(self.count * len(cases), dtype=bool)  # before their case ended

    def run(self, lane_plants: PlantLanes, candidates: Sequence[Mapping[str, float]]
            ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Each case's lane costs and penalties (see :meth:`case_costs`)."""
        params = [{**FIXED, **case.controller_params, **candidate}
                  for case in self.cases for candidate in candidates
                  for _ in range(self.plants)]
        encoders = {speed: [encoder] * len(params)
                    for speed, encoder in (self.cases[0].sensing or {}).items()}
        run = BatchLoop(self.costs.controller, params, lane_plants, self.cases[0].h,
                        encoders).run(
            self.inputs.steps, omega_ref=self.inputs.setpoints, tau_d2=self.inputs.loads,
            noise_omega2=self.inputs.noise, record=("omega2",), stop=self.stop,
            every=STOP_EVERY)
        return [self.finished.get(k) or self.case_costs(k, run.signals["omega2"])
                for k in range(len(self.cases))]

    def stop(self, rows: int, signals: dict[str, np.ndarray]) -> np.ndarray:
        """The lanes to stop once ``rows`` are recorded: those whose case has ended, and
        every lane of a candidate that cannot beat its parent."""
        ended = self.inputs.ended(rows)
        if self.parents is None:
            return ended
        floors, penalties = self.known[0].copy(), self.known[1].copy()
        for k in range(len(self.cases)):
            cost, penalty = self._so_far(k, rows, signals["omega2"])
            floors += cost
            penalties += penalty
        hopeless = np.array([self.costs._candidate(row, penalty) for row, penalty
                             in zip(floors, penalties)]) > self.parents
        hopeless = np.tile(np.repeat(hopeless, self.plants), len(self.cases)) & ~ended
        self.halted[hopeless] = True
        return ended | hopeless

    def _so_far(self, k: int, rows: int, recorded: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray | float]:
        """Case ``k``'s lane costs (candidates, plants) and penalties once ``rows`` are
        recorded: whole once it has ended, else their floors."""
        if rows >= self.inputs.rows[k]:
            if k not in self.finished:
                self.finished[k] = self.case_costs(k, recorded, self.halted)
            return self.finished[k]
        case = self.cases[k]
        speeds = recorded[:rows, k * self.count:(k + 1) * self.count]
        floors = response_cost_floor(self.charged[k], self.time[:rows], speeds,
                                     self.costs.noise).reshape(self.candidates, self.plants)
        penalties = (limit_penalty_floor(case, self.time[:rows], speeds[:, ::self.plants])
                     if self.costs.held else 0.0)
        return floors, penalties

    def case_costs(self, k: int, recorded: np.ndarray, stopped: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Case ``k``'s lane costs (candidates, plants) and its penalties at the nominal
        plant from its recorded speeds (a lane ``stopped`` before its case ended: ``inf``,
        its rows there not its own)."""
        rows, first = self.inputs.rows[k], k * self.count
        speeds = recorded[:rows, first:first + self.count]
        lost = (np.zeros(self.count, dtype=bool) if stopped is None
                else stopped[first:first + self.count])
        case, charged, time = self.cases[k], self.charged[k], self.time[:rows]
        costs = [math.inf if lost[lane] else
                 response_cost(charged, time, speeds[:, lane], self.costs.noise)
                 for lane in range(self.count)]
        penalties = np.zeros(self.candidates)
        if self.costs.held:
            penalties = np.array([math.inf if lost[lane] else
                                  limit_penalty(case, time, speeds[:, lane])
                                  for lane in range(0, self.count, self.plants)])
        return np.array(costs).reshape(self.candidates, self.plants), penalties


class _GroupLanes:
    """The input schedules of cases run as one batch, ``count`` lanes each, one after the
    other: each case's setpoint, load steps and noise in its lanes' columns, the rows of the
    longest case.  A case without noise adds ``-0.0`` to the speed its lanes' controller sees
    (every number plus -0.0 is itself), so each lane runs as its case alone."""

    def __init__(self, cases: Sequence[TuningCase], count: int) -> None:
        self.count = count
        self.rows = [round(case.stop_time / case.h) + 1 for case in cases]
        self.steps = max(self.rows) - 1
        columns = len(cases) * count
        self.setpoints = np.broadcast_to(
            np.repeat([case.omega_ref for case in cases], count), (self.steps, columns))
        self.loads = np.zeros((self.steps, len(cases)))
        noise = np.full((self.steps, len(cases)), -0.0)
        for k, case in enumerate(cases):
            for when, value in sorted(case.disturbances):
                self.loads[first_step_at(when, 0.0, case.h):self.rows[k] - 1, k] = value
            if case.measurement_noise is not None:
                values = np.asarray(case.measurement_noise, dtype=float)[:self.rows[k] - 1]
                noise[:len(values), k] = values
        self.loads = np.repeat(self.loads, count, axis=1)
        self.noise = None if all(case.measurement_noise is None for case in cases) else \
            np.repeat(noise, count, axis=1)
        self._ends = np.repeat(self.rows, count)

    def ended(self, rows: int) -> np.ndarray:
        """The lanes whose case has all its rows once ``rows`` are recorded."""
        return self._ends <= rows


class PopulationMap:
    """A map-like for scipy's ``workers``: the population's costs in one batch per chunk.

    Parameters
    ----------
    costs : PopulationCosts
        What a vector costs.
    workers : int
        Processes; 1 evaluates in this process.  Use as a context manager (or call
        :meth:`close`) to end the processes.
    """

    def __init__(self, costs: PopulationCosts, workers: int = 1) -> None:
        self.costs = costs
        self.workers = max(1, workers)
        self.parents: np.ndarray | None = None
        self._pool: Any = None

    def __call__(self, func: Callable[..., float], iterable: Iterable[np.ndarray]
                 ) -> list[float]:
        """The cost of every vector of ``iterable`` (``func`` is the same cost, not called).

        The first call is the initial population; every later one a generation's trials,
        trial ``i`` against member ``i`` of the population (:attr:`parents`).
        """
        vectors = [np.asarray(v, dtype=float) for v in iterable]
        parents = self.parents if self.parents is not None and \
            len(self.parents) == len(vectors) else None
        costs = self._costs(vectors, parents)
        if self.parents is None:  # scipy puts the best member first, as here
            energies = np.array(costs)
            best = int(np.argmin(energies))
            energies[[0, best]] = energies[[best, 0]]
            self.parents = energies
        return costs

    def _costs(self, vectors: list[np.ndarray], parents: np.ndarray | None) -> list[float]:
        if self.workers == 1 or len(vectors) < 2:
            return self.costs(vectors, parents)
        if self._pool is None:
            self._pool = ProcessPoolExecutor(self.workers,
                                             mp_context=multiprocessing.get_context("spawn"),
                                             initializer=_start_worker, initargs=(self.costs,))
        bounds = np.linspace(0, len(vectors), min(self.workers, len(vectors)) + 1).astype(int)
        chunks = [(vectors[a:b], None if parents is None else parents[a:b])
                  for a, b in itertools.pairwise(bounds.tolist())]
        try:
            parts = list(self._pool.map(_evaluate, chunks))
        except BrokenProcessPool as error:
            self.close()
            raise UserError(
                "a worker process of the tuner died (exit while starting or evaluating): a "
                "script that tunes with workers > 1 needs the `if __name__ == \"__main__\":` "
                "guard (the workers are spawned and import it anew); workers=1 tunes in this "
                "process and shows any other error") from error
        return [cost for part in parts for cost in part]

    def generation(self, population_energies: np.ndarray) -> None:
        """The population's costs after a generation: what the next trials must beat."""
        self.parents = np.array(population_energies, dtype=float)

    def close(self) -> None:
        """End the worker processes."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_WORKER: list[PopulationCosts] = []


def _start_worker(costs: PopulationCosts) -> None:
    _WORKER[:] = [costs]


def _evaluate(chunk: tuple[list[np.ndarray], np.ndarray | None]) -> list[float]:
    return _WORKER[0](*chunk)
