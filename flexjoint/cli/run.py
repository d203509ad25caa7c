"""``flexjoint run SCENARIO... [-o DIR] [--ordering jacobi] [--all]``: run scenarios.

Every scenario is checked (and its FMUs built when missing or outdated) before anything
runs; then each runs on one master, prints a comparison table (runs x metrics, the paper's
figure beside ours where the scenario gives one) and writes ``DIR/<scenario name>/``.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flexjoint.build import FMU_DIR
from flexjoint.errors import UserError

if TYPE_CHECKING:
    from flexjoint.scenarios.runner import RunResult
    from flexjoint.scenarios.schema import Scenario

__all__ = ["ORDERING_CHOICES", "add_parser", "format_table", "run_scenarios", "scenario_files"]

RESULTS_DIR = Path("results")
ORDERING_CHOICES = ("gauss-seidel", "jacobi")
"""``flexjoint.cosim.master.ORDERINGS`` (a test holds them equal), written out so that building the
parser does not import numpy and fmpy."""
HEADINGS = {"overshoot_pct": "overshoot %", "rise_time_s": "rise s",
            "settling_time_s": "settling s", "steady_state_error_pct": "ss error %",
            "iae": "IAE rad", "recovery_time_s": "recovery s",
            "max_deviation_pct": "max dev %", "rms_deviation_pct": "rms dev %"}


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``run`` subcommand to the ``flexjoint`` parser's subparsers.

    Parameters
    ----------
    subparsers : argparse subparsers action
        What ``ArgumentParser.add_subparsers`` returned.

    Returns
    -------
    argparse.ArgumentParser
        The ``run`` parser.
    """
    run = subparsers.add_parser(
        "run", help="run scenarios (the paper's Figs. 8, 9a, 9b ...)",
        description="Run scenario files through the fmpy master; print a comparison table "
                    "and write RUN.csv, metrics.json and plots into DIR/<scenario name>/.")
    run.add_argument("scenarios", nargs="*", type=Path, metavar="SCENARIO",
                     help="scenario files (TOML)")
    run.add_argument("--all", action="store_true",
                     help="run every scenarios/*.toml as well")
    run.add_argument("-o", "--output-dir", type=Path, default=RESULTS_DIR, metavar="DIR",
                     help="folder for the results, one sub-folder per scenario "
                          "(default: results)")
    run.add_argument("--ordering", choices=ORDERING_CHOICES, default=None,
                     help="override the scenarios' ordering")
    run.add_argument("--fmu-dir", type=Path, default=FMU_DIR,
                     help="where the FMUs are (built when missing or outdated; default fmus)")
    run.set_defaults(func=_cmd_run)
    return run


def _cmd_run(args: argparse.Namespace) -> int:
    paths = scenario_files(args.scenarios, args.all)
    for scenario, results in run_scenarios(paths, output_dir=args.output_dir,
                                           ordering=args.ordering, fmu_dir=args.fmu_dir):
        print(format_table(scenario, results))
        print(f"written: {args.output_dir / scenario.name}/\n")
    return 0


def scenario_files(paths: Sequence[Path], every: bool = False) -> list[Path]:
    """The files to run: ``paths``, and with ``every`` each ``scenarios/*.toml``.

    Parameters
    ----------
    paths : sequence of Path
        Files named on the command line.
    every : bool
        Add the scenarios folder's files (``./scenarios`` or the repository's).

    Returns
    -------
    list of Path
        Without duplicates.

    Raises
    ------
    UserError
        When no file is named.
    """
    files = list(paths)
    if every:
        folder = Path("scenarios")
        if not folder.is_dir():
            raise UserError(f"--all: no scenarios/ folder in {Path.cwd()}")
        files += sorted(folder.glob("*.toml"))
    if not files:
        raise UserError("name at least one scenario file, or give --all")
    unique = {str(Path(f).resolve()): f for f in files}
    return list(unique.values())


def run_scenarios(paths: Sequence[Path], output_dir: Path = RESULTS_DIR,
                  ordering: str | None = None, fmu_dir: Path = FMU_DIR
                  ) -> list[tuple[Scenario, list[RunResult]]]:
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

    Returns
    -------
    list of (Scenario, list of RunResult)

    Raises
    ------
    UserError
        A bad scenario (before anything runs) or an FMU that refused a call (that
        scenario's folder is not written).
    """
    from flexjoint.cosim.master import Master
    from flexjoint.progress import Progress
    from flexjoint.scenarios.outputs import write_results
    from flexjoint.scenarios.runner import prepare, run_scenario

    prepared = prepare(paths, fmu_dir)
    done = []
    total = sum(len(s.runs) for s, _ in prepared)
    with Master() as master, Progress(total, "run") as progress:
        for scenario, infos in prepared:
            results = run_scenario(
                scenario, infos, master, ordering,
                on_run=lambda r, s=scenario: progress.advance(f"{s.name}/{r.run.name}"))
            write_results(Path(output_dir) / scenario.name, scenario, results)
            done.append((scenario, results))
    return done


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
    from flexjoint.scenarios.metrics import METRIC_NAMES

    columns = [m for m in METRIC_NAMES if any(m in r.metrics for r in results)]
    rows = [["run", "controller", *(HEADINGS[m] for m in columns)]]
    for result in results:
        cells = [_cell(result.metrics.get(m), result.run.paper.get(m)) if m in result.metrics
                 else "" for m in columns]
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


def _cell(ours: float | None, paper: float | None) -> str:
    text = "never" if ours is None or not math.isfinite(ours) else f"{ours:.3g}"
    return f"{text} ({paper:g})" if paper is not None else text
