"""The co-simulation master: FMI 2.0 co-simulation FMUs through fmpy, at one fixed step.

It knows FMI and the wiring, never physics: any FMI 2.0 co-simulation FMU works.  A
:class:`Master` keeps each FMU extracted once and each instance alive across simulations
(an instance is reset with ``fmi2Reset`` and initialized again), so a tuner can run many
short simulations on one master.

Orderings (docs/scenarios.md, "Orderings"):

``gauss-seidel``
    Instances step one after the other in the experiment's order; an instance's inputs come
    from the outputs its sources have at that moment, so with the order controller, plant
    the command computed from the outputs at ``t`` acts on ``[t, t + h)``.
``jacobi``
    All inputs are set from the outputs of the last communication point, then every
    instance steps (libcosim's fixed-step master does this).

The result is a numpy structured array, ``time`` first, then one column per recorded
``instance.variable``: row 0 after initialization, row ``k`` after the ``k``-th step.  An
output is its value at the row's time; an input is the value held over the step that ended
there (row 0: its start value).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Self

import numpy as np
from fmpy.fmi1 import FMICallException

from flexjoint.cosim.events import NoiseEvent, StepEvent, whole_steps
from flexjoint.cosim.fmi_host import ExtractedFmu, FmuInstance
from flexjoint.cosim.names import ORDERINGS
from flexjoint.cosim.stepping import OK_STATUS, SimulationError, StepPlan, refusal

__all__ = ["Experiment", "Master", "SimulationError", "refusal"]



@dataclass(frozen=True)
class Experiment:
    """Everything one simulation needs.  Values are SI; variables are ``instance.variable``.

    Attributes
    ----------
    instances : mapping
        Instance name -> FMU file, in stepping order.
    connections : mapping
        Input -> the output that feeds it.
    parameters : mapping
        Values set before initialization ends (parameters, or start values of any variable).
    inputs : mapping
        Held values of unconnected inputs (before any step event).
    steps, noises : sequences of StepEvent, NoiseEvent
        The events.
    start_time, stop_time, step_size : float
        The run, s; ``stop_time - start_time`` is a whole number of steps.
    ordering : str
        One of :data:`ORDERINGS`.
    record : sequence of str, optional
        The variables to record; None records every input and output of every instance.
    """

    instances: Mapping[str, str | Path]
    connections: Mapping[str, str] = field(default_factory=dict)
    parameters: Mapping[str, float] = field(default_factory=dict)
    inputs: Mapping[str, float] = field(default_factory=dict)
    steps: Sequence[StepEvent] = ()
    noises: Sequence[NoiseEvent] = ()
    start_time: float = 0.0
    stop_time: float = 10.0
    step_size: float = 0.005
    ordering: str = "gauss-seidel"
    record: Sequence[str] | None = None

    def step_count(self) -> int:
        """The number of communication steps from start to stop."""
        return round((self.stop_time - self.start_time) / self.step_size)


class Master:
    """Hosts FMU instances across simulations; use as a context manager or call :meth:`close`.

    Examples
    --------
    >>> with Master() as master:                                   # doctest: +SKIP
    ...     rows = master.simulate(Experiment({"plant": "fmus/FlexibleJointPlant.fmu"},
    ...                                       inputs={"plant.e_a": 22.0}, stop_time=1.0))
    """

    def __init__(self) -> None:
        """Start with no FMU loaded."""
        self._fmus: dict[Path, ExtractedFmu] = {}
        self._instances: dict[tuple[str, Path], FmuInstance] = {}
        self._used: set[tuple[str, Path]] = set()

    def simulate(self, experiment: Experiment) -> np.ndarray:
        """Run one simulation; return the recorded variables as a structured array.

        Parameters
        ----------
        experiment : Experiment
            The FMUs, wiring, events, times and the variables to record.

        Returns
        -------
        numpy.ndarray
            Structured, ``time`` first, one row per communication point.

        Raises
        ------
        ValueError
            A name that is not a variable of the right kind of the experiment's instances,
            a step event on a connected input, bad times or ordering.
        SimulationError
            An FMU refused a call (its logged errors are in the message).
        """
        _check_times(experiment)
        instances = {name: self._instance(name, path)
                     for name, path in experiment.instances.items()}
        plan = StepPlan(experiment, instances)
        for name, instance in instances.items():
            _initialize(name, instance, experiment, plan.start_values(name))
        return plan.run()

    def _instance(self, name: str, path: str | Path) -> FmuInstance:
        path = Path(path).resolve()
        key = (name, path)
        if path not in self._fmus:
            self._fmus[path] = ExtractedFmu(path)
        if key not in self._instances:
            self._instances[key] = self._fmus[path].instantiate(name)
        elif key in self._used:
            self._reset(key)
        self._used.add(key)
        instance = self._instances[key]
        instance.log.clear()
        instance.time = 0.0
        return instance

    def _reset(self, key: tuple[str, Path]) -> None:
        instance = self._instances[key]
        try:
            status = instance.slave.fmi2Reset(instance.slave.component)
        except FMICallException:
            status = 3
        if status > OK_STATUS:  # an FMU that cannot reset gets a fresh instance
            _free(instance)
            self._instances[key] = self._fmus[key[1]].instantiate(key[0])

    def close(self) -> None:
        """Free every instance and delete the extracted files."""
        for instance in self._instances.values():
            _free(instance)
        for fmu in self._fmus.values():
            fmu.close()
        self._instances.clear()
        self._fmus.clear()
        self._used.clear()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _check_times(experiment: Experiment) -> None:
    e = experiment
    if e.ordering not in ORDERINGS:
        raise ValueError(f"ordering '{e.ordering}' is not one of {', '.join(ORDERINGS)}")
    if not (e.step_size > 0 and e.stop_time > e.start_time):
        raise ValueError("the experiment needs step_size > 0 and stop_time > start_time")
    if whole_steps(e.start_time, e.stop_time, e.step_size) is None:
        raise ValueError("stop_time - start_time is not a whole number of steps")


def _initialize(name: str, instance: FmuInstance, experiment: Experiment,
                values: dict[str, float]) -> None:
    try:
        instance.initialize(experiment.start_time, experiment.stop_time, values)
    except FMICallException as exc:
        raise SimulationError(refusal(name, instance, experiment.start_time, exc)) from None
    if instance.errors():
        raise SimulationError(refusal(name, instance, experiment.start_time,
                                       "fmi2ExitInitializationMode"))


def _free(instance: FmuInstance) -> None:
    try:
        instance.free()
    except FMICallException:
        pass
