"""``flexjoint test SCENARIO... [--all] [-o DIR] [--junit FILE.xml] [--html FILE.html]
[--baseline DIR] [--save-baseline DIR]``: run scenarios and judge them.

Runs like ``flexjoint run`` (the same outputs), then prints one verdict table (scenario, run,
requirement, measured, bound, pass/FAIL) and exits 0 when everything holds, 1 when anything
fails, 2 on bad input (nothing written).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from flexjoint.cli.options import add_scenario_runs
from flexjoint.errors import UserError

__all__ = ["add_parser"]


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``test`` subcommand to the ``flexjoint`` parser's subparsers.

    Parameters
    ----------
    subparsers : argparse subparsers action
        What ``ArgumentParser.add_subparsers`` returned.

    Returns
    -------
    argparse.ArgumentParser
        The ``test`` parser.
    """
    test = subparsers.add_parser(
        "test", help="run scenarios and judge their requirements and baselines (CI)",
        description="Run scenario files as 'flexjoint run' does, then judge each run's "
                    "[[requirements]] and, with --baseline, compare its signals with an "
                    "accepted result. Exit status 0: everything holds; 1: a check fails; "
                    "2: bad input.")
    add_scenario_runs(test, "test")
    test.add_argument("--junit", type=Path, default=None, metavar="FILE.xml",
                      help="write the verdicts as JUnit XML")
    test.add_argument("--html", type=Path, default=None, metavar="FILE.html",
                      help="write a self-contained HTML report (verdicts, metrics, plots)")
    test.add_argument("--baseline", type=Path, default=None, metavar="DIR",
                      help="compare each run with DIR/<scenario>/<run>.csv")
    test.add_argument("--save-baseline", type=Path, default=None, metavar="DIR",
                      help="write each run as its baseline, DIR/<scenario>/<run>.csv")
    test.set_defaults(func=_cmd_test)
    return test


def _cmd_test(args: argparse.Namespace) -> int:
    from flexjoint.cli.run import scenario_files
    from flexjoint.scenarios.assessment import all_verdicts, assess_scenarios
    from flexjoint.scenarios.suite import format_table
    from flexjoint.scenarios.verdicts import format_verdicts

    paths = scenario_files(args.scenarios, args.all)
    for option, path in (("--junit", args.junit), ("--html", args.html)):
        if path is not None and path.is_dir():
            raise UserError(f"{option} {path}: is a folder; name the file to write")
    assessments = assess_scenarios(
        paths, output_dir=args.output_dir, fmu_dir=args.fmu_dir, baseline_dir=args.baseline,
        save_baseline_dir=args.save_baseline, ordering=args.ordering, overwrite=args.overwrite)
    for assessment in assessments:
        print(format_table(assessment.result.scenario, assessment.result.runs))
        print(f"written: {assessment.result.folder}/")
        for note in assessment.notes:
            print(f"note: {note}")
        print()
    print(format_verdicts(all_verdicts(assessments)))
    if args.save_baseline is not None:
        print(f"written: {args.save_baseline}/ (baselines)")
    if args.junit is not None:
        from flexjoint.scenarios.junit import write_junit
        print(f"written: {write_junit(args.junit, assessments)} (JUnit XML)")
    if args.html is not None:
        from flexjoint.scenarios.html_report import write_html_report
        print(f"written: {write_html_report(args.html, assessments)} (HTML report)")
    return 0 if all(a.passed for a in assessments) else 1
