"""The tuner's cost for a whole population at once, on the batch engine.

Differential evolution with deferred updating evaluates a generation's candidates together:
:class:`PopulationCosts` runs each tuning case as one batch (:mod:`flexjoint.batch`) of
``candidates x plants`` lanes and charges every lane the documented cost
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
        self._lanes: dict[tuple[int, int], PlantLanes] = {}  # (case, candidates) -> plants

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
        costs = np.zeros((len(candidates), len(plants)))
        penalties = np.zeros(len(candidates))
        for number, case in enumerate(self.cases):
            case_costs, case_penalties = self._case_costs(number, case, candidates, plants,
                                                          (costs, penalties), parents)
            costs += case_costs
            penalties += case_penalties
        return [self._candidate(row, penalty) for row, penalty in zip(costs, penalties)]

    def _candidate(self, row: np.ndarray, penalty: float = 0.0) -> float:
        """A candidate's cost from its cost on each plant (and, robust with limits, the
        nominal plant's penalty)."""
        if self.plants is None:
            return float(row[0])
        if np.isinf(row).any() or math.isinf(penalty):
            return math.inf
        return float(np.percentile(row, self.percentile)) + float(penalty)

    def _case_costs(self, number: int, case: TuningCase, candidates: list[dict[str, float]],
                    plants: Sequence[Mapping[str, float]],
                    before: tuple[np.ndarray, np.ndarray], parents: np.ndarray | None
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Each lane's cost of one case, (candidates, plants) (``inf`` where stopped), and
        each candidate's penalty at the nominal plant (robust with limits; else 0)."""
        steps = round(case.stop_time / case.h)
        key = (number, len(candidates))
        if key not in self._lanes:
            lanes = [{**case.plant_params, **plant} for _ in candidates for plant in plants]
            self._lanes[key] = PlantLanes(lanes, case.h)
        lane_plants = self._lanes[key]
        params = [{**FIXED, **case.controller_params, **candidate}
                  for candidate in candidates for _ in plants]
        tau = np.zeros(steps)
        for when, value in sorted(case.disturbances):
            tau[first_step_at(when, 0.0, case.h):] = value
        noise = None
        if case.measurement_noise is not None:
            noise = np.asarray(case.measurement_noise, dtype=float)[:steps]
        count = len(candidates) * len(plants)
        time = np.arange(steps + 1) * case.h
        charged = dataclasses.replace(case, limits=()) if self.held else case
        nominal = slice(0, count, len(plants))  # each candidate's first plant
        stop = None
        if parents is not None:
            def stop(rows: int, signals: dict[str, np.ndarray]) -> np.ndarray:
                speeds = signals["omega2"][:rows, :count]
                floors = response_cost_floor(charged, time[:rows], speeds, self.noise)
                floors = floors.reshape(before[0].shape) + before[0]
                penalties = before[1]
                if self.held:
                    penalties = penalties + limit_penalty_floor(case, time[:rows],
                                                                speeds[:, nominal])
                hopeless = np.array([self._candidate(row, penalty) for row, penalty
                                     in zip(floors, penalties)]) > parents
                return np.repeat(hopeless, len(plants))

        encoders = {speed: [encoder] * count for speed, encoder in (case.sensing or {}).items()}
        run = BatchLoop(self.controller, params, lane_plants, case.h, encoders).run(
            steps, omega_ref=case.omega_ref, tau_d2=tau, noise_omega2=noise,
            record=("omega2",), stop=stop, every=STOP_EVERY)
        speeds = run.signals["omega2"]
        costs = [response_cost(charged, run.time, speeds[:, lane], self.noise)
                 for lane in range(count)]
        penalties = np.zeros(len(candidates))
        if self.held:
            penalties = np.array([limit_penalty(case, run.time, speeds[:, lane])
                                  for lane in range(0, count, len(plants))])
        return np.array(costs).reshape(len(candidates), len(plants)), penalties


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
