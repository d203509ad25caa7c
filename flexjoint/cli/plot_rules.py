"""``flexjoint plot-rules [-o DIR]``: pictures of Table 1's rule surfaces and the fuzzy sets."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

__all__ = ["add_parser"]


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``plot-rules`` subcommand to the ``flexjoint`` parser's subparsers."""
    rules = subparsers.add_parser(
        "plot-rules", help="PNG pictures of Table 1 and the fuzzy sets",
        description="Draw the surfaces of the fuzzy outputs over the two inputs and the "
                    "membership functions (Fig. 7).")
    rules.add_argument("-o", "--output-dir", type=Path, default=Path("results/rules"),
                       help="folder for the PNG files (default: results/rules)")
    rules.set_defaults(func=_cmd_plot_rules)
    return rules


def _cmd_plot_rules(args: argparse.Namespace) -> int:
    from flexjoint.studies.rule_surfaces import plot_rules

    for path in plot_rules(args.output_dir):
        print(f"written: {path}")
    return 0
