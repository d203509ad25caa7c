"""Options that several subcommands share, each written once."""

from __future__ import annotations

import argparse
from pathlib import Path

from flexjoint.build import FMU_DIR
from flexjoint.cosim.names import ORDERINGS

__all__ = ["add_fmu_dir", "add_overwrite", "add_scenario_runs"]


def add_fmu_dir(parser: argparse.ArgumentParser) -> None:
    """``--fmu-dir DIR``: where the FMUs are, built when missing or outdated."""
    parser.add_argument("--fmu-dir", type=Path, default=FMU_DIR,
                        help="where the FMUs are (built when missing or outdated; default fmus)")


def add_overwrite(parser: argparse.ArgumentParser) -> None:
    """``--overwrite``: write into an output folder that holds files flexjoint did not write."""
    parser.add_argument("--overwrite", action="store_true",
                        help="write into an output folder that holds files flexjoint did not "
                             "write: beside them, never over them")


def add_scenario_runs(parser: argparse.ArgumentParser, verb: str) -> None:
    """What a command that runs scenarios takes: the files or ``--all``, the output folder,
    the ordering, the FMU folder and ``--overwrite`` (``verb``: "run", "test")."""
    parser.add_argument("scenarios", nargs="*", type=Path, metavar="SCENARIO",
                        help="scenario files (TOML)")
    parser.add_argument("--all", action="store_true",
                        help=f"{verb} every scenarios/*.toml as well")
    parser.add_argument("-o", "--output-dir", type=Path, default=Path("results"),
                        metavar="DIR", help="folder for the results, one sub-folder per "
                                            "scenario (default: results)")
    parser.add_argument("--ordering", choices=ORDERINGS, default=None,
                        help="override the scenarios' ordering")
    add_fmu_dir(parser)
    add_overwrite(parser)
