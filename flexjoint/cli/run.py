"""``flexjoint run SCENARIO... [-o DIR] [--ordering jacobi] [--all]``: run scenarios.

Every scenario is checked (and its FMUs built when missing or outdated) before anything
runs; then each runs on one master, prints a comparison table (runs x metrics, the paper's
figure beside ours where the scenario gives one) and writes ``DIR/<scenario name>/``.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from flexjoint.cli.options import add_scenario_runs
from flexjoint.errors import UserError

__all__ = ["add_parser", "scenario_files"]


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
    add_scenario_runs(run, "run")
    run.set_defaults(func=_cmd_run)
    return run


def _cmd_run(args: argparse.Namespace) -> int:
    from flexjoint.scenarios.suite import format_table, run_scenarios

    paths = scenario_files(args.scenarios, args.all)
    for result in run_scenarios(paths, output_dir=args.output_dir, ordering=args.ordering,
                                fmu_dir=args.fmu_dir, overwrite=args.overwrite):
        print(format_table(result.scenario, result.runs))
        print(f"written: {result.folder}/\n")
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
