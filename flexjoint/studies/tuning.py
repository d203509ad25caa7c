"""Controller tuning by global optimisation (scipy's differential evolution), the same for both.

The cost of a candidate is summed over tuning cases (a setpoint step from rest, optionally a
load step later), each simulated with :mod:`flexjoint.fmu.loop.closed_loop` (the gauss-seidel loop
of the FMUs, without FMI):

``J = ITAE + settling_time_s + 0.5 * overshoot_pct``
``    + recovery_time_s + 0.05 * max_deviation_pct``  (cases with a load step)
``    + NOISE_WEIGHT * rms_deviation_pct``  (cases with noise on the measured speed, RMS
after it starts; ``+ 100 * (rms_deviation_pct - limit)`` above a limit, if one is set)
``    + 100 * (metric - limit)``  for each of the case's limits a metric exceeds (its
scenario's requirements, ``flexjoint tune --hold-requirements``; robust tuning holds them at
the case's own plant, :func:`robust_cost`)

where ``ITAE = integral of t * |omega_ref - omega2| / |omega_ref| dt`` over the step part, and
the times and percentages are those of :mod:`flexjoint.scenarios.metrics` (a response that never
settles costs ``UNSETTLED`` seconds).  So the tuner trades speed (ITAE, settling) against
overshoot and against the disturbance's peak and duration.  Both controllers get the same
budget (population, generations, seed): the PID baseline is the best fixed-gain PID this
search finds, not a straw man.

Robust tuning (``plants``) charges a candidate the worst (or a high percentile) of that cost
over a fixed set of sampled plants instead of the nominal one.

The search updates its population once per generation (scipy's ``updating="deferred"``),
and a generation's candidates (times the plants) run together as the lanes of one batch per
case (:mod:`flexjoint.studies.batch_tuning`); each lane is the closed loop above to the bit,
so a candidate costs what :func:`case_cost` and :func:`robust_cost` charge it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import differential_evolution
from scipy.stats import qmc

from flexjoint.batch.sensing import SENSED, scalar_encoder
from flexjoint.cosim.events import first_step_at
from flexjoint.fmu.loop.closed_loop import ClosedLoop
from flexjoint.scenarios.metrics import BAND, response_metrics, vibration_metrics

__all__ = ["BOUNDS", "FIXED", "LIMITABLE", "LOOP_RECORD", "NOISE_WEIGHT", "PID_EQUIVALENT",
           "NoiseTerms", "ScalarCost", "TuningCase", "TuningResult", "case_cost", "case_events",
           "case_metrics", "limit_penalty", "limit_penalty_floor", "response_cost", "response_cost_floor",
           "robust_cost", "robust_plant_set", "simulate_loop", "tune"]

UNSETTLED = 10.0
"""Seconds charged for a settling or recovery time that does not exist within the run."""

BOUNDS: dict[str, dict[str, tuple[float, float]]] = {
    "PID": {"Kp0": (0.0, 5.0), "Ki0": (0.0, 200.0), "Kd0": (0.0, 0.2),
            "k_sync": (0.0, 5.0), "tau_de": (0.0, 0.05)},
}
BOUNDS["FuzzyPID"] = {**BOUNDS["PID"], "q_e": (0.0, 1.0), "q_de": (0.0, 0.05),
                      "s_Kp": (-2.0, 2.0), "s_Ki": (-100.0, 100.0), "s_Kd": (-0.1, 0.1)}
"""The search box of each controller's parameters (SI, as in the FMUs)."""

NOISE_WEIGHT = 1.0
"""Weight of the RMS deviation (%) under measurement noise in the cost."""

LIMIT_PENALTY = 100.0
"""Cost of each percent (or second) above a limit: the RMS deviation's
(:class:`NoiseTerms`), a case's limits (:attr:`TuningCase.limits`)."""

LIMITABLE = ("overshoot_pct", "settling_time_s", "recovery_time_s", "max_deviation_pct",
             "rms_deviation_pct")
"""The metrics a tuning case can be held to an upper limit on (percent or seconds)."""

PID_EQUIVALENT = {"s_Kp": 0.0, "s_Ki": 0.0, "s_Kd": 0.0}
"""With these scales the fuzzy PID's gains stay at Kp0, Ki0, Kd0: it is the PID."""

FIXED = {"u_max": 24.0}
"""Parameters the tuner does not search."""

LOOP_RECORD = ("omega1", "omega2", "e_a", "Kp", "Ki", "Kd", "dKp", "dKi", "dKd", "theta1",
               "theta2")
"""The signals :func:`simulate_loop` records, after ``time``."""


@dataclass(frozen=True)
class TuningCase:
    """One experiment of the cost: a setpoint step from rest, optional load steps and noise
    on the measured speed of joint II (one sample per step).

    ``limits`` are upper limits on metrics of :data:`LIMITABLE` (metric, limit in percent or
    seconds): each unit a response exceeds one by costs :data:`LIMIT_PENALTY`.

    ``sensing``, on the rig (``scenarios/fig10_rig.toml``): the speeds the controller sees
    through an encoder (``omega1``, ``omega2``), each with the encoder's parameters (named as
    in the ``EncoderSpeed`` FMU); None: it sees the plant's speeds.

    ``name`` says where the case comes from (``scenario/run``), for reports.
    """

    omega_ref: float
    stop_time: float
    h: float = 0.005
    disturbances: tuple[tuple[float, float], ...] = ()
    plant_params: Mapping[str, float] = field(default_factory=dict)
    measurement_noise: np.ndarray | None = None
    noise_start: float | None = None
    controller_params: Mapping[str, float] = field(default_factory=dict)
    limits: tuple[tuple[str, float], ...] = ()
    sensing: Mapping[str, Mapping[str, float]] | None = None
    name: str = ""


@dataclass(frozen=True)
class TuningResult:
    """The best parameters found, their cost, and the evaluations spent."""

    controller: str
    params: dict[str, float]
    cost: float
    evaluations: int


@dataclass(frozen=True)
class NoiseTerms:
    """How the cost charges the RMS deviation (%) under measurement noise.

    ``weight`` multiplies it; ``limit``, when given, is a requirement: every percent above
    it costs :data:`LIMIT_PENALTY` more (the start point of ``--start-from`` a PID that meets
    it keeps the search feasible).
    """

    weight: float = NOISE_WEIGHT
    limit: float | None = None

    def cost(self, rms_pct: float) -> float:
        """The noise part of a case's cost."""
        excess = 0.0 if self.limit is None else max(0.0, rms_pct - self.limit)
        return self.weight * rms_pct + LIMIT_PENALTY * excess


def case_cost(controller: str, params: Mapping[str, float], case: TuningCase,
              noise: NoiseTerms = NoiseTerms()) -> float:
    """The documented cost of one case for one parameter set (lower is better)."""
    return response_cost(case, *_response(controller, params, case), noise)


def case_events(case: TuningCase) -> tuple[float | None, float | None]:
    """The time of a case's first load step and of its first event (load step or noise)."""
    load_step = min((when for when, _ in case.disturbances), default=None)
    first_event = min((w for w in (load_step, case.noise_start) if w is not None), default=None)
    return load_step, first_event


def case_metrics(controller: str, params: Mapping[str, float], case: TuningCase
                 ) -> dict[str, float | None]:
    """The metrics of one case for one parameter set: the response's, the spring's
    vibration and the control effort (:mod:`flexjoint.scenarios.metrics`)."""
    loop = ClosedLoop(controller, {**FIXED, **case.controller_params, **params},
                      case.plant_params)
    rows = simulate_loop(loop, case.omega_ref, case.stop_time, case.h, case.disturbances,
                         case.measurement_noise, case.sensing)
    _, first_event = case_events(case)
    t = rows["time"]
    metrics = response_metrics(t, rows["omega2"], case.omega_ref, disturbance=first_event,
                               noise=case.noise_start)
    commands = np.r_[0.0, rows["e_a"][:-1]]  # as the master records them, a row later
    metrics.update(vibration_metrics(t, rows["theta1"] - rows["theta2"], commands,
                                     first_event))
    return metrics


def response_cost(case: TuningCase, t: np.ndarray, y: np.ndarray,
                  noise: NoiseTerms = NoiseTerms()) -> float:
    """The documented cost of one case's response: joint II's speed ``y`` at times ``t``.

    Parameters
    ----------
    case : TuningCase
        The case (its setpoint, events and step).
    t, y : ndarray
        The times ``k h`` and joint II's speed at them, from rest to the case's stop.
    noise : NoiseTerms
        How the RMS deviation under noise is charged.

    Returns
    -------
    float
        Lower is better; infinite when the response is not finite.
    """
    if not np.all(np.isfinite(y)):
        return math.inf
    load_step, first_event = case_events(case)
    m = response_metrics(t, y, case.omega_ref, disturbance=first_event, noise=case.noise_start)
    step = t < first_event - 1e-9 if first_event is not None else np.ones(len(t), bool)
    itae = float(np.sum(t[step] * np.abs(case.omega_ref - y[step]))) * case.h / abs(case.omega_ref)
    cost = itae + 0.5 * m["overshoot_pct"] + _time(m["settling_time_s"])
    if load_step is not None:
        cost += _time(m["recovery_time_s"]) + 0.05 * m["max_deviation_pct"]
    if case.noise_start is not None:
        cost += noise.cost(m["rms_deviation_pct"])
    return cost + _penalty(case.limits, m)


def limit_penalty(case: TuningCase, t: np.ndarray, y: np.ndarray) -> float:
    """What a response pays for exceeding the case's limits: :data:`LIMIT_PENALTY` per
    percent or second above each (the part of :func:`response_cost` its ``limits`` add).

    Parameters
    ----------
    case : TuningCase
        The case and its limits.
    t, y : ndarray
        The times and joint II's speed, as for :func:`response_cost`.

    Returns
    -------
    float
        0 without limits or within them; infinite when the response is not finite.
    """
    if not case.limits:
        return 0.0
    if not np.all(np.isfinite(y)):
        return math.inf
    _, first_event = case_events(case)
    m = response_metrics(t, y, case.omega_ref, disturbance=first_event, noise=case.noise_start)
    return _penalty(case.limits, m)


def _penalty(limits: tuple[tuple[str, float], ...], m: Mapping[str, float | None]) -> float:
    """:data:`LIMIT_PENALTY` times each metric's excess over its limit, summed."""
    total = 0.0
    for metric, limit in limits:
        value = m.get(metric)
        if value is None:  # a time that never comes: UNSETTLED, as the cost charges it
            value = UNSETTLED if metric.endswith("_s") else 0.0
        total += LIMIT_PENALTY * max(0.0, value - limit)
    return total


def response_cost_floor(case: TuningCase, t: np.ndarray, y: np.ndarray,
                        noise: NoiseTerms = NoiseTerms()) -> np.ndarray:
    """A lower bound of :func:`response_cost` from the start of the responses of many runs.

    Every term of the cost only grows as the run goes on, or is bounded below by what is
    known: the ITAE and the RMS under noise (a partial sum of squares over the whole
    window's count) so far, the overshoot and the largest deviation so far, a settling or
    recovery time no shorter than now (capped at ``UNSETTLED``) while the response is
    outside the band.  The tuner stops a candidate whose bound already exceeds the cost it
    must beat (:mod:`flexjoint.studies.batch_tuning`).

    Parameters
    ----------
    case : TuningCase
        The case.
    t : ndarray (k,)
        The times of the rows known, ``0 .. (k - 1) h``.
    y : ndarray (k, L)
        Joint II's speed in each of ``L`` runs at those times.
    noise : NoiseTerms
        How the RMS deviation under noise is charged.

    Returns
    -------
    ndarray (L,)
        No more than each run's cost (a hair below it: rounding is allowed for); infinite
        where a response is not finite.
    """
    floor, so_far = _floor_terms(case, t, y, noise)
    floor += _penalty_floor(case.limits, so_far)
    floor *= 1.0 - 1e-9
    return np.where(np.isfinite(y).all(axis=0), floor, math.inf)


def limit_penalty_floor(case: TuningCase, t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """A lower bound of :func:`limit_penalty` from the start of the responses of many runs
    (the metrics so far of :func:`response_cost_floor`).

    Parameters
    ----------
    case : TuningCase
        The case and its limits.
    t : ndarray (k,)
        The times of the rows known.
    y : ndarray (k, L)
        Joint II's speed in each of ``L`` runs at those times.

    Returns
    -------
    ndarray (L,)
        No more than each run's penalty; infinite where a response is not finite.
    """
    if not case.limits:
        return np.zeros(y.shape[1])
    _, so_far = _floor_terms(case, t, y, NoiseTerms())
    floor = _penalty_floor(case.limits, so_far) * (1.0 - 1e-9)
    return np.where(np.isfinite(y).all(axis=0), floor, math.inf)


def _penalty_floor(limits: tuple[tuple[str, float], ...], so_far: Mapping[str, np.ndarray]
                   ) -> np.ndarray | float:
    """:func:`_penalty` of lower bounds of the metrics (those known so far)."""
    total: np.ndarray | float = 0.0
    for metric, limit in limits:
        if metric in so_far:
            total = total + LIMIT_PENALTY * np.maximum(0.0, so_far[metric] - limit)
    return total


def _floor_terms(case: TuningCase, t: np.ndarray, y: np.ndarray, noise: NoiseTerms
                 ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The cost floor without the limits, and a lower bound of each metric it charges."""
    r = case.omega_ref
    scale = abs(r)
    band = BAND * scale
    load_step, first_event = case_events(case)
    step = t < first_event - 1e-9 if first_event is not None else np.ones(len(t), bool)
    error = np.abs(r - y)
    rows = round(case.stop_time / case.h) + 1
    whole = len(t) >= rows  # every row of the run known
    floor = np.sum(t[step, None] * error[step], axis=0) * case.h / scale
    so_far: dict[str, np.ndarray] = {}  # a lower bound of each metric the cost charges
    if step.any():
        so_far["overshoot_pct"] = np.maximum(
            0.0, np.max(math.copysign(1.0, r) * (y[step] - r), axis=0)) / scale * 100.0
        so_far["settling_time_s"] = _entry_floor(t[step], error[step], band, t[0],
                                                 whole or not step[-1])
        floor += 0.5 * so_far["overshoot_pct"] + so_far["settling_time_s"]
    if load_step is not None:
        after = t >= first_event - 1e-9
        if after.any():
            so_far["max_deviation_pct"] = np.max(error[after], axis=0) / scale * 100.0
            so_far["recovery_time_s"] = np.maximum(
                0.0, _entry_floor(t[after], error[after], band, first_event, whole))
            floor += 0.05 * so_far["max_deviation_pct"] + so_far["recovery_time_s"]
    if case.noise_start is not None:
        total = round(case.stop_time / case.h) + 1 - first_step_at(case.noise_start, 0.0, case.h)
        after = t >= case.noise_start - 1e-9
        rms = np.sqrt(np.sum(error[after] ** 2, axis=0) / max(total, 1)) / scale * 100.0
        excess = 0.0 if noise.limit is None else np.maximum(0.0, rms - noise.limit)
        floor += noise.weight * rms + LIMIT_PENALTY * excess
        so_far["rms_deviation_pct"] = rms
    return floor, so_far


def _entry_floor(t: np.ndarray, error: np.ndarray, band: float, start: float, complete: bool
                 ) -> np.ndarray:
    """A lower bound of a settling (or recovery) time from ``start``, from the rows so far
    of the part it is measured on: the last entry into the band so far
    (:func:`flexjoint.scenarios.metrics.settle_time`, which a later exit only delays), or the
    time now while outside it (``UNSETTLED`` once the part is ``complete``: it never
    settles); at most ``UNSETTLED``."""
    now = t[-1]
    deviation = error - band
    outside = deviation > 0.0
    count = len(t)
    last = count - 1 - np.argmax(outside[::-1], axis=0)  # last row outside (if any)
    anywhere = outside.any(axis=0)
    entry = np.full(error.shape[1], t[0])
    inside_now = anywhere & (last < count - 1)
    lanes = np.flatnonzero(inside_now)
    if lanes.size:
        k = last[lanes]
        d0, d1 = deviation[k, lanes], deviation[k + 1, lanes]
        entry[lanes] = t[k] + (t[k + 1] - t[k]) * d0 / (d0 - d1)
    entry = np.where(anywhere & ~inside_now, start + UNSETTLED if complete else now, entry)
    return np.minimum(entry - start, UNSETTLED)


def tune(controller: str, cases: Sequence[TuningCase], *, population: int = 50,
         maxiter: int = 40, seed: int = 1,
         progress: Callable[[int, float], None] | None = None,
         plants: Sequence[Mapping[str, float]] | None = None, percentile: float = 100.0,
         workers: int = 1, noise: NoiseTerms = NoiseTerms(),
         start_points: Sequence[Mapping[str, float]] = ()) -> TuningResult:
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
    plants : sequence of mappings, optional
        Robust tuning: plant parameter sets (name -> SI value, over each case's own).  The
        cost of a candidate is then the ``percentile`` of its summed case cost over these
        plants (100: the worst plant).
    percentile : float
        See ``plants``.
    workers : int
        Processes evaluating the population (each a share of its candidates).  The
        population is updated once per generation (scipy's ``updating="deferred"``) and
        each generation runs as one batch per case on the batch engine
        (:mod:`flexjoint.studies.batch_tuning`), so ``workers`` does not change the result.
    noise : NoiseTerms
        Weight of the RMS deviation under noise, and an optional limit on it.
    start_points : sequence of mappings
        Parameter sets put into the initial population in place of its first members (a
        PID's parameters given to the fuzzy PID start it from the equivalent fuzzy PID, see
        :data:`PID_EQUIVALENT`); differential evolution keeps the best member, so the result
        costs no more than any of them.

    Returns
    -------
    TuningResult
    """
    names = list(BOUNDS[controller])
    objective = ScalarCost(controller, tuple(names), tuple(cases),
                           None if plants is None else tuple(dict(p) for p in plants),
                           percentile, noise)
    generation = [0]

    def callback(intermediate_result) -> None:
        generation[0] += 1
        evaluator.generation(intermediate_result.population_energies)
        if progress is not None:
            progress(generation[0], float(intermediate_result.fun))

    bounds = np.array([BOUNDS[controller][n] for n in names])
    unit = qmc.LatinHypercube(d=len(names), seed=seed).random(population)
    initial = bounds[:, 0] + unit * (bounds[:, 1] - bounds[:, 0])
    for row, point in enumerate(start_points[:population]):
        given = {**(PID_EQUIVALENT if controller == "FuzzyPID" else {}), **point}
        initial[row] = [np.clip(given.get(n, initial[row][k]), *bounds[k])
                        for k, n in enumerate(names)]
    from flexjoint.studies.batch_tuning import PopulationCosts, PopulationMap

    costs = PopulationCosts(controller, names, cases, objective.plants, percentile, noise)
    with PopulationMap(costs, workers) as evaluator:
        result = differential_evolution(objective, bounds, init=initial, maxiter=maxiter,
                                        seed=seed, tol=1e-10, polish=False,
                                        callback=callback, updating="deferred",
                                        workers=evaluator)
    best = {**FIXED, **cases[0].controller_params, **dict(zip(names, result.x.tolist()))}
    return TuningResult(controller, best, float(result.fun), int(result.nfev))


@dataclass(frozen=True)
class ScalarCost:
    """The cost of a parameter vector on the scalar closed loop, case by case: what the
    batch search charges (:mod:`flexjoint.studies.batch_tuning`), computed one candidate at
    a time (picklable; the reference the batch search is held to)."""

    controller: str
    names: tuple[str, ...]
    cases: tuple[TuningCase, ...]
    plants: tuple[dict[str, float], ...] | None
    percentile: float
    noise: NoiseTerms

    def __call__(self, vector: np.ndarray) -> float:
        params = dict(zip(self.names, vector.tolist()))
        if self.plants is None:
            return sum(case_cost(self.controller, params, case, self.noise)
                       for case in self.cases)
        return robust_cost(self.controller, params, self.cases, self.plants, self.percentile,
                           self.noise)


def robust_cost(controller: str, params: Mapping[str, float], cases: Sequence[TuningCase],
                plants: Sequence[Mapping[str, float]], percentile: float = 100.0,
                noise: NoiseTerms = NoiseTerms()) -> float:
    """The ``percentile`` (100: the worst) over ``plants`` of the summed cost of ``cases``.

    Each plant's parameters go over each case's own plant parameters.  A plant whose
    response is not finite makes the cost infinite, whatever the percentile.  Cases with
    limits hold them at their own plant (:func:`robust_plant_set`): the percentile is of
    the costs without the limits over the nominal plant and ``plants``, and the nominal
    plant's :func:`limit_penalty` is added.
    """
    plants = robust_plant_set(cases, plants)
    free = [dataclasses.replace(case, limits=()) for case in cases]
    costs = [sum(case_cost(controller, params, dataclasses.replace(
        case, plant_params={**case.plant_params, **plant}), noise) for case in free)
        for plant in plants]
    penalty = sum(limit_penalty(case, *_response(controller, params, case)) for case in cases)
    if any(math.isinf(c) for c in costs) or math.isinf(penalty):
        return math.inf
    return float(np.percentile(costs, percentile)) + penalty


def robust_plant_set(cases: Sequence[TuningCase], plants: Sequence[Mapping[str, float]]
                     ) -> list[Mapping[str, float]]:
    """The plants robust tuning runs: ``plants``, after the cases' own (``{}``) when a case
    has limits (the requirements hold at the nominal plant, the cost's percentile over
    all)."""
    if any(case.limits for case in cases):
        return [{}, *plants]
    return list(plants)


def _response(controller: str, params: Mapping[str, float], case: TuningCase
              ) -> tuple[np.ndarray, np.ndarray]:
    """The times and joint II's speed of one case's run (the rows :func:`case_cost` reads)."""
    loop = ClosedLoop(controller, {**FIXED, **case.controller_params, **params},
                      case.plant_params)
    rows = simulate_loop(loop, case.omega_ref, case.stop_time, case.h, case.disturbances,
                         case.measurement_noise, case.sensing)
    return rows["time"], rows["omega2"]


def simulate_loop(loop: ClosedLoop, omega_ref: float, stop_time: float, h: float = 0.005,
                  disturbances: Sequence[tuple[float, float]] = (),
                  measurement_noise: np.ndarray | None = None,
                  sensing: Mapping[str, Mapping[str, float]] | None = None) -> np.ndarray:
    """Run the core loop from rest; return a structured array ``time`` + :data:`LOOP_RECORD`.

    Parameters
    ----------
    loop : ClosedLoop
        Reset before the run.
    omega_ref : float
        Setpoint of joint II (rad/s), held from t = 0.
    stop_time, h : float
        Length of the run and communication step (s).
    disturbances : sequence of (time, tau_d2)
        Steps of ``tau_d2``, each from the first step at or after its time (the master's rule,
        :func:`flexjoint.cosim.events.first_step_at`).
    measurement_noise : ndarray, optional
        Added to the speed of joint II that the controller sees, one value per step.
    sensing : mapping, optional
        The rig: speeds (``omega1``, ``omega2``) the controller sees through an encoder, each
        with its parameters (:attr:`TuningCase.sensing`).  The encoders (the core's
        ``Encoder``) sample the joints' angles at ``t_k``, in the mapping's order, and the
        controller sees their estimates (noise added to joint II's), as the master's
        gauss-seidel run of the rig's FMUs.

    Returns
    -------
    ndarray
        Row k holds the plant at ``t_k = k h`` and the command and gains computed at ``t_k``
        (applied on ``[t_k, t_k + h)``; the last row repeats them).  From a step the plant
        discards (its result not finite) or an encoder refuses (a count beyond 2**53) on, the
        rows are NaN.  The master records that command one row later, with the plant state
        it produced.
    """
    loop.reset()
    steps = round(stop_time / h)
    tau = np.zeros(steps)
    for when, value in sorted(disturbances):
        tau[first_step_at(when, 0.0, h):] = value
    e_a, gains = 0.0, (0.0,) * 6
    sensors = [(speed, SENSED[speed], scalar_encoder(params))
               for speed, params in (sensing or {}).items()]
    rows = []
    for k in range(steps + 1):
        state = loop.plant.state_list()
        theta1, omega1, theta2, omega2, _ = state
        if k < steps:
            measured, refused = {}, False
            for speed, column, sensor in sensors:  # the encoders sample first
                problem, count, count_speed, measured[speed] = sensor.next_sample(
                    state[column], h)
                refused = refused or bool(problem)
                sensor.take(count, count_speed)
            seen = measured.get("omega2")
            if measurement_noise is not None:
                seen = (omega2 if seen is None else seen) + float(measurement_noise[k])
            out = None if refused else loop.step(omega_ref, float(tau[k]), h,
                                                 measured_omega2=seen,
                                                 measured_omega1=measured.get("omega1"))
            if out is None:  # refused or discarded: the run ends here, as NaN
                rows += [(j * h, *[math.nan] * len(LOOP_RECORD)) for j in range(k, steps + 1)]
                break
            e_a, gains = out.e_a, out.gains
        rows.append((k * h, omega1, omega2, e_a, gains[3], gains[4], gains[5], *gains[:3],
                     theta1, theta2))
    return np.array(rows, dtype=[("time", float)] + [(n, float) for n in LOOP_RECORD])


def _time(value: float | None) -> float:
    return UNSETTLED if value is None else value
