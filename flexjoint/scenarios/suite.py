"""Check, run and write a set of scenario files: the library behind ``flexjoint run``.

:func:`run_scenarios` checks every file (building the FMUs they use when missing or outdated)
before anything runs, then runs each scenario on one master and writes its output folder
(``RUN.csv`` per run, ``metrics.json``, PNG plots).  :func:`read_results` reads such a folder
back; :func:`format_table` is the comparison table the command prints.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flexjoint.build import FMU_DIR
from flexjoint.errors import UserError
from flexjoint.scenarios.checks import FmuInfo
from flexjoint.scenarios.metrics import BAND, METRIC_NAMES
from flexjoint.scenarios.runner import RunResult
from flexjoint.scenarios.schema import Scenario

__all__ = [
    "RESULTS_DIR",
    "SavedResults",
    "ScenarioResult",
    "check_output_folders",
    "check_scenario",
    "format_table",
    "read_results",
    "run_prepared",
    "run_scenarios",
]

RESULTS_DIR = Path("results")
"""Where ``flexjoint run`` writes by default: ``results/`` in the current directory."""
HEADINGS = {"overshoot_pct": "overshoot %", "rise_time_s": "rise s",
            "settling_time_s": "settling s", "steady_state_error_pct": "ss error %",
            "iae": "IAE rad", "recovery_time_s": "recovery s",
            "max_deviation_pct": "max dev %", "rms_deviation_pct": "rms dev %",
            "twist_peak_mrad": "twist peak mrad", "twist_rms_mrad": "twist rms mrad",
            "effort_rms_v": "effort V", "final_omega1_rad_s": "omega1 end rad/s", "final_omega2_rad_s": "omega2 end rad/s",
            "ring_frequency_hz": "ring Hz", "damping_ratio": "damping"}


@dataclass(frozen=True)
class ScenarioResult:
    """One scenario that ran: the scenario, its runs and the folder it was written to."""

    scenario: Scenario
    runs: list[RunResult]
    folder: Path

    def run(self, name: str) -> RunResult:
        """The result of the run called ``name``."""
        for result in self.runs:
            if result.run.name == name:
                return result
        raise KeyError(f"{self.scenario.name}: no run {name!r} "
                       f"(runs: {', '.join(r.run.name for r in self.runs)})")


@dataclass(frozen=True)
class SavedResults:
    """A scenario's output folder read back: ``metrics.json`` and each run's CSV."""

    metrics: dict[str, Any]
    runs: dict[str, np.ndarray]
    """Run name -> structured array with ``time`` first, columns ``instance.variable``."""


def check_scenario(path: str | Path, fmu_dir: str | Path = FMU_DIR) -> Scenario:
    """Load a scenario file and check it against the FMUs it names (built when missing).

    Parameters
    ----------
    path : str or Path
        The scenario file (TOML).
    fmu_dir : str or Path
        Where the FMUs are, and are built when missing or outdated.

    Returns
    -------
    Scenario
        The checked scenario, values in SI units.

    Raises
    ------
    UserError
        Every problem at once, each naming the file and the key.

    See Also
    --------
    flexjoint.scenarios.schema.load_scenario : the file alone, without the FMUs.
    """
    from flexjoint.scenarios.runner import prepare

    [(scenario, _)] = prepare([path], Path(fmu_dir))
    return scenario


def run_scenarios(paths: Sequence[str | Path], output_dir: str | Path = RESULTS_DIR,
                  ordering: str | None = None, fmu_dir: str | Path = FMU_DIR,
                  overwrite: bool = False) -> list[ScenarioResult]:
    """Check, run and write scenarios; the library function behind ``flexjoint run``.

    Parameters
    ----------
    paths : sequence of Path
        Scenario files; all are checked before any runs.
    output_dir : Path
        Each scenario writes ``output_dir/<name>/``.
    ordering : str, optional
        Overrides the scenarios' ordering.
    fmu_dir : Path
        Where the FMUs are built.
    overwrite : bool
        Write a scenario's folder even when it holds files the tool did not write (beside
        them, never over them; see :func:`flexjoint.atomic.write_folder_atomically`).

    Returns
    -------
    list of ScenarioResult
        One per file, in the order given.

    Raises
    ------
    UserError
        A bad scenario (before anything runs), an output folder that holds files the tool
        did not write, or an FMU that refused a call (that scenario's folder is not
        written).
    """
    from flexjoint.scenarios.runner import prepare

    prepared = prepare(paths, Path(fmu_dir))
    check_output_folders(prepared, output_dir, overwrite)
    return list(run_prepared(prepared, output_dir, ordering, overwrite))


def check_output_folders(prepared: Sequence[tuple[Scenario, object]], output_dir: str | Path,
                         overwrite: bool = False) -> None:
    """Refuse, before anything runs, every scenario folder that holds files the tool did not
    write (:func:`flexjoint.atomic.check_output_folder`), all in one message."""
    from flexjoint.atomic import check_output_folder

    problems = []
    for scenario, _ in prepared:
        try:
            check_output_folder(Path(output_dir) / scenario.name, overwrite)
        except UserError as exc:
            problems.append(str(exc))
    if problems:
        raise UserError("; ".join(problems))


def run_prepared(prepared: Sequence[tuple[Scenario, Mapping[str, Mapping[str, FmuInfo]]]],
                 output_dir: str | Path = RESULTS_DIR, ordering: str | None = None,
                 overwrite: bool = False) -> Iterator[ScenarioResult]:
    """Run checked scenarios on one master, writing each one's folder; yield each in turn.

    Parameters
    ----------
    prepared : sequence of (Scenario, dict)
        What :func:`flexjoint.scenarios.runner.prepare` returned.
    output_dir, ordering, overwrite
        As in :func:`run_scenarios`.

    Yields
    ------
    ScenarioResult
        Each scenario once its folder is written.
    """
    from flexjoint.cosim.master import Master
    from flexjoint.progress import Progress
    from flexjoint.scenarios.outputs import write_results
    from flexjoint.scenarios.runner import run_scenario

    total = sum(len(s.runs) for s, _ in prepared)
    with Master() as master, Progress(total, "run") as progress:
        for scenario, infos in prepared:
            results = run_scenario(
                scenario, infos, master, ordering,
                on_run=lambda r, s=scenario: progress.advance(f"{s.name}/{r.run.name}"))
            folder = Path(output_dir) / scenario.name
            write_results(folder, scenario, results, overwrite=overwrite)
            yield ScenarioResult(scenario, results, folder)


def read_results(folder: str | Path) -> SavedResults:
    """Read an output folder of :func:`run_scenarios` (``metrics.json`` and the runs' CSVs).

    Parameters
    ----------
    folder : str or Path
        ``DIR/<scenario name>/`` as ``flexjoint run -o DIR`` wrote it.

    Returns
    -------
    SavedResults

    Raises
    ------
    UserError
        When the folder holds no ``metrics.json``.
    """
    from fmpy.util import read_csv

    folder = Path(folder)
    try:
        metrics = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{folder}: no metrics.json (not a folder written by flexjoint run)")
    runs = {name: read_csv(str(folder / f"{name}.csv")) for name in metrics["runs"]}
    return SavedResults(metrics, runs)


def format_table(scenario: Scenario, results: Sequence[RunResult]) -> str:
    """The comparison table: one row per run, one column per metric, paper's figure in ().

    Parameters
    ----------
    scenario : Scenario
        The scenario (its name and description head the table).
    results : sequence of RunResult
        Its runs.

    Returns
    -------
    str
    """
    columns = [m for m in METRIC_NAMES if any(m in r.metrics for r in results)]
    rows = [["run", "controller", *(HEADINGS[m] for m in columns)]]
    for result in results:
        cells = [_cell(m, result.metrics.get(m), result.run.paper.get(m))
                 if m in result.metrics else "" for m in columns]
        rows.append([result.run.name, result.controller or "-", *cells])
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = [f"{scenario.name}: {scenario.description}".rstrip(": ")]
    for number, row in enumerate(rows):
        lines.append("  ".join(cell.ljust(w) if i < 2 else cell.rjust(w)
                               for i, (cell, w) in enumerate(zip(row, widths))))
        if number == 0:
            lines.append("  ".join("-" * w for w in widths))
    if any(r.run.paper for r in results):
        lines.append("(in brackets: the paper's figure, section 5)")
    return "\n".join(lines)


def _cell(metric: str, ours: float | None, paper: float | None) -> str:
    if ours is None or not math.isfinite(ours):
        text = "never"
    elif metric == "recovery_time_s" and ours == 0.0:
        text = f"never left +-{BAND:.0%}"  # the disturbance never took it out of the band
    else:
        text = f"{ours:.3g}"
    return f"{text} ({paper:g})" if paper is not None else text
