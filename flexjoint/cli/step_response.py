"""``flexjoint step-response [--voltage V]``: the plant FMU alone under a constant voltage."""

from __future__ import annotations

import argparse
from typing import Any

from flexjoint.cli.options import add_fmu_dir

__all__ = ["add_parser"]


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``step-response`` subcommand to the ``flexjoint`` parser's subparsers."""
    step = subparsers.add_parser(
        "step-response", help="open-loop voltage step of the plant FMU",
        description="Run the plant FMU alone with a constant armature voltage (the paper's "
                    "22 V identification test) and print the speeds of both joints.")
    step.add_argument("--voltage", type=float, default=22.0,
                      help="armature voltage, V (default 22)")
    step.add_argument("--stop-time", type=float, default=10.0, help="s (default 10)")
    step.add_argument("--step-size", type=float, default=0.005, help="s (default 0.005)")
    step.add_argument("--print-interval", type=float, default=0.5,
                      help="time between printed rows, s (default 0.5)")
    add_fmu_dir(step)
    step.set_defaults(func=_cmd_step_response)
    return step


def _cmd_step_response(args: argparse.Namespace) -> int:
    from flexjoint.build import ensure_built
    from flexjoint.cosim.step_response import format_table, plant_step_response

    fmu = ensure_built(args.fmu_dir, ["FlexibleJointPlant"])["FlexibleJointPlant"]
    result = plant_step_response(fmu, voltage=args.voltage, stop_time=args.stop_time,
                                 step_size=args.step_size)
    print(format_table(result, every=args.print_interval))
    return 0
