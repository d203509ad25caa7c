"""Controller tuning by global optimisation (scipy's differential evolution), the same for both.

The cost of a candidate is summed over tuning cases (a setpoint step from rest, optionally a
load step later), each simulated with :mod:`flexjoint.closed_loop` (the gauss-seidel loop of
the FMUs, without FMI):

``J = ITAE + settling_time_s + 0.5 * overshoot_pct``
``    + recovery_time_s + 0.05 * max_deviation_pct``  (cases with a load step)
``    + rms_deviation_pct``  (cases with noise on the measured speed, RMS after it starts)

where ``ITAE = integral of t * |omega_ref - omega2| / |omega_ref| dt`` over the step part, and
the times and percentages are those of :mod:`flexjoint.metrics` (a response that never
settles costs ``UNSETTLED`` seconds).  So the tuner trades speed (ITAE, settling) against
overshoot and against the disturbance's peak and duration.  Both controllers get the same
budget (population, generations, seed): the PID baseline is the best fixed-gain PID this
search finds, not a straw man.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import differential_evolution
from scipy.stats import qmc

from .closed_loop import ClosedLoop, simulate_loop
from .metrics import response_metrics

__all__ = ["BOUNDS", "FIXED", "TuningCase", "TuningResult", "case_cost", "tune"]

UNSETTLED = 10.0
"""Seconds charged for a settling or recovery time that does not exist within the run."""

BOUNDS: dict[str, dict[str, tuple[float, float]]] = {
    "PID": {"Kp0": (0.0, 5.0), "Ki0": (0.0, 200.0), "Kd0": (0.0, 0.2),
            "k_sync": (0.0, 5.0), "tau_de": (0.0, 0.05)},
}
BOUNDS["FuzzyPID"] = {**BOUNDS["PID"], "q_e": (0.0, 1.0), "q_de": (0.0, 0.05),
                      "s_Kp": (-2.0, 2.0), "s_Ki": (-100.0, 100.0), "s_Kd": (-0.1, 0.1)}
"""The search box of each controller's parameters (SI, as in the FMUs)."""

FIXED = {"u_max": 24.0}
"""Parameters the tuner does not search."""


@dataclass(frozen=True)
class TuningCase:
    """One experiment of the cost: a setpoint step from rest, optional load steps and noise
    on the measured speed of joint II (one sample per step)."""

    omega_ref: float
    stop_time: float
    h: float = 0.005
    disturbances: tuple[tuple[float, float], ...] = ()
    plant_params: Mapping[str, float] = field(default_factory=dict)
    measurement_noise: np.ndarray | None = None
    noise_start: float | None = None
    controller_params: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class TuningResult:
    """The best parameters found, their cost, and the evaluations spent."""

    controller: str
    params: dict[str, float]
    cost: float
    evaluations: int


def case_cost(controller: str, params: Mapping[str, float], case: TuningCase) -> float:
    """The documented cost of one case for one parameter set (lower is better)."""
    loop = ClosedLoop(controller, {**FIXED, **case.controller_params, **params},
                      case.plant_params)
    rows = simulate_loop(loop, case.omega_ref, case.stop_time, case.h, case.disturbances,
                         case.measurement_noise)
    t, y = rows["time"], rows["omega2"]
    if not np.all(np.isfinite(y)):
        return math.inf
    load_step = min((when for when, _ in case.disturbances), default=None)
    first_event = min((w for w in (load_step, case.noise_start) if w is not None), default=None)
    m = response_metrics(t, y, case.omega_ref, disturbance=first_event, noise=case.noise_start)
    step = t < first_event - 1e-9 if first_event is not None else np.ones(len(t), bool)
    itae = float(np.sum(t[step] * np.abs(case.omega_ref - y[step]))) * case.h / abs(case.omega_ref)
    cost = itae + 0.5 * m["overshoot_pct"] + _time(m["settling_time_s"])
    if load_step is not None:
        cost += _time(m["recovery_time_s"]) + 0.05 * m["max_deviation_pct"]
    if case.noise_start is not None:
        cost += m["rms_deviation_pct"]
    return cost


def tune(controller: str, cases: Sequence[TuningCase], *, population: int = 50,
         maxiter: int = 40, seed: int = 1,
         progress: Callable[[int, float], None] | None = None) -> TuningResult:
    """Search the controller's parameters in :data:`BOUNDS` by differential evolution.

    Parameters
    ----------
    controller : {"FuzzyPID", "PID"}
    cases : sequence of TuningCase
        The experiments whose costs are summed.
    population, maxiter, seed : int
        Members of the population (the same absolute number whatever the number of
        parameters, so both controllers get the same evaluations), generations, seed.
    progress : callable, optional
        Called after each generation with (generation, best cost).

    Returns
    -------
    TuningResult
    """
    names = list(BOUNDS[controller])
    count = [0]

    def objective(vector: np.ndarray) -> float:
        count[0] += 1
        params = dict(zip(names, vector.tolist()))
        return sum(case_cost(controller, params, case) for case in cases)

    generation = [0]

    def callback(intermediate_result) -> None:
        generation[0] += 1
        if progress is not None:
            progress(generation[0], float(intermediate_result.fun))

    bounds = np.array([BOUNDS[controller][n] for n in names])
    unit = qmc.LatinHypercube(d=len(names), seed=seed).random(population)
    initial = bounds[:, 0] + unit * (bounds[:, 1] - bounds[:, 0])
    result = differential_evolution(objective, bounds, init=initial, maxiter=maxiter,
                                    seed=seed, tol=1e-10, polish=False, callback=callback)
    best = {**FIXED, **cases[0].controller_params, **dict(zip(names, result.x.tolist()))}
    return TuningResult(controller, best, float(result.fun), count[0])


def _time(value: float | None) -> float:
    return UNSETTLED if value is None else value
