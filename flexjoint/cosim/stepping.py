"""The stepping loop of the master: one simulation's wiring resolved to arrays, then stepped.

:class:`StepPlan` checks the names of an experiment against its instances, works out what
is set and read at each step, and runs the loop in the experiment's ordering.  Per step and
instance it makes at most one ``fmi2SetReal`` (the inputs that change: connected or with
events), one ``fmi2DoStep`` and one ``fmi2GetReal`` (the outputs that feed others or are
recorded), through preallocated ctypes arrays.  A recorded input is taken from the values
the master set, not read back.
"""

from __future__ import annotations

import ctypes
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from fmpy.fmi1 import FMICallException

from flexjoint.cosim.events import input_schedule
from flexjoint.cosim.fmi_host import FmuInstance
from flexjoint.cosim.names import split_name

if TYPE_CHECKING:
    from flexjoint.cosim.master import Experiment

__all__ = ["OK_STATUS", "SimulationError", "StepPlan", "refusal"]

OK_STATUS = 1
"""The highest FMI status that is not a refusal (fmi2Warning)."""


class SimulationError(RuntimeError):
    """An FMU refused a call; the message names the instance, the time and what it logged."""


def refusal(name: str, instance: FmuInstance, time: float, what: object) -> str:
    """The message of a :class:`SimulationError`: who refused what, when, and its log."""
    logged = "; ".join(instance.errors()) or "nothing logged"
    return " ".join(f"instance '{name}' refused {what} at t = {time:g} s: {logged}".split())


def _raw_call(slave: Any, name: str) -> Any:
    """The FMI function itself, which returns its status (fmpy's wrapper costs microseconds)."""
    raw = getattr(slave, "_functions", {}).get(name)
    if raw is not None:
        return raw
    method = getattr(slave, name)

    def call(*args: Any) -> int:
        try:
            return method(*args)
        except FMICallException as exc:
            return exc.status

    return call


def _doubles(count: int) -> Any:
    return (ctypes.c_double * count)()


def _refs(values: Sequence[int]) -> Any:
    return (ctypes.c_uint * len(values))(*values)


class _Wire:
    """One instance's arrays: the inputs set and the variables read at each step."""

    def __init__(self, name: str, instance: FmuInstance, driven: list[str], read: list[str]
                 ) -> None:
        slave = instance.slave
        self.name, self.instance = name, instance
        self.do_step = _raw_call(slave, "fmi2DoStep")
        self.set_real = _raw_call(slave, "fmi2SetReal")
        self.get_real = _raw_call(slave, "fmi2GetReal")
        self.component = slave.component
        self.driven, self.read = driven, read
        self.in_refs, self.in_count = _refs(instance.refs(driven)), len(driven)
        self.in_values = _doubles(len(driven))
        self.out_refs, self.out_count = _refs(instance.refs(read)), len(read)
        self.out_values = _doubles(len(read))
        self.in_view = np.frombuffer(self.in_values, np.float64) if driven else np.zeros(0)
        self.out_view = np.frombuffer(self.out_values, np.float64) if read else np.zeros(0)
        self.feeds: list[tuple[int, Any, int, list[float] | None]] = []


class StepPlan:
    """The wiring of one simulation resolved to array positions, and its stepping loop.

    Parameters
    ----------
    experiment : Experiment
        What to simulate.
    instances : mapping
        Instance name -> initialized-to-be :class:`FmuInstance`, in stepping order.

    Raises
    ------
    ValueError
        A name that is not a variable of the right kind of the experiment's instances.
    """

    def __init__(self, experiment: Experiment, instances: Mapping[str, FmuInstance]) -> None:
        """Check the names and resolve the wiring (no FMU call is made)."""
        self.e = experiment
        self.instances = instances
        self.count = experiment.step_count()
        self.record = list(experiment.record) if experiment.record is not None else \
            _inputs_and_outputs(instances)
        self._check_names()
        evented = {ev.variable for ev in (*experiment.steps, *experiment.noises)}
        self.wires = {}
        for name in instances:
            driven = sorted(v for t in set(experiment.connections) | evented
                            for i, v in [split_name(t)] if i == name)
            read = self._reads(name)
            self.wires[name] = _Wire(name, instances[name], driven, read)
        for wire in self.wires.values():
            wire.feeds = [self._feed(wire, m, v) for m, v in enumerate(wire.driven)]

    # --- checks -------------------------------------------------------------------------
    def _variable(self, name: str, causality: str | None = None) -> None:
        instance, variable = split_name(name)
        if instance not in self.instances:
            raise ValueError(f"'{name}': no instance '{instance}' in the experiment")
        known = self.instances[instance].fmu.variables
        if variable not in known:
            raise ValueError(f"'{name}': the FMU of '{instance}' has no variable '{variable}'")
        if causality and known[variable].causality != causality:
            raise ValueError(f"'{name}' is not an {causality}")

    def _check_names(self) -> None:
        e = self.e
        for target, source in e.connections.items():
            self._variable(target, "input")
            self._variable(source, "output")
        for name in [*e.inputs, *(ev.variable for ev in (*e.steps, *e.noises))]:
            self._variable(name, "input")
        for event in e.steps:
            if event.variable in e.connections:
                raise ValueError(f"step on '{event.variable}', which is connected")
        for name in [*e.parameters, *self.record]:
            self._variable(name)

    # --- wiring -------------------------------------------------------------------------
    def _reads(self, instance: str) -> list[str]:
        """Variables of ``instance`` read each step: the sources and the recorded ones.

        Not read: the inputs, the driven ones being recorded from the values set and the
        others holding their start value throughout.
        """
        known = self.instances[instance].fmu.variables
        reads = []
        for name in [*self.record, *self.e.connections.values()]:
            owner, variable = split_name(name)
            if owner == instance and known[variable].causality != "input" \
                    and variable not in reads:
                reads.append(variable)
        return reads

    def _feed(self, wire: _Wire, m: int, variable: str
              ) -> tuple[int, Any, int, list[float] | None]:
        target = f"{wire.name}.{variable}"
        source = self.e.connections.get(target)
        schedule = self._schedule(target)
        if source is None:
            return m, None, 0, schedule
        owner, output = split_name(source)
        src = self.wires[owner]
        return m, src.out_values, src.read.index(output), schedule

    def _schedule(self, target: str) -> list[float] | None:
        steps = [ev for ev in self.e.steps if ev.variable == target]
        noises = [ev for ev in self.e.noises if ev.variable == target]
        if not steps and not noises:
            return None
        base = 0.0 if target in self.e.connections else self._held(target)
        return input_schedule(base, steps, noises, self.e.start_time, self.e.step_size,
                              self.count).tolist()

    def _held(self, target: str) -> float:
        if target in self.e.inputs:
            return float(self.e.inputs[target])
        instance, variable = split_name(target)
        start = self.instances[instance].fmu.variables[variable].start
        return float(start) if start is not None else 0.0

    def start_values(self, instance: str) -> dict[str, float]:
        """Values set in initialization mode: parameters, held inputs, scheduled inputs at t0."""
        values = {}
        for name, value in [*self.e.parameters.items(), *self.e.inputs.items()]:
            owner, variable = split_name(name)
            if owner == instance:
                values[variable] = float(value)
        wire = self.wires[instance]
        for m, source, _, schedule in wire.feeds:
            if source is None and schedule is not None:
                values[wire.driven[m]] = schedule[0]
        return values

    # --- the loop -----------------------------------------------------------------------
    def run(self) -> np.ndarray:
        """Step from start to stop in the experiment's ordering; return the recorded rows."""
        wires = list(self.wires.values())
        bounds = np.cumsum([0] + [w.out_count + w.in_count for w in wires])
        table = np.empty((self.count + 1, int(bounds[-1])))
        first = self._first_row(wires)
        step = self._gauss_seidel_step if self.e.ordering == "gauss-seidel" else \
            self._jacobi_step
        blocks = [(w.out_view, w.in_view, int(a), int(a) + w.out_count, int(b))
                  for w, a, b in zip(wires, bounds[:-1], bounds[1:])]
        for k in range(self.count):
            step(wires, k)
            row = table[k + 1]
            for out_view, in_view, a, b, c in blocks:
                row[a:b] = out_view
                row[b:c] = in_view
        table[0] = np.concatenate([first[w.name][0] + first[w.name][1] for w in wires])
        return self._result(table, wires, bounds, first)

    def _first_row(self, wires: list[_Wire]) -> dict[str, tuple[list[float], list[float]]]:
        """Every recorded value right after initialization (inputs: their start values)."""
        first = {}
        for wire in wires:
            if wire.out_count and wire.get_real(wire.component, wire.out_refs, wire.out_count,
                                                wire.out_values) > OK_STATUS:
                self._fail(wire, "fmi2GetReal", self.e.start_time)
            ins = self._read(wire.name, wire.driven) if wire.driven else []
            first[wire.name] = (list(wire.out_values), ins)
        return first

    def _gauss_seidel_step(self, wires: list[_Wire], k: int) -> None:
        t = self.e.start_time + k * self.e.step_size
        h = self.e.step_size
        for wire in wires:
            if wire.in_count:
                self._set_inputs(wire, k, t)
            if wire.do_step(wire.component, t, h, 1) > OK_STATUS:
                self._fail(wire, "fmi2DoStep", t)
            if wire.out_count and wire.get_real(wire.component, wire.out_refs, wire.out_count,
                                                wire.out_values) > OK_STATUS:
                self._fail(wire, "fmi2GetReal", t + h)

    def _jacobi_step(self, wires: list[_Wire], k: int) -> None:
        t = self.e.start_time + k * self.e.step_size
        h = self.e.step_size
        for wire in wires:
            if wire.in_count:
                self._set_inputs(wire, k, t)
        for wire in wires:
            if wire.do_step(wire.component, t, h, 1) > OK_STATUS:
                self._fail(wire, "fmi2DoStep", t)
        for wire in wires:
            if wire.out_count and wire.get_real(wire.component, wire.out_refs, wire.out_count,
                                                wire.out_values) > OK_STATUS:
                self._fail(wire, "fmi2GetReal", t + h)

    def _set_inputs(self, wire: _Wire, k: int, t: float) -> None:
        values = wire.in_values
        for m, source, j, schedule in wire.feeds:
            if source is None:
                values[m] = schedule[k]
            elif schedule is None:
                values[m] = source[j]
            else:
                values[m] = source[j] + schedule[k]
        if wire.set_real(wire.component, wire.in_refs, wire.in_count, values) > OK_STATUS:
            self._fail(wire, "fmi2SetReal", t)

    def _fail(self, wire: _Wire, call: str, t: float) -> None:
        raise SimulationError(refusal(wire.name, wire.instance, t, call))

    def _result(self, table: np.ndarray, wires: list[_Wire], bounds: np.ndarray,
                first: Mapping[str, tuple[list[float], list[float]]]) -> np.ndarray:
        rows = np.zeros(self.count + 1, dtype=[("time", np.float64)] +
                        [(name, np.float64) for name in self.record])
        rows["time"] = self.e.start_time + self.e.step_size * np.arange(self.count + 1)
        start = {w.name: int(b) for w, b in zip(wires, bounds[:-1])}
        for name in self.record:
            instance, variable = split_name(name)
            wire = self.wires[instance]
            if variable in wire.read:
                rows[name] = table[:, start[instance] + wire.read.index(variable)]
            elif variable in wire.driven:
                column = start[instance] + wire.out_count + wire.driven.index(variable)
                rows[name] = table[:, column]
            else:  # an input that nothing drives: its start value throughout
                rows[name] = self._constant(instance, variable)
        return rows

    def _constant(self, instance: str, variable: str) -> float:
        return self._read(instance, [variable])[0]

    def _read(self, instance: str, names: list[str]) -> list[float]:
        """Values by name; an FMU refusing fmi2GetReal becomes a SimulationError."""
        try:
            return self.instances[instance].get(names)
        except FMICallException as exc:
            raise SimulationError(refusal(instance, self.instances[instance],
                                          self.e.start_time, exc)) from None


def _inputs_and_outputs(instances: Mapping[str, FmuInstance]) -> list[str]:
    names = []
    for instance, host in instances.items():
        for variable in host.fmu.model_description.modelVariables:
            if variable.causality in ("input", "output") and variable.type == "Real":
                names.append(f"{instance}.{variable.name}")
    return names
