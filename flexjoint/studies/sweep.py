"""Parameter sweeps: the scenario's runs over sampled parameter values, and their statistics.

A sweep draws ``N`` samples of the varied parameters (Latin hypercube or plain Monte Carlo,
uniform within each range, from one seed), runs every run of the scenario once per sample
through the :class:`~flexjoint.cosim.master.Master` and measures it with the scenario's metrics.
Sample ``i`` depends only on the plan and on ``i``: its parameter values are row ``i`` of
the table drawn up front, and the seed of every noise event becomes
``SeedSequence([seed, i])``'s first word (a new noise realisation per sample, the same for
every run of the sample, so runs are compared on the same noise).  So the results are the
same whatever executes the samples (:mod:`flexjoint.studies.executors`) and in whatever order.

A range is a factor of the nominal value (``plant.K=0.7:1.3``: 70 % to 130 % of the value
the run gives ``plant.K``, or the FMU's start value), or absolute in SI with ``abs:``
(``plant.K=abs:0.05:0.09``).  A list of values instead of a range
(``enc2.smoothing=abs:1,2,4,8``) draws only those, in equal shares (a Latin hypercube of as
many samples as values draws each once): the way to vary a parameter that must hold a whole
number.

With ``engine="batch"`` the samples run on the batch engine instead, ``chunk`` samples per
task as the lanes of one batch (:mod:`flexjoint.studies.batch_runs`): each lane equals the
FMUs' run of its sample, and a lane does not depend on the others in its batch, so the
results do not depend on the chunking either.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import operator
import pickle
import shutil
import tempfile
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flexjoint.cosim.names import split_name
from flexjoint.errors import UserError
from flexjoint.scenarios.checks import FmuInfo
from flexjoint.scenarios.metrics import METRIC_NAMES
from flexjoint.scenarios.schema import Scenario

__all__ = ["ENGINES", "METHODS", "OPERATORS", "SampleResult", "Spec", "SweepPlan", "Variation",
           "check_samples", "evaluate_sample", "evaluate_task", "make_plan", "nominal_value",
           "sample_table", "summarize"]

ENGINES = ("fmu", "batch")
"""What runs a sweep's samples: the FMUs through the master (default), or the batch engine."""

METHODS = ("lhs", "mc")
"""Latin hypercube (default) or plain Monte Carlo sampling."""

OPERATORS: dict[str, Callable[[float, float], bool]] = {
    "<=": operator.le, ">=": operator.ge, "<": operator.lt, ">": operator.gt}


@dataclass(frozen=True)
class Variation:
    """One varied parameter: ``instance.variable`` uniform within ``[low, high]``.

    ``relative``: the bounds are factors of the nominal value; otherwise SI values.
    ``values``: when given, the only values drawn, each in an equal share of the samples
    (``low`` and ``high`` are then their least and greatest; see :meth:`listed`).
    """

    name: str
    low: float
    high: float
    relative: bool = True
    values: tuple[float, ...] = ()

    @classmethod
    def listed(cls, name: str, values: Sequence[float], relative: bool = True) -> Variation:
        """The variation that draws only ``values`` (factors, or SI values when not relative).

        Parameters
        ----------
        name : str
            ``instance.variable``.
        values : sequence of float
            The values, in the order given (at least one).
        relative : bool
            Factors of the nominal value (True) or SI values.

        Returns
        -------
        Variation
        """
        values = tuple(float(v) for v in values)
        if not values:
            raise UserError(f"{name}: give at least one value")
        finite = [v for v in values if math.isfinite(v)]
        return cls(name, min(finite, default=math.nan), max(finite, default=math.nan),
                   relative, values)

    def __post_init__(self) -> None:
        """Refuse a range that runs downwards, or factors that are not positive."""
        if self.values and not all(math.isfinite(v) for v in self.values):
            raise UserError(f"{self.text()}: the values of {self.name} must be finite")
        if self.values and (self.low, self.high) != (min(self.values), max(self.values)):
            raise UserError(f"{self.text()}: low and high of {self.name} must be the least and "
                            "the greatest of its values")
        if not (math.isfinite(self.low) and math.isfinite(self.high)):
            raise UserError(f"{self.text()}: the ends of the range of {self.name} must be "
                            "finite")
        if not self.low <= self.high:
            raise UserError(f"{self.text()}: the low end of the range of {self.name} must "
                            "not exceed the high end")
        if self.relative and self.low <= 0:
            raise UserError(f"{self.text()}: factors of the nominal {self.name} must be "
                            "positive (give an absolute range for values that cross zero)")

    def text(self) -> str:
        """The range as text: ``plant.K=0.7:1.3`` (factors), ``plant.K=abs:0.05:0.09`` (SI) or
        the values, ``enc2.smoothing=abs:1,2,4``."""
        prefix = "" if self.relative else "abs:"
        if self.values:
            return f"{self.name}={prefix}{','.join(f'{v:g}' for v in self.values)}"
        return f"{self.name}={prefix}{self.low:g}:{self.high:g}"


@dataclass(frozen=True)
class Spec:
    """A requirement on one metric, met by a run when ``metric OP bound``."""

    metric: str
    op: str
    bound: float

    def __post_init__(self) -> None:
        """Refuse an unknown metric or operator, or a bound that is not finite."""
        if self.metric not in METRIC_NAMES:
            raise UserError(f"{self.text()}: unknown metric '{self.metric}' (one of "
                            f"{', '.join(METRIC_NAMES)})")
        if self.op not in OPERATORS:
            raise UserError(f"{self.text()}: unknown comparison '{self.op}' (one of "
                            f"{', '.join(OPERATORS)})")
        if not math.isfinite(self.bound):
            raise UserError(f"{self.text()}: the bound of {self.metric} must be finite")

    def text(self) -> str:
        """The requirement as text: ``settling_time_s<=0.5``."""
        return f"{self.metric}{self.op}{self.bound:g}"

    def met(self, value: float | None) -> bool:
        """Whether a measured value meets it (a time that does not exist never does)."""
        return value is not None and math.isfinite(value) and OPERATORS[self.op](
            value, self.bound)


def nominal_value(scenario: Scenario, infos: Mapping[str, Mapping[str, FmuInfo]],
                  name: str) -> float:
    """The value a parameter has in the scenario's runs (their override, or the FMU's start).

    Raises
    ------
    UserError
        No run has the parameter, or the runs give it different values.
    """
    instance, variable = split_name(name)
    values = set()
    for run in scenario.runs:
        info = infos[run.name].get(instance)
        if info is None or variable not in info.variables:
            continue
        causality, kind, _unit, start = info.variables[variable]
        if causality != "parameter" or kind != "Real":
            raise UserError(f"{name}: {info.path.name} has {variable} as a {kind} "
                            f"{causality}, not a Real parameter")
        values.add(run.parameters.get(name, start))
    if not values:
        raise UserError(f"{name}: no run of {scenario.source} has the parameter "
                        f"'{variable}' on an instance '{instance}'")
    if len(values) > 1 or None in values:
        raise UserError(f"{name}: the runs of {scenario.source} give it different "
                        "values; give an absolute range (abs:LOW:HIGH)")
    return float(values.pop())


def sample_table(variations: Sequence[Variation], nominals: Sequence[float], count: int,
                 seed: int, method: str = "lhs") -> np.ndarray:
    """The parameter values of every sample: ``count`` rows, one SI column per variation.

    Parameters
    ----------
    variations : sequence of Variation
        The ranges.
    nominals : sequence of float
        The nominal value of each (what a factor multiplies).
    count, seed : int
        Samples and the seed of the sampler.
    method : {"lhs", "mc"}
        Latin hypercube (every range cut into ``count`` equal strata, one sample in each) or
        independent uniform draws.

    Returns
    -------
    numpy.ndarray
        Shape ``(count, len(variations))``.
    """
    from scipy.stats import qmc

    dimensions = len(variations)
    if method == "lhs":
        unit = qmc.LatinHypercube(d=dimensions, seed=seed).random(count)
    else:
        unit = np.random.default_rng(seed).random((count, dimensions))
    scale = np.array([nominal if v.relative else 1.0 for v, nominal in zip(variations, nominals)])
    low = np.array([v.low for v in variations]) * scale
    high = np.array([v.high for v in variations]) * scale
    table = low + unit * (high - low)
    for column, variation in enumerate(variations):
        if variation.values:  # equal shares of [0, 1) pick the values
            choices = np.array(variation.values) * scale[column]
            share = np.floor(unit[:, column] * len(choices)).astype(int)
            table[:, column] = choices[np.minimum(share, len(choices) - 1)]
    return table


def check_samples(scenario: Scenario, infos: Mapping[str, Mapping[str, FmuInfo]],
                  names: Sequence[str], values: np.ndarray) -> None:
    """Refuse, before anything runs, samples whose parameters an FMU would refuse.

    Each sample's values, over each run's parameters and the FMUs' start values, go
    through the checks of the FMU's model (``flexjoint build``'s models: impossible values
    and the plant's range of validity), which are the FMU's own checks: the message is the
    one the FMU would log.

    Parameters
    ----------
    scenario : Scenario
        The checked scenario.
    infos : mapping
        Run -> instance -> FmuInfo.
    names : sequence of str
        The varied ``instance.variable`` names.
    values : numpy.ndarray
        The sample table (one row per sample, SI).

    Raises
    ------
    UserError
        Naming how many samples are refused, and the first of them with its values and the
        problem.
    """
    from flexjoint.build import specs

    models = specs()
    refused: list[tuple[int, str]] = []
    for index, row in enumerate(values.tolist()):
        sample = dict(zip(names, row))
        problem = _sample_problem(scenario, infos, models, sample)
        if problem:
            refused.append((index, problem))
    if refused:
        index, problem = refused[0]
        shown = ", ".join(f"{n} = {v!r}" for n, v in zip(names, values[index].tolist()))
        fix = ("give the values as a list, e.g. abs:1,2,4,8" if "whole number" in problem
               else "narrow the range")
        raise UserError(f"{scenario.source}: {len(refused)} of {len(values)} samples are "
                        f"refused ({fix}); sample {index} ({shown}): {problem}")


def _sample_problem(scenario: Scenario, infos: Mapping[str, Mapping[str, FmuInfo]],
                    models: Mapping[str, Any], sample: Mapping[str, float]) -> str:
    """The first problem of one sample in any run ('' for none)."""
    for run in scenario.runs:
        for instance, info in infos[run.name].items():
            spec = models.get(info.model_name)
            if spec is None or spec.validate is None:
                continue
            given = {**run.parameters, **sample}
            own = {k.partition(".")[2]: v for k, v in given.items()
                   if k.partition(".")[0] == instance and k.partition(".")[2] in info.variables}
            for problem in spec.validate({**info.start_values(), **own}):
                return f"runs.{run.name}: {instance}.{problem.split(' ', 1)[0]}: {problem}"
    return ""


@dataclass(frozen=True)
class SweepPlan:
    """Everything a worker needs to run any sample, picklable and self-contained.

    Attributes
    ----------
    scenario : Scenario
        The checked scenario.
    infos : dict
        Run -> instance -> FmuInfo (paths as on the machine that made the plan).
    fmu_files : dict
        FMU path (as in ``infos``) -> its bytes, so a worker on another machine needs no
        shared folder.
    names : tuple of str
        The varied ``instance.variable`` names.
    values : numpy.ndarray
        Row ``i``: the values of sample ``i`` (SI).
    ordering : str or None
        Overrides the scenario's ordering.
    key : str
        A digest of everything above: a worker keeps one loaded state per key.
    engine : {"fmu", "batch"}
        What runs a sample: the FMUs through the master, or the batch engine (the model
        cores, many samples as the lanes of one batch).
    chunk : int
        Samples per task: one for the FMU engine, the lanes of a batch for the other.
    """

    scenario: Scenario
    infos: dict[str, dict[str, FmuInfo]]
    fmu_files: dict[str, bytes]
    names: tuple[str, ...]
    values: np.ndarray
    ordering: str | None
    key: str
    engine: str = "fmu"
    chunk: int = 1

    @property
    def count(self) -> int:
        """The number of samples."""
        return len(self.values)

    @property
    def tasks(self) -> list[range]:
        """The samples of each task, in order: ``chunk`` at a time."""
        return [range(start, min(start + self.chunk, self.count))
                for start in range(0, self.count, self.chunk)]


def make_plan(scenario: Scenario, infos: Mapping[str, Mapping[str, FmuInfo]],
              names: Sequence[str], values: np.ndarray, ordering: str | None = None,
              engine: str = "fmu", chunk: int = 1) -> SweepPlan:
    """Bundle a checked scenario, its FMUs and the sample table into a :class:`SweepPlan`.

    The batch engine reads the FMUs' start values from ``infos`` and needs no FMU file, so
    its plan carries none; ``chunk`` is its number of samples per task (the FMU engine runs
    one sample per task).
    """
    paths = sorted({str(info.path) for run in infos.values() for info in run.values()})
    files = {path: Path(path).read_bytes() for path in paths} if engine == "fmu" else {}
    digest = hashlib.sha256(pickle.dumps((scenario, infos, names, ordering, engine)))
    digest.update(np.ascontiguousarray(values, dtype=float).tobytes())
    for data in files.values():
        digest.update(data)
    return SweepPlan(scenario, {r: dict(i) for r, i in infos.items()}, files, tuple(names),
                     np.asarray(values, dtype=float), ordering, digest.hexdigest()[:16],
                     engine, chunk if engine == "batch" else 1)


@dataclass(frozen=True)
class SampleResult:
    """The metrics of every run of one sample (``run -> metric -> value``), or its error."""

    index: int
    metrics: dict[str, dict[str, float | None]]
    error: str | None = None


class _WorkerState:
    """A worker's loaded plan: its FMUs extracted once, one master reused across samples."""

    def __init__(self, plan: SweepPlan) -> None:
        from flexjoint.cosim.master import Master

        self.key = plan.key
        self.folder = Path(tempfile.mkdtemp(prefix="flexjoint-sweep-"))
        local = {}
        for number, (path, data) in enumerate(sorted(plan.fmu_files.items())):
            local[path] = self.folder / f"{number}_{Path(path).name}"
            local[path].write_bytes(data)
        self.infos = {run: {name: dataclasses.replace(info, path=local[str(info.path)])
                            for name, info in instances.items()}
                      for run, instances in plan.infos.items()}
        self.master = Master()

    def close(self) -> None:
        self.master.close()
        shutil.rmtree(self.folder, ignore_errors=True)


_STATE: list[_WorkerState] = []
_LOCK = threading.Lock()  # the FMUs share this process's Python: one sample at a time


def evaluate_sample(plan: SweepPlan, index: int) -> SampleResult:
    """Run every run of the scenario with sample ``index``'s values; measure each.

    The first call in a process (or the first with a new plan) extracts the FMUs and
    instantiates them; later calls reset and reuse them.  An FMU that refuses the sample's
    values gives a result with ``error`` set instead of raising.

    Parameters
    ----------
    plan : SweepPlan
        The sweep.
    index : int
        The sample, ``0 <= index < plan.count``.

    Returns
    -------
    SampleResult
    """
    from flexjoint.scenarios.runner import run_scenario

    with _LOCK:
        state = _state_for(plan)
        scenario = _reseeded(plan.scenario, index)
        values = dict(zip(plan.names, plan.values[index].tolist()))
        try:
            results = run_scenario(scenario, state.infos, state.master, plan.ordering,
                                   parameters=values)
        except UserError as exc:
            return SampleResult(index, {}, str(exc))
        return SampleResult(index, {r.run.name: dict(r.metrics) for r in results})


def evaluate_task(plan: SweepPlan, task: int) -> list[SampleResult]:
    """Run the samples of task ``task`` (:attr:`SweepPlan.tasks`) on the plan's engine.

    Parameters
    ----------
    plan : SweepPlan
        The sweep.
    task : int
        The task, ``0 <= task < len(plan.tasks)``.

    Returns
    -------
    list of SampleResult
        One per sample of the task, in order.
    """
    samples = plan.tasks[task]
    if plan.engine == "batch":
        from flexjoint.studies.batch_runs import evaluate_samples

        return evaluate_samples(plan, samples)
    return [evaluate_sample(plan, index) for index in samples]


def _state_for(plan: SweepPlan) -> _WorkerState:
    if _STATE and _STATE[0].key == plan.key:
        return _STATE[0]
    while _STATE:
        _STATE.pop().close()
    _STATE.append(_WorkerState(plan))
    return _STATE[0]


def _reseeded(scenario: Scenario, index: int) -> Scenario:
    """The scenario with every noise seed replaced by one derived from it and ``index``."""
    def seed(base: int) -> int:
        return int(np.random.SeedSequence([base, index]).generate_state(1)[0])

    runs = tuple(dataclasses.replace(run, noises=tuple(
        dataclasses.replace(event, seed=seed(event.seed)) for event in run.noises))
        for run in scenario.runs)
    return dataclasses.replace(scenario, runs=runs)


def metric_columns(results: Sequence[SampleResult], run_names: Sequence[str]
                   ) -> list[tuple[str, str]]:
    """The ``(run, metric)`` pairs any sample reports, in run then metric-table order."""
    present = {(run, metric) for r in results for run, m in r.metrics.items() for metric in m}
    return [(run, metric) for run in run_names for metric in METRIC_NAMES
            if (run, metric) in present]


def summarize(plan: SweepPlan, results: Sequence[SampleResult], specs: Sequence[Spec],
              variations: Sequence[Variation], nominals: Sequence[float], seed: int,
              method: str) -> dict[str, Any]:
    """The sweep's statistics (``summary.json``): per run and metric the median and the 5th
    and 95th percentiles, how many samples have no such time (``never``), and per run the
    fraction of samples meeting each spec and all of them.

    A percentile that falls on or next to a sample without the time (a response that never
    settles) is None: the statistics do not pretend such a sample was fast.
    """
    run_names = [run.name for run in plan.scenario.runs]
    columns = metric_columns(results, run_names)
    runs: dict[str, Any] = {}
    for run in run_names:
        measured = [r.metrics.get(run, {}) for r in results]
        stats = {metric: _statistics([m.get(metric) for m in measured])
                 for r, metric in columns if r == run}
        met = {s.text(): _fraction([s.met(m.get(s.metric)) for m in measured]) for s in specs}
        every = _fraction([all(s.met(m.get(s.metric)) for s in specs) for m in measured])
        runs[run] = {"metrics": stats, "specs": met, "all_specs": every if specs else None}
    return {
        "scenario": plan.scenario.name, "samples": len(results), "method": method,
        "seed": seed,
        "vary": {v.name: {"low": v.low, "high": v.high, "relative": v.relative,
                          "nominal": nominal, "range_si": [lo, hi],
                          **({"values": list(v.values)} if v.values else {})}
                 for v, nominal, lo, hi in zip(variations, nominals, plan.values.min(0),
                                               plan.values.max(0))},
        "specs": [s.text() for s in specs],
        "failed_samples": [r.index for r in results if r.error is not None],
        "runs": runs,
    }


_NEVER = 1e300


def _statistics(values: Sequence[float | None]) -> dict[str, float | None]:
    never = sum(1 for v in values if v is None or not math.isfinite(v))
    if not values:
        return {"median": None, "p5": None, "p95": None, "never": 0}
    data = np.array([_NEVER if v is None or not math.isfinite(v) else v for v in values])
    p5, median, p95 = np.percentile(data, [5, 50, 95]).tolist()
    return {"median": _finite(median), "p5": _finite(p5), "p95": _finite(p95), "never": never}


def _finite(value: float) -> float | None:
    return None if abs(value) >= _NEVER * 1e-10 else float(value)


def _fraction(flags: Sequence[bool]) -> float:
    return sum(flags) / len(flags) if flags else 0.0
