"""Baselines: accepted results of a scenario's runs, and the tube a new run must stay in.

A baseline folder holds ``DIR/<scenario>/<run>.csv`` in fmpy's CSV layout (as ``RUN.csv``);
:func:`save_baselines` writes it.  The scenario's ``[baseline]`` table says which signals are
compared and how closely::

    [baseline]
    signals = ["plant.omega2", "plant.e_a"]  # default: the [metrics] output
    abs_tol = 1e-6                           # in each signal's SI unit
    rel_tol = 1e-3                           # of |reference|
    lead_tol = 0.0                           # s: the run may lead the reference by this much
    lag_tol = 0.0                            # s: ... or lag behind it

The tolerances have Simulink Test's meaning: a sample ``y(t)`` passes when the reference,
shifted by up to ``lead_tol`` ahead or ``lag_tol`` behind, comes within
``max(abs_tol, rel_tol*|ref|)`` of it, that is when ``y(t)`` lies in the tube
``[min(ref - tol), max(ref + tol)]`` taken over the reference on ``[t - lag_tol, t + lead_tol]``
(the reference interpolated linearly between its samples).  With all tolerances 0 only the
same values at the same times pass.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from flexjoint.atomic import write_folder_atomically
from flexjoint.errors import UserError
from flexjoint.scenarios.verdicts import Verdict

if TYPE_CHECKING:
    from flexjoint.scenarios.checks import FmuInfo
    from flexjoint.scenarios.runner import RunResult
    from flexjoint.scenarios.schema import Run, Scenario

__all__ = ["DEFAULT_ABS_TOL", "DEFAULT_REL_TOL", "BaselineSpec", "Reference", "Tube",
           "baseline_file", "check_baseline", "compare", "compare_baselines",
           "load_baselines", "read_baseline", "read_reference", "save_baselines",
           "signals_of_run", "tube"]

DEFAULT_ABS_TOL = 1e-6
"""``abs_tol`` when the scenario gives none, in the signal's SI unit."""
DEFAULT_REL_TOL = 1e-3
"""``rel_tol`` when the scenario gives none: 0.1 % of the reference."""
KEYS = ("signals", "abs_tol", "rel_tol", "lead_tol", "lag_tol")
"""The keys of ``[baseline]``."""


@dataclass(frozen=True)
class BaselineSpec:
    """What a baseline comparison compares, and the tube's tolerances.

    Attributes
    ----------
    signals : tuple of str
        ``instance.variable`` of each compared signal.
    abs_tol, rel_tol : float
        The tube's half-width: ``max(abs_tol, rel_tol*|ref|)`` (SI).
    lead_tol, lag_tol : float
        How far (s) the run may lead or lag the reference.
    keys : tuple of str
        Where the file names each signal (``baseline.signals[1]``, or ``metrics.output``).
    """

    signals: tuple[str, ...]
    abs_tol: float = DEFAULT_ABS_TOL
    rel_tol: float = DEFAULT_REL_TOL
    lead_tol: float = 0.0
    lag_tol: float = 0.0
    keys: tuple[str, ...] = ()

    def describe(self) -> str:
        """The tolerances as text (``abs 1e-06, rel 0.001, lead 0 s, lag 0 s``)."""
        return (f"tube abs {self.abs_tol:g}, rel {self.rel_tol:g}, lead {self.lead_tol:g} s, "
                f"lag {self.lag_tol:g} s")


@dataclass(frozen=True)
class Reference:
    """One baseline file read back: its times and the columns asked for."""

    path: Path
    time: np.ndarray
    columns: dict[str, np.ndarray]


@dataclass(frozen=True)
class Tube:
    """The band a signal must stay in at each of its sample times, and the verdict.

    Attributes
    ----------
    lower, upper : numpy.ndarray
        The band at each sample (NaN where the reference does not reach).
    outside : numpy.ndarray
        Indices of the samples outside the band (or beyond the reference's time span).
    excess : numpy.ndarray
        How far each sample lies outside (0 inside; inf beyond the reference's span).
    """

    lower: np.ndarray
    upper: np.ndarray
    outside: np.ndarray
    excess: np.ndarray


def read_baseline(reader: Any, raw: object, output: str | None) -> BaselineSpec | None:
    """Read the ``[baseline]`` table of a scenario file, recording every problem.

    Parameters
    ----------
    reader : flexjoint.scenarios.toml_reader.TableReader
        The scenario's reader (with ``checked_name``).
    raw : object
        The value of ``baseline`` in the file (None when absent).
    output : str or None
        The scenario's ``[metrics] output``, the default signal.

    Returns
    -------
    BaselineSpec or None
        None when there is nothing to compare (no table and no metrics output) or on a
        problem.
    """
    if raw is None:
        return BaselineSpec((output,), keys=("metrics.output",)) if output else None
    if not isinstance(raw, dict):
        reader.problem("baseline", f"{raw!r} is not a table")
        return None
    before = len(reader.problems)
    reader.known_keys(raw, KEYS, "baseline")
    tolerances = {}
    for key, default in (("abs_tol", DEFAULT_ABS_TOL), ("rel_tol", DEFAULT_REL_TOL),
                         ("lead_tol", 0.0), ("lag_tol", 0.0)):
        value = reader.number(raw, key, "baseline", default)
        if value is not None and value < 0:
            reader.problem(f"baseline.{key}", f"{value!r} must be >= 0")
        tolerances[key] = value
    signals, keys = _signals(reader, raw.get("signals"), output)
    if len(reader.problems) > before:
        return None
    return BaselineSpec(signals, keys=keys, **tolerances)


def _signals(reader: Any, raw: object, output: str | None
             ) -> tuple[tuple[str, ...], tuple[str, ...]]:
    if raw is None:
        if output is None:
            reader.problem("baseline.signals", "missing (there is no [metrics] output to "
                           "compare by default)")
            return (), ()
        return (output,), ("metrics.output",)
    if not isinstance(raw, list) or not raw or not all(isinstance(s, str) for s in raw):
        reader.problem("baseline.signals", f"{raw!r} is not a non-empty array of "
                       "\"instance.variable\" strings")
        return (), ()
    signals, keys = [], []
    for number, name in enumerate(raw, start=1):
        key = f"baseline.signals[{number}]"
        if name in signals:
            reader.problem(key, f"'{name}' is named twice")
        elif reader.checked_name(name, key):
            signals.append(name)
            keys.append(key)
    return tuple(signals), tuple(keys)


def check_baseline(scenario: Scenario, infos: Mapping[str, Mapping[str, FmuInfo]]
                   ) -> list[str]:
    """Check the baseline's signals against the runs' FMUs.

    Each signal must be a Real input or output of every run that has its instance, and at
    least one run must have it.

    Parameters
    ----------
    scenario : Scenario
        A scenario whose file passed the schema.
    infos : mapping
        Run name -> instance -> FmuInfo.

    Returns
    -------
    list of str
        The problems, each ``FILE: KEY: what is wrong``.
    """
    spec = scenario.baseline
    if spec is None:
        return []
    problems = []
    for signal, key in zip(spec.signals, spec.keys):
        instance, _, variable = signal.partition(".")
        owners = [run_infos[instance] for run_infos in infos.values() if instance in run_infos]
        for info in owners:
            found = info.variables.get(variable)
            if found is None:
                problems.append(f"{scenario.source}: {key}: '{signal}': {info.model_name} has "
                                f"no variable '{variable}'")
            elif found[1] != "Real" or found[0] not in ("input", "output"):
                problems.append(f"{scenario.source}: {key}: '{signal}' is a {found[1]} "
                                f"{found[0]}; a baseline compares Real inputs and outputs")
        if not owners:
            problems.append(f"{scenario.source}: {key}: no run has the instance '{instance}'")
    return list(dict.fromkeys(problems))


def signals_of_run(spec: BaselineSpec, run: Run) -> tuple[str, ...]:
    """The baseline's signals that ``run`` has (its instances)."""
    return tuple(s for s in spec.signals if s.partition(".")[0] in run.fmus)


def baseline_file(directory: str | Path, scenario: Scenario, run: Run) -> Path:
    """``DIR/<scenario>/<run>.csv``."""
    return Path(directory) / scenario.name / f"{run.name}.csv"


def save_baselines(directory: str | Path, scenario: Scenario, results: Sequence[RunResult],
                   overwrite: bool = False) -> list[Path]:
    """Write each run's recorded rows as its baseline, ``DIR/<scenario>/<run>.csv``.

    The scenario's folder is replaced as a whole (atomically): a baseline of a run that no
    longer exists does not linger.

    Parameters
    ----------
    directory : str or Path
        The baseline folder.
    scenario : Scenario
        The scenario that ran.
    results : sequence of RunResult
        Its runs.
    overwrite : bool
        Write even when the folder holds files the tool did not write (beside them).

    Returns
    -------
    list of Path
        The files written.
    """
    from flexjoint.scenarios.outputs import write_run_csvs

    folder = Path(directory) / scenario.name
    names = write_folder_atomically(folder, lambda staging: write_run_csvs(staging, results),
                                    overwrite=overwrite)
    return [folder / name for name in names]


def load_baselines(directory: str | Path, scenario: Scenario
                   ) -> dict[str, Reference]:
    """Read the baseline of every run that has a compared signal.

    Parameters
    ----------
    directory : str or Path
        The baseline folder.
    scenario : Scenario
        The checked scenario.

    Returns
    -------
    dict
        Run name -> its :class:`Reference` (empty when the scenario compares nothing).

    Raises
    ------
    UserError
        Every problem on one line: a missing file, a missing column, a value that is not a
        finite number, times that do not increase; each naming the file (and line).
    """
    spec = scenario.baseline
    if spec is None:
        return {}
    references, problems = {}, []
    for run in scenario.runs:
        signals = signals_of_run(spec, run)
        if not signals:
            continue
        try:
            references[run.name] = read_reference(baseline_file(directory, scenario, run),
                                                  signals)
        except UserError as exc:
            problems.append(str(exc))
    if problems:
        raise UserError("; ".join(problems))
    return references


def read_reference(path: str | Path, signals: Sequence[str]) -> Reference:
    """Read the columns ``time`` and ``signals`` of a CSV in fmpy's layout.

    Parameters
    ----------
    path : str or Path
        The file.
    signals : sequence of str
        The columns wanted.

    Returns
    -------
    Reference

    Raises
    ------
    UserError
        Naming the file, and the line and column where a value is wrong.
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise UserError(f"{path}: no such baseline file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read the baseline file ({exc})") from None
    if not lines:
        raise UserError(f"{path}: empty file (expected a header line \"time\",...)")
    header = [name.strip().strip('"') for name in lines[0].split(",")]
    missing = [name for name in ("time", *signals) if name not in header]
    if missing:
        raise UserError(f"{path}: line 1: no column {', '.join(missing)} (columns: "
                        f"{', '.join(header)})")
    wanted = {name: header.index(name) for name in ("time", *signals)}
    values = {name: np.empty(len(lines) - 1) for name in wanted}
    for number, line in enumerate(lines[1:], start=2):
        cells = line.split(",")
        for name, column in wanted.items():
            cell = cells[column].strip() if column < len(cells) else ""
            try:
                value = float(cell)
            except ValueError:
                raise UserError(f"{path}: line {number}: column {name}: {cell!r} is not a "
                                "number") from None
            if not math.isfinite(value):
                raise UserError(f"{path}: line {number}: column {name}: {cell} is not "
                                "finite")
            values[name][number - 2] = value
    time = values.pop("time")
    if len(time) < 2:
        raise UserError(f"{path}: {len(time)} sample(s); a baseline needs at least 2")
    steps = np.flatnonzero(np.diff(time) <= 0)
    if len(steps):
        k = int(steps[0])
        raise UserError(f"{path}: line {k + 3}: column time: {float(time[k + 1])!r} does not "
                        f"increase (previous line: {float(time[k])!r})")
    return Reference(path, time, values)


def tube(t: np.ndarray, y: np.ndarray, t_ref: np.ndarray, y_ref: np.ndarray,
         spec: BaselineSpec) -> Tube:
    """The band around a reference at the times ``t``, and the samples of ``y`` outside it.

    Parameters
    ----------
    t, y : numpy.ndarray
        The run's times (s) and values.
    t_ref, y_ref : numpy.ndarray
        The reference's times (increasing) and values.
    spec : BaselineSpec
        The tolerances.

    Returns
    -------
    Tube
        A sample passes when ``lower <= y <= upper``; samples beyond the reference's time
        span fail.
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)

    def tol(ref: np.ndarray) -> np.ndarray:
        return np.maximum(spec.abs_tol, spec.rel_tol * np.abs(ref))

    covered = (t >= t_ref[0] - 1e-12) & (t <= t_ref[-1] + 1e-12)
    a = np.clip(t - spec.lag_tol, t_ref[0], t_ref[-1])
    b = np.clip(t + spec.lead_tol, t_ref[0], t_ref[-1])
    r_a, r_b = np.interp(a, t_ref, y_ref), np.interp(b, t_ref, y_ref)
    lower = np.minimum(r_a - tol(r_a), r_b - tol(r_b))
    upper = np.maximum(r_a + tol(r_a), r_b + tol(r_b))
    first = np.searchsorted(t_ref, a, side="right")  # reference samples strictly inside
    last = np.searchsorted(t_ref, b, side="left")
    some = last > first
    if np.any(some):
        low_ref = np.append(y_ref - tol(y_ref), np.inf)
        high_ref = np.append(y_ref + tol(y_ref), -np.inf)
        bounds = np.column_stack([first, last]).ravel()
        lower[some] = np.minimum(lower, np.minimum.reduceat(low_ref, bounds)[::2])[some]
        upper[some] = np.maximum(upper, np.maximum.reduceat(high_ref, bounds)[::2])[some]
    excess = np.maximum(0.0, np.maximum(y - upper, lower - y))
    excess[~covered] = np.inf
    lower[~covered] = np.nan
    upper[~covered] = np.nan
    return Tube(lower, upper, np.flatnonzero(excess > 0), excess)


def compare(scenario: Scenario, result: RunResult, reference: Reference, signal: str
            ) -> Verdict:
    """Compare one signal of one run with its baseline.

    Parameters
    ----------
    scenario : Scenario
        The scenario (its name and ``[baseline]``).
    result : RunResult
        The run.
    reference : Reference
        Its baseline.
    signal : str
        The compared ``instance.variable``.

    Returns
    -------
    Verdict
        Named ``baseline SIGNAL``; a failure names the signal, the first and the worst time
        outside the tube, the value there and the allowed band.
    """
    spec = scenario.baseline
    t, y = result.rows["time"], np.asarray(result.rows[signal], float)
    band = tube(t, y, reference.time, reference.columns[signal], spec)
    unit = result.units.get(signal)
    u = f" {unit}" if unit else ""
    name = f"baseline {signal}"
    if len(band.outside) == 0:
        return Verdict(scenario.name, result.run.name, name, "baseline",
                       f"inside at all {len(t)} samples", spec.describe(), True)
    beyond = np.flatnonzero(np.isinf(band.excess))
    if len(beyond):
        k = int(beyond[0])
        detail = (f"{signal}: at {t[k]:.6g} s the run is beyond the baseline's time span "
                  f"[{reference.time[0]:.6g}, {reference.time[-1]:.6g}] s "
                  f"({reference.path})")
        return Verdict(scenario.name, result.run.name, name, "baseline",
                       f"{len(band.outside)} of {len(t)} samples outside", spec.describe(),
                       False, detail)
    first, worst = int(band.outside[0]), int(np.argmax(band.excess))

    def at(k: int) -> str:
        return (f"{t[k]:.6g} s: {y[k]:.6g}{u}, allowed [{band.lower[k]:.6g}, "
                f"{band.upper[k]:.6g}]{u}")

    detail = (f"{signal} outside the tube in {len(band.outside)} of {len(t)} samples; first "
              f"at {at(first)}; worst at {at(worst)}")
    return Verdict(scenario.name, result.run.name, name, "baseline",
                   f"{len(band.outside)} of {len(t)} samples outside, worst by "
                   f"{band.excess[worst]:.3g}{u} at {t[worst]:.6g} s", spec.describe(), False,
                   detail)


def compare_baselines(scenario: Scenario, results: Sequence[RunResult],
                      references: Mapping[str, Reference]) -> list[Verdict]:
    """Compare every baseline signal of every run that has a reference.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    results : sequence of RunResult
        Its runs.
    references : mapping
        Run name -> Reference, from :func:`load_baselines`.

    Returns
    -------
    list of Verdict
        One per run and signal the run recorded, in the order of the runs.
    """
    spec = scenario.baseline
    verdicts = []
    for result in results:
        reference = references.get(result.run.name)
        if spec is None or reference is None:
            continue
        for signal in signals_of_run(spec, result.run):
            if signal in result.rows.dtype.names:
                verdicts.append(compare(scenario, result, reference, signal))
    return verdicts
