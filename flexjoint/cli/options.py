"""Options that several subcommands share, each written once."""

from __future__ import annotations

import argparse
from pathlib import Path

from flexjoint.build import FMU_DIR

__all__ = ["add_fmu_dir", "add_overwrite"]


def add_fmu_dir(parser: argparse.ArgumentParser) -> None:
    """``--fmu-dir DIR``: where the FMUs are, built when missing or outdated."""
    parser.add_argument("--fmu-dir", type=Path, default=FMU_DIR,
                        help="where the FMUs are (built when missing or outdated; default fmus)")


def add_overwrite(parser: argparse.ArgumentParser) -> None:
    """``--overwrite``: write into an output folder that holds files flexjoint did not write."""
    parser.add_argument("--overwrite", action="store_true",
                        help="write into an output folder that holds files flexjoint did not "
                             "write: beside them, never over them")
