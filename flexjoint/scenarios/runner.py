"""Running a scenario: each run as one master simulation, then its metrics.

This is the scenario layer between a checked :class:`~flexjoint.scenarios.schema.Scenario`
and the :class:`~flexjoint.cosim.master.Master`: it turns each run into an
:class:`~flexjoint.cosim.master.Experiment` (the FMU files, the wiring, the events, and for an
open-loop run the constant voltage of ``flexjoint.fmu.plant.core.steady_state_voltage``), runs
it and measures it.  One master serves every run, so each FMU is extracted once.

For a tuner: :func:`prepare` once, then for each candidate ``run_scenario(scenario, infos,
master, parameters={"controller.Kp0": ...})`` on one long-lived :class:`Master` (its
instances are reset, not rebuilt), or :func:`experiment_for` and ``master.simulate`` for a
single run, measured with :func:`run_metrics`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flexjoint.build import ensure_built
from flexjoint.cosim.master import Experiment, Master, SimulationError
from flexjoint.cosim.names import instance_of, split_name, values_of
from flexjoint.errors import UserError
from flexjoint.fmu.plant.variables import MODEL_NAME as PLANT_MODEL
from flexjoint.scenarios.checks import FmuInfo, buildable_models, check_against_fmus
from flexjoint.scenarios.metrics import (
    METRIC_NAMES,
    Metrics,
    metric_unit,
    open_loop_metrics,
    response_metrics,
    vibration_metrics,
)
from flexjoint.scenarios.schema import Run, Scenario, load_scenario

__all__ = ["CONTROLLER_INSTANCE", "RunResult", "experiment_for", "metrics_document",
           "prepare", "run_metrics", "run_scenario"]

CONTROLLER_INSTANCE = "controller"
"""The instance whose model ``metrics.json`` reports as a run's ``controller``."""


@dataclass(frozen=True)
class RunResult:
    """One finished run: its spec, the recorded rows (time first), its metrics and the units
    of its columns (``instance.variable`` -> unit, as the FMUs declare them)."""

    run: Run
    controller: str | None
    rows: np.ndarray
    metrics: dict[str, float | None]
    units: dict[str, str] = field(default_factory=dict)


def prepare(paths: Iterable[str | Path], fmu_dir: Path
            ) -> list[tuple[Scenario, dict[str, dict[str, FmuInfo]]]]:
    """Load and check scenario files, building the FMUs they use when missing or outdated.

    Parameters
    ----------
    paths : iterable of str or Path
        Scenario files.
    fmu_dir : Path
        The FMU folder.

    Returns
    -------
    list of (Scenario, dict)
        Each scenario with its runs' FMUs (run -> instance -> FmuInfo).

    Raises
    ------
    UserError
        Every problem of every file, on one line; nothing is run or written.
    """
    scenarios = [load_scenario(path) for path in paths]
    ensure_built(Path(fmu_dir), buildable_models(scenarios))
    prepared, problems = [], []
    for scenario in scenarios:
        infos, found = check_against_fmus(scenario, Path(fmu_dir))
        prepared.append((scenario, infos))
        problems += found
    if problems:
        raise UserError("; ".join(problems))
    return prepared


def experiment_for(scenario: Scenario, run: Run, infos: Mapping[str, FmuInfo],
                   ordering: str | None = None,
                   parameters: Mapping[str, float] | None = None) -> Experiment:
    """The master's experiment for one run.

    Parameters
    ----------
    scenario : Scenario
        The checked scenario.
    run : Run
        One of its runs.
    infos : mapping
        Instance -> FmuInfo of this run.
    ordering : str, optional
        Overrides the scenario's ordering.
    parameters : mapping, optional
        ``instance.variable`` -> value (SI) on top of the run's, applied where this run's
        FMU has the variable (a tuner's candidate: ``controller.Kp0``).

    Returns
    -------
    Experiment
    """
    inputs = dict(run.inputs)
    extra = {k: v for k, v in (parameters or {}).items() if _exists(k, infos)}
    if run.steady_state_input:
        inputs[run.steady_state_input] = _steady_state_value(
            scenario, run, infos, {**run.parameters, **extra})
    return Experiment(
        instances={name: info.path for name, info in infos.items()},
        connections=run.connections, parameters={**run.parameters, **extra}, inputs=inputs,
        steps=run.steps, noises=run.noises, start_time=scenario.start_time,
        stop_time=scenario.stop_time, step_size=scenario.step_size,
        ordering=ordering or scenario.ordering, record=_record(scenario, infos))


def run_scenario(scenario: Scenario, infos: Mapping[str, Mapping[str, FmuInfo]],
                 master: Master, ordering: str | None = None,
                 on_run: Callable[[RunResult], Any] | None = None,
                 parameters: Mapping[str, float] | None = None) -> list[RunResult]:
    """Run every run of a scenario on ``master`` and measure it.

    Parameters
    ----------
    scenario : Scenario
        A checked scenario.
    infos : mapping
        Run -> instance -> FmuInfo, from :func:`prepare`.
    master : Master
        The master (it keeps the FMUs loaded for the next call).
    ordering : str, optional
        Overrides the scenario's ordering.
    on_run : callable, optional
        Called with each finished run (progress display).
    parameters : mapping, optional
        Overrides for every run, see :func:`experiment_for`.

    Returns
    -------
    list of RunResult

    Raises
    ------
    UserError
        An FMU refused a call; the message names the file, the run and the FMU's log.
    """
    results = []
    for run in scenario.runs:
        experiment = experiment_for(scenario, run, infos[run.name], ordering, parameters)
        try:
            rows = master.simulate(experiment)
        except (SimulationError, ValueError) as exc:  # ValueError: a check missed a case
            raise UserError(f"{scenario.source}: runs.{run.name}: {exc}") from None
        controller = infos[run.name].get(CONTROLLER_INSTANCE)
        result = RunResult(run, controller.model_name if controller else None, rows,
                           run_metrics(scenario, run, rows, _plant_of(infos[run.name])),
                           _units(rows, infos[run.name]))
        results.append(result)
        if on_run is not None:
            on_run(result)
    return results


def run_metrics(scenario: Scenario, run: Run, rows: np.ndarray | Mapping[str, np.ndarray],
                plant: str | None = None) -> Metrics:
    """The metrics of one run.

    Parameters
    ----------
    scenario : Scenario
        The scenario (its setpoint and metrics output).
    run : Run
        The run (its events).
    rows : numpy.ndarray or mapping
        The run's recorded rows; or its signals by column name (``time`` and the recorded
        columns), each a stack of many lanes' runs (one per row), measured all at once (see
        :mod:`flexjoint.scenarios.metrics`).
    plant : str, optional
        The instance of the plant, for a scenario without setpoint and metrics output.

    Returns
    -------
    dict
        With a setpoint and a metrics output,
        :func:`flexjoint.scenarios.metrics.response_metrics`, and with ``plant``'s angles and
        voltage recorded :func:`flexjoint.scenarios.metrics.vibration_metrics`; without, and
        with both speeds of ``plant`` recorded,
        :func:`flexjoint.scenarios.metrics.open_loop_metrics`; else empty.
    """
    recorded = set(rows.dtype.names) if isinstance(rows, np.ndarray) else set(rows)
    read = metric_signals(scenario, plant)
    if scenario.metrics_output is not None and scenario.setpoint is not None:
        metrics = response_metrics(rows["time"], rows[scenario.metrics_output],
                                   scenario.setpoint.value, run.first_event(), run.noise_start())
        signals = read[1:]
        if plant is not None and set(signals) <= recorded:
            metrics.update(vibration_metrics(rows["time"], rows[signals[0]] - rows[signals[1]],
                                             rows[signals[2]], run.first_event()))
        return metrics
    if plant is None or not set(read) <= recorded:
        return {}
    return open_loop_metrics(rows["time"], rows[read[0]], rows[read[1]])


def metric_signals(scenario: Scenario, plant: str | None) -> tuple[str, ...]:
    """The columns :func:`run_metrics` reads, where recorded: with a setpoint and a metrics
    output, that output and ``plant``'s angles and voltage (``theta1``, ``theta2``,
    ``e_a``); without, ``plant``'s two speeds (``omega1``, ``omega2``)."""
    if scenario.metrics_output is not None and scenario.setpoint is not None:
        return (scenario.metrics_output,
                *(f"{plant}.{name}" for name in ("theta1", "theta2", "e_a")))
    return f"{plant}.omega1", f"{plant}.omega2"


def _plant_of(infos: Mapping[str, FmuInfo]) -> str | None:
    """The instance of the plant FMU in a run, if there is exactly one."""
    plants = [name for name, info in infos.items() if info.model_name == PLANT_MODEL]
    return plants[0] if len(plants) == 1 else None


def metrics_document(scenario: Scenario, results: Iterable[RunResult]) -> dict[str, Any]:
    """``metrics.json``: ``{"scenario": NAME, "runs": {RUN: {...}}}``.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    results : iterable of RunResult
        Its finished runs.

    Returns
    -------
    dict
        JSON-ready; a missing time is None (``null``).  Beside ``scenario`` and ``runs``:
        ``units``, the unit of each metric reported (when any is), and in a run's object
        ``paper``, the paper's figures for that run (when the scenario gives them).
    """
    results = list(results)
    document: dict[str, Any] = {"scenario": scenario.name}
    reported = [m for m in METRIC_NAMES if any(m in r.metrics for r in results)]
    if reported:
        output_unit = next((r.units[scenario.metrics_output] for r in results
                            if scenario.metrics_output in r.units), None)
        document["units"] = {m: metric_unit(m, output_unit) for m in reported}
    runs = {}
    for result in results:
        runs[result.run.name] = {"controller": result.controller, **result.metrics}
        if result.run.paper:
            runs[result.run.name]["paper"] = dict(result.run.paper)
    document["runs"] = runs
    return document


def _record(scenario: Scenario, infos: Mapping[str, FmuInfo]) -> list[str] | None:
    if scenario.record is None:
        return None
    names = [name for name in scenario.record if _exists(name, infos)]
    judged = [scenario.metrics_output] if scenario.metrics_output else []
    judged += [name for name in scenario.judged_signals() if _exists(name, infos)]
    names += [name for name in dict.fromkeys(judged) if name not in names]
    return names


def _units(rows: np.ndarray, infos: Mapping[str, FmuInfo]) -> dict[str, str]:
    """The declared unit of each recorded column that has one."""
    units = {}
    for name in rows.dtype.names[1:]:
        instance, _, variable = name.partition(".")
        found = infos[instance].variables.get(variable) if instance in infos else None
        if found is not None and found[2]:
            units[name] = found[2]
    return units


def _exists(name: str, infos: Mapping[str, FmuInfo]) -> bool:
    instance, variable = split_name(name)
    return instance in infos and variable in infos[instance].variables


def _steady_state_value(scenario: Scenario, run: Run, infos: Mapping[str, FmuInfo],
                        parameters: Mapping[str, float]) -> float:
    """The constant plant voltage giving the setpoint speed in steady state (the plant core), for
    the plant with ``parameters`` (``instance.variable`` -> value) over its start values."""
    from flexjoint.fmu.plant.core import steady_state_voltage

    instance = instance_of(run.steady_state_input)
    params = infos[instance].start_values()
    params.update(values_of(instance, parameters))
    return steady_state_voltage(params, scenario.setpoint.value)
