"""Requirements in scenario files: what must hold after every run, read, checked and judged.

A scenario states what must hold in ``[[requirements]]`` tables, each on a metric of
``metrics.json`` or on a recorded signal, with ``min`` and/or ``max``::

    [[requirements]]
    name = "settles within 0.5 s"   # optional: derived when absent (settling_time_s<=0.5)
    runs = ["fuzzy_pid", "pid"]     # optional: default every run (with the signal's instance)
    metric = "settling_time_s"
    max = 0.5

    [[requirements]]
    signal = "plant.e_a"            # an input or output of the run's FMU
    min = -24.0
    max = 24.0
    unit = "V"                      # optional: the unit of min and max
    from = 0.0                      # optional window, s (default: the whole run)
    to = 10.0

:func:`read_requirements` reads them with the rest of the scenario file (every problem names
the file and key), :func:`check_requirements` checks them against the FMUs (the signal
exists, is an input or output, the unit fits), and :func:`evaluate_requirements` judges the
runs.  A metric that is ``null`` ("never": the response never settles) is infinitely late:
it fails a ``max`` and meets a ``min``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from flexjoint.scenarios.metrics import METRIC_NAMES, measured_metrics, metric_unit
from flexjoint.scenarios.toml_reader import join_key
from flexjoint.scenarios.units import known_units, to_si
from flexjoint.scenarios.verdicts import Verdict, format_number

if TYPE_CHECKING:
    from flexjoint.scenarios.checks import FmuInfo
    from flexjoint.scenarios.runner import RunResult
    from flexjoint.scenarios.schema import Run, Scenario

__all__ = ["Requirement", "check_requirements", "evaluate_requirement",
           "evaluate_requirements", "read_requirements"]

KEYS = ("name", "runs", "metric", "signal", "min", "max", "unit", "from", "to")
"""The keys of a ``[[requirements]]`` table."""
PERCENT = "%"
"""The unit of the ``*_pct`` metrics (a requirement on them may say ``unit = "%"``)."""
_EPS = 1e-9  # s: a window's edges include the samples that rounding puts just outside


@dataclass(frozen=True)
class Requirement:
    """One ``[[requirements]]`` table, checked.

    Attributes
    ----------
    name : str
        Its name, given or derived (``settling_time_s<=0.5``, ``-24<=plant.e_a<=24 V``).
    key : str
        Where the file states it (``requirements[2]``).
    runs : tuple of str
        The runs it judges.
    metric, signal : str or None
        What it judges: a metric of ``metrics.json`` or an ``instance.variable``.
    low, high : float or None
        ``min`` and ``max`` in the requirement's unit (None: no such bound).
    unit : str or None
        The unit the file gave (None: the quantity's own SI unit).
    si_unit : str or None
        The SI unit ``unit`` converts to (``%`` for a percentage).
    factor : float
        SI value = ``factor`` * value in ``unit``.
    start, stop : float or None
        The window of a signal requirement, s (None: from the start, to the end).
    """

    name: str
    key: str
    runs: tuple[str, ...]
    metric: str | None
    signal: str | None
    low: float | None
    high: float | None
    unit: str | None = None
    si_unit: str | None = None
    factor: float = 1.0
    start: float | None = None
    stop: float | None = None

    def bound(self) -> str:
        """The bound as text, in the requirement's unit (``<= 0.5 s``, ``in [-24, 24] V``)."""
        unit = f" {self.unit}" if self.unit else ""
        if self.low is not None and self.high is not None:
            text = f"in [{self.low:g}, {self.high:g}]{unit}"
        elif self.high is not None:
            text = f"<= {self.high:g}{unit}"
        else:
            text = f">= {self.low:g}{unit}"
        if self.start is not None or self.stop is not None:
            text += f" over [{_time(self.start, 'start')}, {_time(self.stop, 'end')}] s"
        return text


def read_requirements(reader: Any, raw: object, runs: Sequence[Run], output: str | None,
                      start: float | None, stop: float | None) -> tuple[Requirement, ...]:
    """Read the ``requirements`` array of a scenario file, recording every problem.

    Parameters
    ----------
    reader : flexjoint.scenarios.toml_reader.TableReader
        The scenario's reader (it collects the problems; its ``checked_name`` checks an
        ``instance.variable`` against the file's instances).
    raw : object
        The value of ``requirements`` in the file (None when absent).
    runs : sequence of Run
        The scenario's runs (a requirement names some of them).
    output : str or None
        The scenario's ``[metrics] output``.
    start, stop : float or None
        The run's start and stop time, s (None when the file got them wrong).

    Returns
    -------
    tuple of Requirement
        The requirements without a problem.
    """
    if raw is None:
        return ()
    if not isinstance(raw, list):
        reader.problem("requirements", "must be an array of tables ([[requirements]])")
        return ()
    found: list[Requirement] = []
    names: dict[tuple[str, str], str] = {}
    for number, table in enumerate(raw, start=1):
        where = f"requirements[{number}]"
        if not isinstance(table, dict):
            reader.problem(where, "must be a table")
            continue
        requirement = _read_one(reader, table, where, runs, output, start, stop)
        if requirement is None:
            continue
        for run in requirement.runs:
            first = names.setdefault((run, requirement.name), where)
            if first != where:
                reader.problem(join_key(where, "name"), f"'{requirement.name}' is the name of "
                               f"{first} too (run {run}); give one of them another name")
                break
        else:
            found.append(requirement)
    return tuple(found)


def _read_one(reader: Any, table: Mapping[str, Any], where: str, runs: Sequence[Run],
              output: str | None, start: float | None, stop: float | None
              ) -> Requirement | None:
    before = len(reader.problems)
    reader.known_keys(table, KEYS, where)
    metric = reader.string(table, "metric", where, None)
    signal = reader.string(table, "signal", where, None)
    if "metric" not in table and "signal" not in table:
        reader.problem(where, "give a metric (of metrics.json) or a signal (instance.variable)")
    elif "metric" in table and "signal" in table:
        reader.problem(where, "give a metric or a signal, not both")
    if metric is not None and metric not in METRIC_NAMES:
        reader.problem(join_key(where, "metric"), f"unknown metric '{metric}' (known: "
                       f"{', '.join(METRIC_NAMES)})")
        metric = None
    if signal is not None and not reader.checked_name(signal, join_key(where, "signal")):
        signal = None
    low = reader.number(table, "min", where, None)
    high = reader.number(table, "max", where, None)
    if "min" not in table and "max" not in table:
        reader.problem(where, "give min and/or max")
    elif low is not None and high is not None and low > high:
        reader.problem(join_key(where, "min"), f"{low!r} is above max ({high!r})")
    unit = reader.string(table, "unit", where, None)
    si_unit, factor = _unit(reader, unit, metric, join_key(where, "unit"))
    window = _window(reader, table, where, metric, start, stop)
    chosen = _runs(reader, table, where, runs, signal, metric, output)
    if len(reader.problems) > before or (metric is None and signal is None):
        return None
    name = reader.string(table, "name", where, None)
    requirement = Requirement(
        name="", key=where, runs=chosen, metric=metric, signal=signal, low=low, high=high,
        unit=unit, si_unit=si_unit, factor=factor, start=window[0], stop=window[1])
    return _named(requirement, name)


def _unit(reader: Any, unit: str | None, metric: str | None, key: str
          ) -> tuple[str | None, float]:
    """The SI unit and factor of ``unit``; ``%`` for a percentage metric."""
    if unit is None:
        return None, 1.0
    if metric is not None and metric.endswith("_pct"):
        if unit != PERCENT:
            reader.problem(key, f"'{unit}' is not a unit of {metric} (it is in %)")
        return PERCENT, 1.0
    try:
        factor, si_unit = to_si(1.0, unit)
    except KeyError:
        reader.problem(key, f"unknown unit '{unit}' (known: {known_units()}; % for a "
                       "*_pct metric)")
        return None, 1.0
    if metric is not None and metric.endswith("_s") and si_unit != "s":
        reader.problem(key, f"'{unit}' is not a unit of {metric} (it is in s)")
    return si_unit, factor


def _window(reader: Any, table: Mapping[str, Any], where: str, metric: str | None,
            start: float | None, stop: float | None) -> tuple[float | None, float | None]:
    low = reader.number(table, "from", where, None)
    high = reader.number(table, "to", where, None)
    if metric is not None and ("from" in table or "to" in table):
        reader.problem(join_key(where, "from" if "from" in table else "to"),
                       "a window applies to a signal; a metric has its own time span")
        return None, None
    if low is not None and high is not None and low >= high:
        reader.problem(join_key(where, "to"), f"{high!r} s must be after from ({low!r} s)")
    if start is not None and stop is not None:
        for key, value in (("from", low), ("to", high)):
            if value is not None and not start - _EPS <= value <= stop + _EPS:
                reader.problem(join_key(where, key), f"{value!r} s is outside the run "
                               f"[{start!r}, {stop!r}] s")
    return low, high


def _runs(reader: Any, table: Mapping[str, Any], where: str, runs: Sequence[Run],
          signal: str | None, metric: str | None, output: str | None) -> tuple[str, ...]:
    """The runs a requirement judges: those named, or every run (that has the instance)."""
    by_name = {run.name: run for run in runs}
    key = join_key(where, "runs")
    instance = signal.partition(".")[0] if signal else None
    if "runs" in table:
        names = table["runs"]
        if not isinstance(names, list) or not names or \
                not all(isinstance(n, str) for n in names):
            reader.problem(key, f"{names!r} is not a non-empty array of run names")
            return ()
        for name in names:
            if name not in by_name:
                reader.problem(key, f"no run '{name}' (runs: {', '.join(by_name)})")
            elif instance and instance not in by_name[name].fmus:
                reader.problem(key, f"run '{name}' has no instance '{instance}' (for "
                               f"{signal})")
        chosen = [by_name[n] for n in dict.fromkeys(names) if n in by_name]
    else:
        chosen = [run for run in runs if instance is None or instance in run.fmus]
        if instance and runs and not chosen:
            reader.problem(join_key(where, "signal"), f"no run has the instance '{instance}'")
    if metric is not None:
        _check_measured(reader, join_key(where, "metric"), metric, chosen, output)
    return tuple(run.name for run in chosen)


def _check_measured(reader: Any, key: str, metric: str, runs: Sequence[Run],
                    output: str | None) -> None:
    if output is None:
        reader.problem(key, "metrics need a [setpoint] and a [metrics] output")
        return
    for run in runs:
        if metric not in measured_metrics(True, run.first_event(), run.noise_start()):
            need = "noise" if metric == "rms_deviation_pct" else "an event (a step or noise)"
            reader.problem(key, f"'{metric}' is measured only in a run with {need}; run "
                           f"'{run.name}' has none")
            return


def _named(requirement: Requirement, name: str | None) -> Requirement:
    if name is None:
        quantity = requirement.metric or requirement.signal
        unit = f" {requirement.unit}" if requirement.unit else ""
        low, high = requirement.low, requirement.high
        if low is not None and high is not None:
            name = f"{low:g}<={quantity}<={high:g}{unit}"
        elif high is not None:
            name = f"{quantity}<={high:g}{unit}"
        else:
            name = f"{quantity}>={low:g}{unit}"
        if requirement.start is not None or requirement.stop is not None:
            name += (f" over [{_time(requirement.start, 'start')}, "
                     f"{_time(requirement.stop, 'end')}] s")
    return Requirement(**{**requirement.__dict__, "name": name})


def _time(value: float | None, default: str) -> str:
    return default if value is None else f"{value:g}"


def check_requirements(scenario: Scenario, infos: Mapping[str, Mapping[str, FmuInfo]]
                       ) -> list[str]:
    """Check the requirements' signals and units against each run's FMUs.

    Parameters
    ----------
    scenario : Scenario
        A scenario whose file passed the schema.
    infos : mapping
        Run name -> instance -> FmuInfo.

    Returns
    -------
    list of str
        The problems, each ``FILE: KEY: what is wrong``, without repeats.
    """
    problems: list[str] = []
    for requirement in scenario.requirements:
        for run in requirement.runs:
            problems += _check_in_run(scenario, requirement, infos.get(run, {}))
    return list(dict.fromkeys(problems))


def _check_in_run(scenario: Scenario, requirement: Requirement,
                  infos: Mapping[str, FmuInfo]) -> list[str]:
    where = f"{scenario.source}: {requirement.key}"
    if requirement.metric is not None:
        expected = metric_unit(requirement.metric, _unit_of(scenario.metrics_output, infos))
        if requirement.si_unit and expected and requirement.si_unit != expected:
            return [(f"{where}.unit: the unit given is in {requirement.si_unit}, but "
                     f"{requirement.metric} is in {expected}")]
        return []
    instance, _, variable = requirement.signal.partition(".")
    info = infos.get(instance)
    if info is None:
        return []  # said by the schema
    if variable not in info.variables:
        return [(f"{where}.signal: '{requirement.signal}': {info.model_name} has no variable "
                 f"'{variable}'")]
    causality, kind, unit, _ = info.variables[variable]
    if kind != "Real" or causality not in ("input", "output"):
        return [(f"{where}.signal: '{requirement.signal}' is a {kind} {causality}; a "
                 "requirement judges a Real input or output (a recorded signal)")]
    if requirement.si_unit and unit and requirement.si_unit != unit:
        return [(f"{where}.unit: the unit given is in {requirement.si_unit}, but "
                 f"'{requirement.signal}' is in {unit}")]
    return []


def _unit_of(name: str | None, infos: Mapping[str, FmuInfo]) -> str | None:
    if name is None:
        return None
    instance, _, variable = name.partition(".")
    info = infos.get(instance)
    found = info.variables.get(variable) if info is not None else None
    return found[2] if found else None


def evaluate_requirements(scenario: Scenario, results: Sequence[RunResult]) -> list[Verdict]:
    """Judge every requirement of a scenario on the runs it names.

    Parameters
    ----------
    scenario : Scenario
        The scenario (its requirements and metrics output).
    results : sequence of RunResult
        Its finished runs.

    Returns
    -------
    list of Verdict
        In the file's order of requirements, then of runs.
    """
    by_run = {r.run.name: r for r in results}
    return [evaluate_requirement(scenario, requirement, by_run[run])
            for requirement in scenario.requirements for run in requirement.runs
            if run in by_run]


def evaluate_requirement(scenario: Scenario, requirement: Requirement, result: RunResult
                         ) -> Verdict:
    """Judge one requirement on one run.

    Parameters
    ----------
    scenario : Scenario
        The scenario (its name and metrics output).
    requirement : Requirement
        One of its requirements.
    result : RunResult
        A run the requirement names.

    Returns
    -------
    Verdict
        ``measured`` and ``bound`` in the requirement's unit (or the quantity's own).
    """
    if requirement.metric is not None:
        return _judge_metric(scenario, requirement, result)
    return _judge_signal(scenario, requirement, result)


def _judge_metric(scenario: Scenario, requirement: Requirement, result: RunResult) -> Verdict:
    value = result.metrics.get(requirement.metric)
    unit = requirement.unit or metric_unit(
        requirement.metric, result.units.get(scenario.metrics_output or ""))
    low, high = _si_bounds(requirement)
    if value is None or not math.isfinite(value):
        measured, passed = "never", high is None
        detail = "" if passed else f"{requirement.metric} is null (never): it fails a max"
    else:
        shown = value / requirement.factor
        measured = f"{format_number(shown)}{_space(unit)}"
        passed = (low is None or value >= low) and (high is None or value <= high)
        detail = ""
        if not passed:
            above = high is not None and value > high
            by = (value - high if above else low - value) / requirement.factor
            detail = (f"{requirement.metric} = {shown:.6g}{_space(unit)}, {by:.3g}"
                      f"{_space(unit)} {'above the max' if above else 'below the min'}")
    return Verdict(scenario.name, result.run.name, requirement.name, "requirement", measured,
                   _bound_text(requirement, unit), passed, detail)


def _judge_signal(scenario: Scenario, requirement: Requirement, result: RunResult) -> Verdict:
    rows = result.rows
    t = rows["time"]
    y = np.asarray(rows[requirement.signal], dtype=float)
    inside = np.ones(len(t), bool)
    if requirement.start is not None:
        inside &= t >= requirement.start - _EPS
    if requirement.stop is not None:
        inside &= t <= requirement.stop + _EPS
    t, y = t[inside], y[inside]
    unit = requirement.unit or result.units.get(requirement.signal)
    bound = _bound_text(requirement, unit)
    if len(t) == 0:
        return Verdict(scenario.name, result.run.name, requirement.name, "requirement",
                       "no sample", bound, False, "no sample in the window")
    low, high = _si_bounds(requirement)
    shown = y / requirement.factor
    if low is not None and high is not None:
        measured = f"[{format_number(shown.min())}, {format_number(shown.max())}]"
    elif high is not None:
        measured = f"max {format_number(shown.max())}"
    else:
        measured = f"min {format_number(shown.min())}"
    measured += _space(unit)
    excess = np.zeros(len(y))
    if high is not None:
        excess = np.maximum(excess, y - high)
    if low is not None:
        excess = np.maximum(excess, low - y)
    outside = np.flatnonzero(excess > 0)
    if len(outside) == 0:
        return Verdict(scenario.name, result.run.name, requirement.name, "requirement",
                       measured, bound, True)
    first, worst = int(outside[0]), int(np.argmax(excess))
    detail = (f"{requirement.signal} outside {bound} in {len(outside)} of {len(y)} samples; "
              f"first at {t[first]:.6g} s ({shown[first]:.6g}{_space(unit)}), worst at "
              f"{t[worst]:.6g} s ({shown[worst]:.6g}{_space(unit)})")
    return Verdict(scenario.name, result.run.name, requirement.name, "requirement", measured,
                   bound, False, detail)


def _si_bounds(requirement: Requirement) -> tuple[float | None, float | None]:
    def si(value: float | None) -> float | None:
        return None if value is None else value * requirement.factor
    return si(requirement.low), si(requirement.high)


def _bound_text(requirement: Requirement, unit: str | None) -> str:
    if requirement.unit or not unit:
        return requirement.bound()
    shown = Requirement(**{**requirement.__dict__, "unit": unit})
    return shown.bound()


def _space(unit: str | None) -> str:
    return f" {unit}" if unit else ""
