"""Scenario tests: run scenarios as ``flexjoint run`` does, then judge them.

:func:`assess_scenarios` is the library behind ``flexjoint test``: it checks every file and
every baseline it is to compare with before anything runs (a problem: :class:`UserError`,
nothing written), runs each scenario on one master, writes its output folder as ``flexjoint
run`` does, judges its requirements (:mod:`flexjoint.scenarios.requirements`) and compares
its baseline signals (:mod:`flexjoint.scenarios.baselines`), and can save the runs as the
new baselines.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from flexjoint.build import FMU_DIR
from flexjoint.scenarios.suite import RESULTS_DIR, ScenarioResult
from flexjoint.scenarios.verdicts import Verdict

__all__ = ["Assessment", "all_verdicts", "assess_scenarios"]


@dataclass(frozen=True)
class Assessment:
    """One scenario that ran and was judged.

    Attributes
    ----------
    result : ScenarioResult
        The scenario, its runs and the folder its outputs went to.
    verdicts : list of Verdict
        Its requirements (file order, then runs), then its baseline signals.
    seconds : float
        Wall time of its runs and checks.
    saved : list of Path
        The baseline files written (with ``save_baseline_dir``).
    notes : list of str
        What was not checked and why (a scenario without requirements ...).
    """

    result: ScenarioResult
    verdicts: list[Verdict]
    seconds: float
    saved: list[Path] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        """Whether every check holds."""
        return all(v.passed for v in self.verdicts)


def all_verdicts(assessments: Sequence[Assessment]) -> list[Verdict]:
    """Every verdict of every scenario, in order."""
    return [v for a in assessments for v in a.verdicts]


def assess_scenarios(paths: Sequence[str | Path], output_dir: str | Path = RESULTS_DIR,
                     fmu_dir: str | Path = FMU_DIR, baseline_dir: str | Path | None = None,
                     save_baseline_dir: str | Path | None = None,
                     ordering: str | None = None, overwrite: bool = False) -> list[Assessment]:
    """Run scenarios, write their outputs, and judge their requirements and baselines.

    Parameters
    ----------
    paths : sequence of str or Path
        Scenario files; every one is checked before any runs.
    output_dir : str or Path
        Each scenario writes ``output_dir/<name>/`` (``RUN.csv``, ``metrics.json``, plots).
    fmu_dir : str or Path
        Where the FMUs are (built when missing or outdated).
    baseline_dir : str or Path, optional
        Compare each run's baseline signals with ``baseline_dir/<scenario>/<run>.csv``.
    save_baseline_dir : str or Path, optional
        Write each run as its baseline, ``save_baseline_dir/<scenario>/<run>.csv`` (after
        the comparison, so the same folder may be compared with and then replaced).
    ordering : str, optional
        Overrides the scenarios' ordering.
    overwrite : bool
        Write output and baseline folders even when they hold files the tool did not write
        (beside them, never over them).

    Returns
    -------
    list of Assessment
        One per file, in the order given.

    Raises
    ------
    UserError
        A bad scenario, requirement or baseline table, or a baseline file that is missing or
        unreadable (all before anything runs); an FMU that refused a call.
    """
    from flexjoint.scenarios.baselines import compare_baselines, load_baselines, save_baselines
    from flexjoint.scenarios.requirements import evaluate_requirements
    from flexjoint.scenarios.runner import prepare
    from flexjoint.scenarios.suite import check_output_folders, run_prepared

    prepared = prepare(paths, Path(fmu_dir))
    check_output_folders(prepared, output_dir, overwrite)
    if save_baseline_dir is not None:
        check_output_folders(prepared, save_baseline_dir, overwrite)
    references = {}
    if baseline_dir is not None:
        from flexjoint.errors import UserError

        problems = []
        for scenario, _ in prepared:
            try:
                references[scenario.source] = load_baselines(baseline_dir, scenario)
            except UserError as exc:
                problems.append(str(exc))
        if problems:
            raise UserError("; ".join(problems))
    assessments = []
    began = time.monotonic()
    for result in run_prepared(prepared, output_dir, ordering, overwrite):
        scenario, results = result.scenario, result.runs
        verdicts = evaluate_requirements(scenario, results)
        notes = [] if scenario.requirements else [f"{scenario.name}: no requirements"]
        if baseline_dir is not None:
            if scenario.baseline is None:
                notes.append(f"{scenario.name}: no baseline signals (no [baseline] "
                             "signals and no [metrics] output)")
            verdicts += compare_baselines(scenario, results, references[scenario.source])
        saved = []
        if save_baseline_dir is not None:
            saved = save_baselines(save_baseline_dir, scenario, results, overwrite)
        assessments.append(Assessment(result, verdicts, time.monotonic() - began, saved, notes))
        began = time.monotonic()
    return assessments
