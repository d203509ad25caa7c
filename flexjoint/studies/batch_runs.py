"""A scenario's runs on the batch engine: the lanes of many samples, measured as the FMUs are.

The batch engine (:mod:`flexjoint.batch`) runs the model cores, not FMU files, so it runs
exactly the scenarios whose runs are the closed loop of the shipped scenarios (or the plant
alone): a ``plant`` instance of the model ``FlexibleJointPlant`` and, stepped before it, a
``controller`` instance of ``FuzzyPID`` or ``PID``, wired as the loop (``plant.e_a =
controller.e_a``, ``controller.omega2 = plant.omega2``, ``controller.omega1 =
plant.omega1``), in gauss-seidel order; or the rig of ``scenarios/fig10_rig.toml``, where
instances of ``EncoderSpeed``, stepped before the controller, measure one joint's speed each
in place of the plant (``enc2.theta = plant.theta2``, ``controller.omega2 = enc2.omega``;
``enc1`` likewise for joint I; :func:`encoders_of`).  :func:`unsupported` names everything
else a scenario holds (an FMU given by path, another instance or wiring, the jacobi ordering,
...): a sweep refuses it instead of running something else.

Each lane gets what the master would give its FMUs: the FMUs' start values (so FMUs built
with baked parameters are honoured), the run's parameters and the sample's values (of the
plant, the controller and the encoders alike); the held inputs and the events' schedules of
:func:`flexjoint.cosim.events.input_schedule` (the master's very noise samples, on the
controller's speeds and on the encoders' angles too); the voltage of ``steady_state_input``
from the plant core.
The signals the metrics read are recorded as the master records them (its rows, one lane
per column) and measured by the runner's :func:`~flexjoint.scenarios.runner.run_metrics`,
a block of lanes at once (each lane's numbers those of a call on its rows alone).
"""

from __future__ import annotations

import dataclasses
import json
import math
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from flexjoint.batch.loop import BatchLoop
from flexjoint.batch.plant import PlantLanes
from flexjoint.batch.sensing import SENSED, EncoderLanes
from flexjoint.cosim.events import input_schedule
from flexjoint.cosim.names import split_name, values_of
from flexjoint.fmu.plant.core import STATE_NAMES, steady_state_voltage
from flexjoint.scenarios.checks import FmuInfo
from flexjoint.scenarios.schema import Run, Scenario

if TYPE_CHECKING:
    from flexjoint.studies.sweep import SampleResult, SweepPlan

__all__ = ["DEFAULT_CHUNK", "ENCODER_MODEL", "LOOP_CONNECTIONS", "LaneResult",
           "encoders_of", "evaluate_samples", "exact_start_values", "loop_connections",
           "run_lanes", "unsupported"]

DEFAULT_CHUNK = 500
"""The most samples of a sweep one batch runs (its records of a 10 s run take some 40 MB)."""

_METRICS_BLOCK = 32
"""Lanes measured together (one per row): a block's signals stay in the processor's cache."""

PLANT, CONTROLLER = "plant", "controller"
ENCODER_MODEL = "EncoderSpeed"
"""The model of an instance that measures a joint's speed for the controller (the rig)."""
_MODELS = {PLANT: ("FlexibleJointPlant",), CONTROLLER: ("FuzzyPID", "PID")}
LOOP_CONNECTIONS = {"plant.e_a": "controller.e_a", "controller.omega2": "plant.omega2",
                    "controller.omega1": "plant.omega1"}
"""The wiring of a closed-loop run the batch engine runs (without encoders)."""

_INPUTS = ("plant.e_a", "plant.tau_d2", "controller.omega_ref", "controller.omega2",
           "controller.omega1")
_OUTPUTS = tuple(f"plant.{name}" for name in STATE_NAMES)
_RECORDED = (*_OUTPUTS, "plant.e_a")


@dataclass(frozen=True)
class LaneResult:
    """One lane's run: its metrics, or why it stopped (a step its plant discarded)."""

    metrics: dict[str, float | None]
    error: str | None = None


def exact_start_values(infos: Mapping[str, Mapping[str, FmuInfo]]
                       ) -> dict[str, dict[str, FmuInfo]]:
    """``infos`` with each FMU's parameter start values as the FMU holds them.

    A model description gives a start value to 16 digits, the FMU works with the exact
    value it was built with (``start_values.json`` in its resources, baked values
    included); the batch engine must too, to equal the FMUs.

    Parameters
    ----------
    infos : mapping
        Run -> instance -> FmuInfo of FMUs ``flexjoint build`` made.

    Returns
    -------
    dict
        The same, each FmuInfo's variables with the exact start values.
    """
    exact: dict[Path, FmuInfo] = {}
    out = {}
    for run, instances in infos.items():
        out[run] = {}
        for name, info in instances.items():
            if info.path not in exact:
                exact[info.path] = _with_exact_starts(info)
            out[run][name] = exact[info.path]
    return out


def _with_exact_starts(info: FmuInfo) -> FmuInfo:
    with zipfile.ZipFile(info.path) as archive:
        found = [n for n in archive.namelist() if n.endswith("/start_values.json")]
        if len(found) != 1:
            return info
        starts = json.loads(archive.read(found[0])).get(info.model_name, {})
    variables = {name: (c, t, u, float(starts[name]) if name in starts else start)
                 for name, (c, t, u, start) in info.variables.items()}
    return dataclasses.replace(info, variables=variables)


def encoders_of(run: Run) -> dict[str, str]:
    """The encoders of a run: the speed each measures for the controller -> its instance.

    An encoder is an instance of :data:`ENCODER_MODEL` whose ``omega`` feeds the
    controller's ``omega1`` or ``omega2``, in the run's stepping order.  Whether the rest of
    the wiring is the rig's is :func:`loop_connections`' and :func:`unsupported`'s to say.

    Parameters
    ----------
    run : Run
        A run of a checked scenario.

    Returns
    -------
    dict
        ``"omega1"`` and/or ``"omega2"`` -> instance (empty: the controller sees the plant).
    """
    fed = {source.partition(".")[0]: split_name(target)[1]
           for target, source in run.connections.items()
           if target in (f"{CONTROLLER}.{speed}" for speed in SENSED)
           and source.partition(".")[2] == "omega"}
    return {fed[name]: name for name, fmu in run.fmus.items()
            if fmu == ENCODER_MODEL and name in fed}


def loop_connections(encoders: Mapping[str, str]) -> dict[str, str]:
    """The wiring of the loop with these encoders (:func:`encoders_of`), each sampling the
    angle of the joint whose speed it measures (``enc2.theta = plant.theta2``)."""
    wiring = dict(LOOP_CONNECTIONS)
    for speed, instance in encoders.items():
        wiring[f"{CONTROLLER}.{speed}"] = f"{instance}.omega"
        wiring[f"{instance}.theta"] = f"{PLANT}.theta{speed[-1]}"
    return wiring


def _inputs(run: Run) -> tuple[str, ...]:
    """The inputs the batch engine schedules in a run: the loop's and its encoders' angles."""
    return (*_INPUTS, *(f"{instance}.theta" for instance in encoders_of(run).values()))


def unsupported(scenario: Scenario, infos: Mapping[str, Mapping[str, FmuInfo]],
                ordering: str | None = None) -> list[str]:
    """What of a scenario the batch engine cannot run, one line each naming the feature.

    Parameters
    ----------
    scenario : Scenario
        A checked scenario.
    infos : mapping
        Run -> instance -> FmuInfo.
    ordering : str, optional
        The ordering the sweep overrides the scenario's with.

    Returns
    -------
    list of str
        Empty when every run is a loop (or a plant alone) the engine models.
    """
    source = scenario.source
    problems = []
    if (ordering or scenario.ordering) != "gauss-seidel":
        where = f"--ordering {ordering}" if ordering else f"{source}: ordering"
        problems.append(f"{where}: the {ordering or scenario.ordering} ordering "
                        "(the batch engine steps the loop in gauss-seidel order)")
    if scenario.metrics_output not in _OUTPUTS:
        problems.append(f"{source}: metrics.output: {scenario.metrics_output} (the batch "
                        f"engine measures an output of the plant: {', '.join(_OUTPUTS)})")
    for run in scenario.runs:
        problems += _run_problems(scenario, run, infos[run.name])
    return problems


def _run_problems(scenario: Scenario, run: Run, infos: Mapping[str, FmuInfo]) -> list[str]:
    where = f"{scenario.source}: runs.{run.name}"
    problems = []
    controlled = CONTROLLER in run.fmus
    encoders = encoders_of(run) if controlled else {}
    for instance, fmu in run.fmus.items():
        if fmu.endswith(".fmu"):
            problems.append(f"{where}: fmus.{instance} = {fmu!r}: an FMU given by path (the "
                            "batch engine runs the model cores, not FMU files)")
        elif fmu not in _MODELS.get(instance, ()) and instance not in encoders.values():
            problems.append(f"{where}: fmus.{instance} = {fmu!r}: an instance the batch "
                            "engine does not model (it models plant = FlexibleJointPlant, "
                            "controller = FuzzyPID or PID and, stepped before the controller, "
                            f"{ENCODER_MODEL} instances that measure its omega1 or omega2)")
    if PLANT not in run.fmus:
        problems.append(f"{where}: fmus: no plant instance (the batch engine runs the plant)")
    order = [*(name for name in run.fmus if name in encoders.values()), CONTROLLER, PLANT]
    if controlled and list(run.fmus) != order:
        problems.append(f"{where}: fmus: the stepping order {', '.join(run.fmus)} (the batch "
                        "engine steps the encoders, the controller, then the plant)")
    wiring = loop_connections(encoders) if controlled else {}
    if dict(run.connections) != wiring:
        shown = ", ".join(f"{k} = {v}" for k, v in run.connections.items()) or "none"
        problems.append(f"{where}: connections: {shown} (the batch engine runs "
                        + ("the loop plant.e_a = controller.e_a, controller.omega2 = "
                           "plant.omega2 or ENC.omega with ENC.theta = plant.theta2 (an "
                           f"{ENCODER_MODEL}), controller.omega1 likewise)" if controlled
                           else "the plant alone without connections)"))
    for name in run.parameters:
        instance, variable = split_name(name)
        info = infos.get(instance)
        if info is None or info.variables.get(variable, ("",))[0] != "parameter":
            problems.append(f"{where}: parameters.{name}: not a parameter of the cores (the "
                            "batch engine sets parameters only)")
    inputs = _inputs(run)
    for event in (*run.steps, *run.noises):
        if event.variable not in inputs or split_name(event.variable)[0] not in run.fmus:
            problems.append(f"{where}: events: an event on {event.variable} (the batch engine "
                            f"schedules {', '.join(inputs)})")
    if run.steady_state_input not in (None, "plant.e_a") or (
            run.steady_state_input and controlled):
        problems.append(f"{where}: steady_state_input: {run.steady_state_input} (the batch "
                        "engine holds plant.e_a of a plant alone)")
    return problems


def evaluate_samples(plan: SweepPlan, samples: Sequence[int]) -> list[SampleResult]:
    """A sweep's samples on the batch engine: every run of the scenario as one batch.

    Parameters
    ----------
    plan : SweepPlan
        The sweep (its scenario, the FMUs' start values, the sample table).
    samples : sequence of int
        The samples, the lanes of each batch.

    Returns
    -------
    list of SampleResult
        In the order of ``samples``: each run's metrics, or the error of the first run (in
        the scenario's order) that a lane's FMU would have refused, as the FMU engine gives
        them.
    """
    from flexjoint.studies.sweep import SampleResult, _reseeded

    scenario = plan.scenario
    indices = list(samples)
    values = [dict(zip(plan.names, plan.values[i].tolist())) for i in indices]
    reseeded = [_reseeded(scenario, i).runs for i in indices]
    metrics: list[dict[str, dict[str, float | None]]] = [{} for _ in indices]
    errors: list[str | None] = [None] * len(indices)
    plants: dict[tuple, PlantLanes] = {}
    for number, run in enumerate(scenario.runs):
        lanes = run_lanes(scenario, run, plan.infos[run.name], values,
                          [runs[number] for runs in reseeded], plants=plants)
        for k, lane in enumerate(lanes):
            if lane.error is not None and errors[k] is None:
                errors[k] = lane.error
            metrics[k][run.name] = lane.metrics
    return [SampleResult(i, {} if error else m, error)
            for i, m, error in zip(indices, metrics, errors)]


def run_lanes(scenario: Scenario, run: Run, infos: Mapping[str, FmuInfo],
              samples: Sequence[Mapping[str, float]], runs_of_samples: Sequence[Run],
              plant: str | None = PLANT, plants: dict[tuple, PlantLanes] | None = None
              ) -> list[LaneResult]:
    """Run one run of a scenario for many samples at once; measure each lane.

    Parameters
    ----------
    scenario : Scenario
        A scenario :func:`unsupported` finds nothing in.
    run : Run
        One of its runs.
    infos : mapping
        Instance -> FmuInfo of this run (start values, the FMUs' parameters).
    samples : sequence of mappings
        Each lane's ``instance.variable`` values over the run's parameters.
    runs_of_samples : sequence of Run
        Each lane's copy of ``run`` (its noise seeds, see :func:`flexjoint.studies.sweep`).
    plant : str, optional
        The plant's instance, for the runner's metrics.
    plants : dict, optional
        Plants of earlier batches by their parameters, reused (with the matrices their
        integrators have computed) when a run has the same; filled with this run's.

    Returns
    -------
    list of LaneResult
        In the order of ``samples``.
    """
    from flexjoint.scenarios.runner import experiment_for, metric_signals, run_metrics

    h, start = scenario.step_size, scenario.start_time
    steps = round((scenario.stop_time - start) / h)
    controlled = CONTROLLER in run.fmus
    encoders = encoders_of(run) if controlled else {}
    lane_plants, controllers = [], []
    lane_encoders: dict[str, list[dict[str, float]]] = {speed: [] for speed in encoders}
    for sample in samples:
        given = {**run.parameters, **sample}
        lane_plants.append({**infos[PLANT].start_values(), **values_of(PLANT, given)})
        controllers.append({**infos[CONTROLLER].start_values(),
                            **values_of(CONTROLLER, given)} if controlled else {})
        for speed, instance in encoders.items():
            lane_encoders[speed].append({**infos[instance].start_values(),
                                         **values_of(instance, given)})
    sensing = {speed: EncoderLanes(lane_encoders[speed], h, name=instance)
               for speed, instance in encoders.items()}
    model = infos[CONTROLLER].model_name if controlled else None
    key = (h, *(tuple(sorted(p.items())) for p in lane_plants))
    if plants is not None and key in plants:
        loop = BatchLoop(model, controllers, plants[key], h, sensing)
    else:
        loop = BatchLoop(model, controllers, lane_plants, h, sensing)
        if plants is not None:
            plants[key] = loop.plants
    kept = experiment_for(scenario, run, infos).record  # what the master records (None: all)
    read = set(metric_signals(scenario, plant))  # what the metrics read of it
    columns = [name for name in _RECORDED if (kept is None or name in kept) and name in read]
    schedules = {}
    for name in _inputs(run):
        if split_name(name)[0] in run.fmus:
            schedules[name] = _schedules(name, run, runs_of_samples, infos, lane_plants,
                                         scenario, steps)
    angles = {f"noise_theta{speed[-1]}": schedules[f"{instance}.theta"]
              for speed, instance in encoders.items()}
    batch = loop.run(steps, omega_ref=schedules.get("controller.omega_ref", 0.0),
                     tau_d2=schedules["plant.tau_d2"], e_a=schedules["plant.e_a"],
                     noise_omega2=schedules.get("controller.omega2"),
                     noise_omega1=schedules.get("controller.omega1"), **angles,
                     record=[split_name(name)[1] for name in columns],
                     e_a_start=_start_of_e_a(run, infos, schedules["plant.e_a"]))
    time = start + h * np.arange(steps + 1)
    results: list[LaneResult | None] = [None] * len(samples)
    for lane, (k, instance, reason) in batch.discarded.items():
        model = infos[instance].model_name
        what = (f"refused: {reason}" if model == ENCODER_MODEL  # before it steps
                else f"discarded: {reason}; the state is unchanged")
        text = (f"instance '{instance}' refused fmi2DoStep at t = {start + k * h:g} s: "
                f"[Error] {model} '{instance}': doStep {what}")
        results[lane] = LaneResult({}, (  # the master's and the FMU shell's words
            f"{scenario.source}: runs.{run.name}: {' '.join(text.split())}"))
    whole = [lane for lane, result in enumerate(results) if result is None]
    for first in range(0, len(whole), _METRICS_BLOCK):  # the runner's metrics of stacks
        block = whole[first:first + _METRICS_BLOCK]
        signals = {name: np.ascontiguousarray(batch.signals[split_name(name)[1]][:, block].T)
                   for name in columns}
        stacked = run_metrics(scenario, run, {"time": time, **signals}, plant)
        for row, lane in enumerate(block):
            results[lane] = LaneResult({name: None if math.isnan(v := float(values[row]))
                                        else v for name, values in stacked.items()})
    return results


def _start_of_e_a(run: Run, infos: Mapping[str, FmuInfo], schedule: np.ndarray | None
                  ) -> float | np.ndarray:
    """``plant.e_a`` in the master's row 0: the value set at initialization (a held or
    scheduled input's first value), else the FMU's start value."""
    if "plant.e_a" not in run.connections and schedule is not None:
        return schedule[0]
    return float(infos[PLANT].variables["e_a"][3] or 0.0)


def _schedules(name: str, run: Run, runs_of_samples: Sequence[Run],
               infos: Mapping[str, FmuInfo], plants: Sequence[Mapping[str, float]],
               scenario: Scenario, steps: int) -> np.ndarray | None:
    """The values of one input over each step and lane, as the master schedules them: held
    value (0 for a connected input, whose schedule is an offset) plus steps and noise."""
    h, start = scenario.step_size, scenario.start_time
    connected = name in run.connections
    if connected and not any(e.variable == name for e in run.noises):
        return None
    columns = []
    for lane, lane_run in enumerate(runs_of_samples):
        if connected:
            base = 0.0
        elif name == run.steady_state_input:
            base = steady_state_voltage(plants[lane], scenario.setpoint.value)
        elif name in run.inputs:
            base = float(run.inputs[name])
        else:
            instance, variable = split_name(name)
            base = float(infos[instance].variables[variable][3] or 0.0)
        steps_here = [e for e in lane_run.steps if e.variable == name]
        noises = [e for e in lane_run.noises if e.variable == name]
        columns.append(input_schedule(base, steps_here, noises, start, h, steps))
    if all(np.array_equal(columns[0], c) for c in columns[1:]):
        return columns[0]
    return np.stack(columns, axis=1)
