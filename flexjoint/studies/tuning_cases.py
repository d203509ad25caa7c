"""Tuning a controller on scenario files: the library behind ``flexjoint tune``.

Each scenario contributes its runs whose ``controller`` instance is the chosen model: the
setpoint step from rest, its ``tau_d2`` step events, its plant parameter overrides and its
measurement noise on ``controller.omega2`` (the very samples the master would add).  A run
is the closed loop (the controller sees the plant's speeds) or the rig of
``scenarios/fig10_rig.toml`` (it sees the estimates of ``EncoderSpeed`` instances stepped
before it, with their parameters from the run: :attr:`TuningCase.sensing`).  The
cost and the search are those of :mod:`flexjoint.studies.tuning`.  Robust tuning searches
over a fixed set of sampled plants (:func:`robust_plants`) for the worst case or a
percentile of the cost.  The result is written as a parameter file (``[FuzzyPID]`` or
``[PID]``) that ``flexjoint build --params`` and scenarios accept.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from flexjoint.atomic import write_text_atomically
from flexjoint.batch.sensing import encoder_values
from flexjoint.cosim.events import input_schedule
from flexjoint.cosim.names import split_name, values_of
from flexjoint.errors import UserError
from flexjoint.fmu.encoder.core import validate as validate_encoder
from flexjoint.fmu.plant.parameters import DEFAULTS as PLANT_DEFAULTS
from flexjoint.fmu.plant.parameters import validate as validate_plant
from flexjoint.params import format_toml, load_parameter_file
from flexjoint.scenarios.schema import Run, Scenario, load_scenario
from flexjoint.studies.batch_runs import ENCODER_MODEL, encoders_of, loop_connections
from flexjoint.studies.sweep import Variation, sample_table
from flexjoint.studies.tuning import (
    BOUNDS,
    LIMITABLE,
    NOISE_WEIGHT,
    NoiseTerms,
    TuningCase,
    TuningResult,
    case_cost,
    case_metrics,
    tune,
)

__all__ = ["DEFAULT_VARIATIONS", "TunedController", "requirement_limits", "robust_plants",
           "start_points", "tune_controller", "tuning_cases", "write_tuned"]

_SUPPORTED_EVENTS = ("plant.tau_d2",)
DEFAULT_VARIATIONS = (Variation("plant.K", 0.7, 1.3), Variation("plant.J2", 0.7, 1.3))
"""The ranges of robust tuning when none is given: the paper's uncertain K and J2, +-30 %."""


@dataclass(frozen=True)
class TunedController:
    """A finished tuning: the result, the cases it was tuned on and the sampled plants."""

    result: TuningResult
    cases: list[TuningCase]
    plants: list[dict[str, float]] | None
    noise: NoiseTerms

    def case_costs(self) -> list[float]:
        """The cost of the tuned parameters on each case (at the case's own plant)."""
        return [case_cost(self.result.controller, self.result.params, case, self.noise)
                for case in self.cases]

    def case_metrics(self) -> list[dict[str, float | None]]:
        """The metrics of the tuned parameters on each case (at the case's own plant): the
        response's, the spring's vibration and the control effort."""
        return [case_metrics(self.result.controller, self.result.params, case)
                for case in self.cases]


def tune_controller(scenarios: Sequence[str | Path], controller: str, *, population: int = 50,
                    generations: int = 40, seed: int = 1, noise_weight: float = NOISE_WEIGHT,
                    rms_limit: float | None = None, start_from: str | Path | None = None,
                    robust: bool = False, variations: Sequence[Variation] | None = None,
                    plants: int = 8, percentile: float = 100.0, workers: int | None = None,
                    hold_requirements: bool = False,
                    on_generation: Callable[[int, float], object] | None = None
                    ) -> TunedController:
    """Tune ``controller`` on the runs of the scenario files that use it.

    Parameters
    ----------
    scenarios : sequence of str or Path
        Scenario files; each run whose ``controller`` instance is ``controller`` is a case.
    controller : {"FuzzyPID", "PID"}
    population, generations, seed : int
        Differential evolution's population (>= 5), generations (>= 1) and seed (>= 0).
    noise_weight : float
        Weight of the RMS deviation (%) under noise in the cost, finite and >= 0.
    rms_limit : float, optional
        A requirement on that RMS deviation (%): every percent above it costs 100.
    start_from : str or Path, optional
        A parameter file ([PID] or [FuzzyPID]) whose values join the initial population.
    robust : bool
        Tune the ``percentile`` of the cost over ``plants`` plants sampled in ``variations``.
    variations : sequence of Variation, optional
        Plant parameter ranges of robust tuning (default :data:`DEFAULT_VARIATIONS`).
    plants : int
        Number of sampled plants (robust tuning), >= 1.
    percentile : float
        Percentile of the cost over the plants, 0..100 (100: the worst plant).
    workers : int, optional
        Processes evaluating candidates (default: the number of cores; 1: this process
        alone).  Worker processes import the main script anew, so a script that calls this
        with more than one worker must do it under ``if __name__ == "__main__":`` (without
        it the workers die starting and the tuning stops with a UserError saying so).
    hold_requirements : bool
        Hold each case to its scenario's requirements on metrics (``[[requirements]]`` with
        a ``metric`` of :data:`~flexjoint.studies.tuning.LIMITABLE` and a ``max``) at the
        case's own plant: each percent or second above a ``max`` costs 100.  Robust
        tuning adds that plant to the sampled ones and charges the percentile of the cost
        without the limits over all of them plus the nominal plant's penalty
        (:func:`~flexjoint.studies.tuning.robust_cost`).  Signal requirements are not held
        (``flexjoint test`` judges them).
    on_generation : callable, optional
        Called after each generation with (generation, best cost).

    Returns
    -------
    TunedController

    Raises
    ------
    UserError
        A bad setting or scenario, or no run using ``controller``.
    """
    _check_settings(population, generations, seed, noise_weight, rms_limit)
    cases = [case for path in scenarios
             for case in tuning_cases(load_scenario(path), controller, hold_requirements)]
    if not cases:
        raise UserError(f"no run of {', '.join(map(str, scenarios))} uses the controller "
                        f"{controller} (fmus.controller = \"{controller}\")")
    sampled = None
    if robust:
        if plants < 1 or not 0.0 <= percentile <= 100.0 or (workers is not None and workers < 1):
            raise UserError("the number of plants and of workers must be >= 1 and the "
                            "percentile within 0..100")
        sampled = robust_plants(variations or DEFAULT_VARIATIONS, cases, plants, seed)
    noise = NoiseTerms(noise_weight, rms_limit)
    starts = start_points(start_from, controller) if start_from is not None else []
    result = tune(controller, cases, population=population, maxiter=generations, seed=seed,
                  progress=on_generation, plants=sampled, percentile=percentile,
                  workers=workers or os.cpu_count() or 1, noise=noise, start_points=starts)
    return TunedController(result, cases, sampled, noise)


def _check_settings(population: int, generations: int, seed: int, noise_weight: float,
                    rms_limit: float | None) -> None:
    for name, value, least in (("population", population, 5), ("generations", generations, 1),
                               ("seed", seed, 0)):
        if value < least:
            raise UserError(f"{name} {value}: must be >= {least} (--{name})")
    if not (math.isfinite(noise_weight) and noise_weight >= 0):
        raise UserError(f"noise weight {noise_weight!r}: a finite number >= 0")
    if rms_limit is not None and not (math.isfinite(rms_limit) and rms_limit > 0):
        raise UserError(f"RMS limit {rms_limit!r}: a finite number > 0 (percent)")


def write_tuned(path: str | Path, tuned: TunedController, header: str = "") -> Path:
    """Write the tuned parameters as a parameter file, ``header`` as its comment lines."""
    text = format_toml({tuned.result.controller: tuned.result.params}, header)
    write_text_atomically(Path(path), text)
    return Path(path)


def start_points(path: str | Path, controller: str) -> list[dict[str, float]]:
    """The values of a parameter file's [PID] or [FuzzyPID] table that the search knows."""
    data = load_parameter_file(Path(path))
    tables = [data[m] for m in ("FuzzyPID", "PID") if m in data]
    if not tables:
        raise UserError(f"{path}: no [PID] or [FuzzyPID] table to start from")
    point = {}
    for name, value in tables[0].items():
        if name in BOUNDS[controller]:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value):
                raise UserError(f"{path}: {name}: {value!r} is not a finite number")
            point[name] = float(value)
    return [point]


def robust_plants(variations: Sequence[Variation], cases: Sequence[TuningCase], count: int,
                  seed: int) -> list[dict[str, float]]:
    """A fixed plant set for robust tuning: ``count`` Latin hypercube samples of the ranges
    (factors of the cases' plant values, else of the plant's defaults)."""
    nominals = []
    for v in variations:
        instance, name = split_name(v.name)
        if instance != "plant" or name not in PLANT_DEFAULTS:
            raise UserError(f"{v.text()}: tuning varies plant parameters "
                            f"(plant.{', plant.'.join(PLANT_DEFAULTS)})")
        values = {case.plant_params.get(name, PLANT_DEFAULTS[name].value) for case in cases}
        if len(values) > 1 and v.relative:
            raise UserError(f"{v.text()}: the tuning cases give plant.{name} "
                            "different values; give an absolute range (abs:LOW:HIGH)")
        nominals.append(values.pop())
    table = sample_table(variations, nominals, count, seed)
    plants = [{split_name(v.name)[1]: float(x) for v, x in zip(variations, row)}
              for row in table]
    for plant in plants:
        for case in cases:  # the plant each case runs: its own parameters, the sample over them
            for problem in validate_plant({**case.plant_params, **plant}):
                raise UserError(f"a sampled plant is impossible: {problem}")
    return plants


def tuning_cases(scenario: Scenario, controller: str, hold_requirements: bool = False
                 ) -> list[TuningCase]:
    """The tuning cases of a scenario's runs that use ``controller``; with
    ``hold_requirements``, each held to the run's requirements on metrics
    (:func:`requirement_limits`)."""
    if scenario.setpoint is None:
        raise UserError(f"{scenario.source}: setpoint: tuning needs a [setpoint]")
    cases = [_case(scenario, run) for run in scenario.runs
             if run.fmus.get("controller") == controller]
    if not hold_requirements:
        return cases
    runs = [run for run in scenario.runs if run.fmus.get("controller") == controller]
    return [dataclasses.replace(case, limits=requirement_limits(scenario, run))
            for case, run in zip(cases, runs)]


def requirement_limits(scenario: Scenario, run: Run) -> tuple[tuple[str, float], ...]:
    """The upper limits a run's metric requirements set, in percent or seconds.

    Parameters
    ----------
    scenario : Scenario
        The scenario whose ``[[requirements]]`` judge the run.
    run : Run
        One of its runs (the scenario's checks make sure it measures each metric).

    Returns
    -------
    tuple of (metric, limit)
        One per requirement on a metric of the run; signal requirements are left out.

    Raises
    ------
    UserError
        A metric requirement the tuner cannot hold: a metric outside
        :data:`~flexjoint.studies.tuning.LIMITABLE`, or a lower bound.
    """
    limits = []
    for requirement in scenario.requirements:
        if requirement.metric is None or run.name not in requirement.runs:
            continue
        where = f"{scenario.source}: {requirement.key} ({requirement.name})"
        metric = requirement.metric
        if metric not in LIMITABLE or requirement.low is not None:
            raise UserError(f"{where}: the tuner holds a metric to a max, of "
                            f"{', '.join(LIMITABLE)}; leave --hold-requirements out or "
                            "change the requirement")
        limits.append((metric, requirement.high * requirement.factor))
    return tuple(limits)


def _case(scenario: Scenario, run: Run) -> TuningCase:
    source = scenario.source
    if scenario.start_time != 0.0:
        raise UserError(f"{source}: start_time: tuning starts from rest at 0")
    for event in run.steps:
        if event.variable not in _SUPPORTED_EVENTS:
            raise UserError(f"{source}: events: a step of {event.variable} cannot be tuned "
                            f"for (supported: {', '.join(_SUPPORTED_EVENTS)})")
    plant = values_of("plant", run.parameters)
    for problem in validate_plant(plant):
        raise UserError(f"{source}: parameters.plant.{problem}")
    controller = values_of("controller", run.parameters)
    for event in run.noises:
        if event.variable != "controller.omega2":
            raise UserError(f"{source}: events: noise on {event.variable} cannot be tuned for "
                            "(supported: controller.omega2)")
    sensing = _sensing(scenario, run)
    steps = round((scenario.stop_time - scenario.start_time) / scenario.step_size)
    noise = input_schedule(0.0, (), run.noises, scenario.start_time, scenario.step_size,
                           steps) if run.noises else None  # the master's very samples
    return TuningCase(scenario.setpoint.value, scenario.stop_time, scenario.step_size,
                      tuple((e.time, e.value) for e in run.steps), plant, noise,
                      run.noise_start(), controller, sensing=sensing,
                      name=f"{scenario.name}/{run.name}")


def _sensing(scenario: Scenario, run: Run) -> dict[str, dict[str, float]] | None:
    """The encoders a run's controller sees the speeds through (None: the plant's speeds);
    a run that is neither the loop nor the rig is refused."""
    where = f"{scenario.source}: runs.{run.name}"
    encoders = encoders_of(run)
    if dict(run.connections) != loop_connections(encoders):
        shown = ", ".join(f"{k} = {v}" for k, v in run.connections.items()) or "none"
        raise UserError(f"{where}: connections: {shown} (tuning runs the loop plant.e_a = "
                        "controller.e_a, controller.omega2 = plant.omega2, controller.omega1 "
                        "= plant.omega1, or the rig: controller.omega2 = ENC.omega with "
                        f"ENC.theta = plant.theta2, ENC an {ENCODER_MODEL}, omega1 likewise)")
    order = [*(name for name in run.fmus if name in encoders.values()), "controller", "plant"]
    if list(run.fmus) != order:
        raise UserError(f"{where}: fmus: {', '.join(run.fmus)} (tuning steps the encoders, "
                        "the controller, then the plant)")
    if not encoders:
        return None
    sensing = {}
    for speed, instance in encoders.items():
        sensing[speed] = encoder_values(values_of(instance, run.parameters))
        for problem in validate_encoder(sensing[speed]):
            raise UserError(f"{scenario.source}: parameters.{instance}.{problem}")
    return sensing
