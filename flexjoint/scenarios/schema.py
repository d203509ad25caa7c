"""Scenario files (TOML): the schema, its checks, and the dataclasses a file loads into.

The schema is documented in docs/scenarios.md.  :func:`parse_scenario` checks a file
without looking at any FMU and returns every problem, each naming the file and the key;
:mod:`flexjoint.scenarios.checks` then checks the variables against the FMUs.  Values are SI
once loaded: a value given with a ``unit`` is converted here.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flexjoint.cosim.events import NoiseEvent, StepEvent, whole_steps
from flexjoint.cosim.names import ORDERINGS, instance_of, split_name
from flexjoint.errors import MAX_STEPS, UserError
from flexjoint.params import read_toml
from flexjoint.scenarios.baselines import BaselineSpec, read_baseline
from flexjoint.scenarios.metrics import METRIC_NAMES
from flexjoint.scenarios.requirements import Requirement, read_requirements
from flexjoint.scenarios.toml_reader import REQUIRED, TableReader, join_key

__all__ = ["NONE", "Run", "Scenario", "Setpoint", "VarRef", "load_scenario", "parse_scenario"]

NONE = "none"
"""In a run's ``fmus`` table: this run has no such instance."""

_TOP = ("name", "description", "start_time", "stop_time", "step_size", "ordering", "fmus",
        "connections", "parameters", "inputs", "setpoint", "metrics", "events", "record", "runs",
        "requirements", "baseline")
_RUN = ("label", "fmus", "parameters", "inputs", "steady_state_input", "paper")
_FILE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")
_EVENT = {"step": ("type", "input", "time", "value", "unit"),
          "noise": ("type", "input", "start", "psd", "unit", "seed")}


@dataclass(frozen=True)
class VarRef:
    """A variable a scenario names, kept for the check against the FMUs.

    Attributes
    ----------
    name : str
        ``instance.variable``.
    key : str
        Where the file names it (``connections.plant.e_a``).
    causality : str or None
        What it must be (``input``, ``output``, ``parameter``), None for any.
    unit : str or None
        The SI unit its value was given in, None when given without a unit.
    run : str or None
        The run that names it; None for the shared part of the file (checked in every run
        that has the instance); ``"*"`` for ``record`` (it must exist in at least one run).
    """

    name: str
    key: str
    causality: str | None = None
    unit: str | None = None
    run: str | None = None


@dataclass(frozen=True)
class Setpoint:
    """The setpoint (SI), and the input that receives it (None: metrics only)."""

    input: str | None
    value: float


@dataclass(frozen=True)
class Run:
    """One run of a scenario, with the shared part of the file merged in.

    Attributes
    ----------
    name, label : str
        The run's key under ``[runs]`` and its label in plots.
    fmus : dict
        Instance -> FMU (a model name or a ``.fmu`` path), in stepping order.
    connections, parameters, inputs : dict
        Input -> output; ``instance.variable`` -> value (SI).
    steps, noises : tuple
        The events on this run's instances.
    steady_state_input : str or None
        An input held at the constant that gives the setpoint in steady state.
    paper : dict
        The paper's figures for this run, by metric name (for the comparison table).
    """

    name: str
    label: str
    fmus: dict[str, str]
    connections: dict[str, str]
    parameters: dict[str, float]
    inputs: dict[str, float]
    steps: tuple[StepEvent, ...]
    noises: tuple[NoiseEvent, ...]
    steady_state_input: str | None
    paper: dict[str, float]

    def first_event(self) -> float | None:
        """The time of the first event (a step or the start of noise), or None."""
        times = [e.time for e in self.steps] + [e.start for e in self.noises]
        return min(times) if times else None

    def noise_start(self) -> float | None:
        """When the first noise starts, or None."""
        return min((e.start for e in self.noises), default=None)


@dataclass(frozen=True)
class Scenario:
    """A scenario file, checked and in SI units.  See docs/scenarios.md."""

    name: str
    source: Path
    description: str
    start_time: float
    stop_time: float
    step_size: float
    ordering: str
    setpoint: Setpoint | None
    metrics_output: str | None
    record: tuple[str, ...] | None
    runs: tuple[Run, ...]
    refs: tuple[VarRef, ...]
    fmu_keys: dict[tuple[str | None, str], str]
    requirements: tuple[Requirement, ...] = ()
    """What must hold after every run (``[[requirements]]``)."""
    baseline: BaselineSpec | None = None
    """What a baseline comparison compares (``[baseline]``, by default the metrics output)."""

    def judged_signals(self) -> tuple[str, ...]:
        """The signals the requirements and the baseline judge (they are always recorded)."""
        names = [r.signal for r in self.requirements if r.signal is not None]
        names += self.baseline.signals if self.baseline is not None else []
        return tuple(dict.fromkeys(names))


def load_scenario(path: str | Path) -> Scenario:
    """Read and check a scenario file (not against the FMUs).

    Parameters
    ----------
    path : str or Path
        The TOML file.

    Returns
    -------
    Scenario

    Raises
    ------
    UserError
        One line naming the file and the key of every problem found.
    """
    path = Path(path)
    data = read_toml(path, "scenario")
    scenario, problems = parse_scenario(data, path)
    if problems:
        raise UserError("; ".join(problems))
    return scenario


def parse_scenario(data: Mapping[str, Any], source: Path) -> tuple[Scenario | None, list[str]]:
    """Check a scenario's TOML data; return the scenario (None on problems) and every problem.

    Parameters
    ----------
    data : mapping
        The file as :mod:`tomllib` reads it.
    source : Path
        The file, for messages and for ``.fmu`` paths relative to it.

    Returns
    -------
    tuple of (Scenario or None, list of str)
        Each problem reads ``FILE: KEY: what is wrong``.
    """
    reader = _Reader(str(source))
    scenario = reader.scenario(data, source)
    return (None if reader.problems else scenario), reader.problems


class _Reader(TableReader):
    """Reads one scenario file, collecting problems instead of stopping at the first."""

    def __init__(self, source: str) -> None:
        super().__init__(source)
        self.refs: list[VarRef] = []
        self.fmu_keys: dict[tuple[str | None, str], str] = {}
        self.instances: set[str] = set()
        self.step_keys: list[str] = []
        self.present: dict[str, set[str]] = {}

    # --- the file -----------------------------------------------------------------------
    def scenario(self, data: Mapping[str, Any], source: Path) -> Scenario:
        self.known_keys(data, _TOP, "")
        start = self.number(data, "start_time", "", 0.0)
        stop = self.number(data, "stop_time", "")
        step = self.number(data, "step_size", "", 0.005)
        self.check_times(start, stop, step)
        fmus = self.fmus(self.table(data, "fmus", "", required=True), "fmus", None)
        runs_table = self.table(data, "runs", "")
        self.instances.update(fmus)
        for run in runs_table.values():
            if isinstance(run, dict) and isinstance(run.get("fmus"), dict):
                self.instances.update(run["fmus"])
        shared = self.shared(data, start, stop)
        runs = self.runs(runs_table, fmus, shared)
        metrics = self.table(data, "metrics", "")
        self.known_keys(metrics, ("output",), "metrics")
        output = self.variable(metrics, "output", "metrics", None, "output")
        self.check_metrics(output, shared["setpoint"], runs)
        requirements = read_requirements(self, data.get("requirements"), runs, output, start,
                                         stop)
        baseline = read_baseline(self, data.get("baseline"), output)
        return Scenario(
            name=self.file_name(self.string(data, "name", "", source.stem), "name"),
            source=source, description=self.string(data, "description", "", ""),
            start_time=start, stop_time=stop, step_size=step,
            ordering=self.string(data, "ordering", "", "gauss-seidel", ORDERINGS),
            setpoint=shared["setpoint"], metrics_output=output, record=self.record(data),
            runs=tuple(runs), refs=tuple(self.refs), fmu_keys=self.fmu_keys,
            requirements=requirements, baseline=baseline)

    def file_name(self, name: str | None, key: str) -> str | None:
        """A name that becomes a file or folder name: letters, digits, ``_ - .``, no path."""
        if name is not None and not _FILE_NAME.fullmatch(name):
            self.problem(key, f"'{name}' must be letters, digits, '_', '-' or '.' (it names "
                         "an output file or folder)")
        return name

    def check_times(self, start: float | None, stop: float | None, step: float | None) -> None:
        if step is not None and step <= 0:
            self.problem("step_size", f"{step!r} must be > 0")
        if start is None or stop is None:
            return
        if stop <= start:
            self.problem("stop_time", f"{stop!r} must be greater than start_time ({start!r})")
        elif step is not None and step > 0:
            count = whole_steps(start, stop, step)
            if count is None:
                self.problem("stop_time", f"stop_time - start_time = {stop - start!r} s is not "
                             f"a whole number of steps of {step!r} s")
            elif count > MAX_STEPS:
                self.problem("stop_time", f"{count} steps of {step!r} s; at most {MAX_STEPS} "
                             "(a run is held in memory): shorten the run or lengthen the step")

    def check_metrics(self, output: str | None, setpoint: Setpoint | None,
                      runs: list[Run]) -> None:
        if output is not None and setpoint is not None and setpoint.value == 0:
            self.problem("setpoint.value", "metrics are percentages of the setpoint; "
                         "it must not be 0")
        if output is not None and setpoint is None:
            self.problem("metrics.output", "metrics need a [setpoint] to judge against")
        for run in runs:
            if run.steady_state_input and setpoint is None:
                self.problem(f"runs.{run.name}.steady_state_input", "needs a [setpoint]")

    # --- shared part --------------------------------------------------------------------
    def shared(self, data: Mapping[str, Any], start: float | None, stop: float | None
               ) -> dict[str, Any]:
        steps, noises = self.events(data.get("events", []), start, stop)
        connections = self.connections(self.table(data, "connections", ""))
        for step, key in zip(steps, self.step_keys):
            if step.variable in connections:
                self.problem(key, f"'{step.variable}' is connected (to "
                             f"{connections[step.variable]}); a step sets an unconnected input")
        return {"connections": connections,
                "parameters": self.values(data, "parameters", None, "parameter"),
                "inputs": self.values(data, "inputs", None, "input"),
                "setpoint": self.setpoint(self.table(data, "setpoint", "")),
                "steps": steps, "noises": noises}

    def connections(self, table: Mapping[str, Any]) -> dict[str, str]:
        result = {}
        for target, (source, key) in self.pairs(table, "connections").items():
            if not isinstance(source, str):
                self.problem(key, f"{source!r} is not a string naming an output")
            elif self.checked_name(target, key) and self.checked_name(source, key):
                self.ref(target, key, "input")
                self.ref(source, key, "output")
                result[target] = source
        return result

    def setpoint(self, table: Mapping[str, Any]) -> Setpoint | None:
        if not table:
            return None
        self.known_keys(table, ("input", "value", "unit"), "setpoint")
        value, unit = self.quantity(table, "value", "setpoint")
        name = self.variable(table, "input", "setpoint", None, "input", unit=unit)
        return Setpoint(name, value) if value is not None else None

    def events(self, raw: object, start: float | None, stop: float | None
               ) -> tuple[list[StepEvent], list[NoiseEvent]]:
        steps: list[StepEvent] = []
        noises: list[NoiseEvent] = []
        if not isinstance(raw, list):
            self.problem("events", "must be an array of tables ([[events]])")
            return steps, noises
        for number, event in enumerate(raw, start=1):
            where = f"events[{number}]"
            if not isinstance(event, dict):
                self.problem(where, "must be a table")
                continue
            kind = self.string(event, "type", where, REQUIRED, tuple(_EVENT))
            if kind is None:
                continue
            self.known_keys(event, _EVENT[kind], where)
            time_key = "time" if kind == "step" else "start"
            when = self.number(event, time_key, where)
            self.check_event_time(when, start, stop, f"{where}.{time_key}")
            if kind == "step":
                value, unit = self.quantity(event, "value", where)
            else:
                value, unit = self.psd(event, where)
            name = self.variable(event, "input", where, REQUIRED, "input", unit=unit)
            seed = self.integer(event, "seed", where) if kind == "noise" else 0
            if None in (name, when, value, seed):
                continue
            if kind == "step":
                steps.append(StepEvent(name, when, value))
                self.step_keys.append(f"{where}.input")
            else:
                noises.append(NoiseEvent(name, when, value, seed))
        return steps, noises

    def check_event_time(self, when: float | None, start: float | None, stop: float | None,
                         key: str) -> None:
        if None in (when, start, stop) or stop <= start:
            return  # the run itself is wrong, and said so
        if not start <= when < stop:
            self.problem(key, f"{when!r} s is outside the run [{start!r}, {stop!r}) s")

    # --- runs ---------------------------------------------------------------------------
    def runs(self, table: Mapping[str, Any], fmus: dict[str, str], shared: dict[str, Any]
             ) -> list[Run]:
        if not table:
            return [self.merge("run", {}, fmus, shared)]
        runs = []
        for name, run in table.items():
            self.file_name(name, f"runs.{name}")
            if not isinstance(run, dict):
                self.problem(f"runs.{name}", "must be a table")
                continue
            runs.append(self.merge(name, run, fmus, shared))
        return runs

    def merge(self, name: str, run: Mapping[str, Any], fmus: dict[str, str],
              shared: dict[str, Any]) -> Run:
        where = f"runs.{name}"
        self.known_keys(run, _RUN, where)
        own = self.fmus(self.table(run, "fmus", where), f"{where}.fmus", name)
        here = {k for k, v in {**fmus, **own}.items() if v != NONE}
        self.present[name] = here
        parameters = {**shared["parameters"],
                      **self.values(run, "parameters", name, "parameter")}
        inputs = {**shared["inputs"], **self.values(run, "inputs", name, "input")}
        setpoint = shared["setpoint"]
        if setpoint is not None and setpoint.input is not None:
            inputs.setdefault(setpoint.input, setpoint.value)
        return Run(
            name=name, label=self.string(run, "label", where, name),
            fmus={k: v for k, v in {**fmus, **own}.items() if k in here},
            connections={t: s for t, s in shared["connections"].items()
                         if _owner(t) in here and _owner(s) in here},
            parameters={k: v for k, v in parameters.items() if _owner(k) in here},
            inputs={k: v for k, v in inputs.items() if _owner(k) in here},
            steps=tuple(e for e in shared["steps"] if _owner(e.variable) in here),
            noises=tuple(e for e in shared["noises"] if _owner(e.variable) in here),
            steady_state_input=self.steady_state_input(run, where, name, shared),
            paper=self.paper(self.table(run, "paper", where), f"{where}.paper"))

    def steady_state_input(self, run: Mapping[str, Any], where: str, name: str,
                           shared: dict[str, Any]) -> str | None:
        steady = self.variable(run, "steady_state_input", where, None, "input", run=name)
        source = shared["connections"].get(steady)
        if steady is not None and source is not None and \
                _owner(source) in self.present.get(name, set()):
            self.problem(f"{where}.steady_state_input", f"'{steady}' is connected (to "
                         f"{source}) in this run")
        return steady

    def paper(self, table: Mapping[str, Any], where: str) -> dict[str, float]:
        self.known_keys(table, METRIC_NAMES, where)
        values = {key: self.number(table, key, where) for key in table if key in METRIC_NAMES}
        return {k: v for k, v in values.items() if v is not None}

    def fmus(self, table: Mapping[str, Any], where: str, run: str | None) -> dict[str, str]:
        result = {}
        for instance, fmu in table.items():
            key = f"{where}.{instance}"
            if "." in instance:
                self.problem(key, "an instance name cannot contain a dot")
            elif not isinstance(fmu, str) or not fmu:
                self.problem(key, f"{fmu!r} is not an FMU (a model name or a .fmu path)")
            else:
                result[instance] = fmu
                self.fmu_keys[(run, instance)] = key
        return result

    def record(self, data: Mapping[str, Any]) -> tuple[str, ...] | None:
        raw = data.get("record")
        if raw is None:
            return None
        if not isinstance(raw, list) or not all(isinstance(v, str) for v in raw):
            self.problem("record", "must be an array of \"instance.variable\" strings")
            return None
        for number, name in enumerate(raw, start=1):
            if self.checked_name(name, f"record[{number}]"):
                self.ref(name, f"record[{number}]", None, run="*")
        return tuple(raw)

    # --- variables ----------------------------------------------------------------------
    def values(self, data: Mapping[str, Any], section: str, run: str | None,
               causality: str | None = None) -> dict[str, float]:
        where = section if run is None else f"runs.{run}.{section}"
        result = {}
        for name, (raw, key) in self.pairs(self.table(data, section, where), where).items():
            value, unit = self.value(raw, key)
            if self.checked_name(name, key) and value is not None:
                self.ref(name, key, causality, unit, run)
                result[name] = value
        return result

    def pairs(self, table: Mapping[str, Any], where: str) -> dict[str, tuple[Any, str]]:
        """Flatten ``instance.variable = x`` whether written dotted, quoted or as sub-tables."""
        result: dict[str, tuple[Any, str]] = {}
        for first, value in table.items():
            if "." in first:
                items = [(first, value, f"{where}.{first}")]
            elif isinstance(value, dict) and not ("value" in value and "unit" in value):
                items = [(f"{first}.{k}", v, f"{where}.{first}.{k}") for k, v in value.items()]
            else:
                self.problem(f"{where}.{first}", "expected instance.variable = ...")
                continue
            for name, item, key in items:
                if name in result:
                    self.problem(key, f"'{name}' is given twice")
                result[name] = (item, key)
        return result

    def variable(self, table: Mapping[str, Any], key: str, where: str, default: Any,
                 causality: str | None, run: str | None = None, unit: str | None = None
                 ) -> str | None:
        name = self.string(table, key, where, default)
        path = join_key(where, key)
        if name is not None and self.checked_name(name, path):
            self.ref(name, path, causality, unit, run)
            return name
        return None

    def checked_name(self, name: str, key: str) -> bool:
        try:
            instance, _ = split_name(name)
        except ValueError as exc:
            self.problem(key, str(exc))
            return False
        if instance not in self.instances:
            self.problem(key, f"no instance '{instance}' in [fmus] "
                         f"(instances: {', '.join(sorted(self.instances)) or 'none'})")
            return False
        return True

    def ref(self, name: str, key: str, causality: str | None, unit: str | None = None,
            run: str | None = None) -> None:
        self.refs.append(VarRef(name, key, causality, unit, run))


def _owner(name: str) -> str:
    return instance_of(name)
