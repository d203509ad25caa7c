"""The ``flexjoint`` command: one parser, one subcommand per library function.

Bad input (a missing file, an unknown key, an impossible value) is answered with a one-line
message naming the file and key, and exit status 2; never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

from flexjoint.errors import UserError
from flexjoint.process_exit import run_then_exit

__all__ = ["build_parser", "main"]

Command = Callable[[argparse.Namespace], int]


def _cmd_build(args: argparse.Namespace) -> int:
    from flexjoint.build import build_fmus, specs
    from flexjoint.progress import Progress

    models = args.only or list(specs())
    with Progress(len(models), "build") as progress:
        build_fmus(args.output_dir, args.params, models,
                   on_built=lambda path: progress.advance(str(path)))
    if args.cross_check is not None:
        from flexjoint.interop.cross_check import write_cross_check
        write_cross_check(args.cross_check, {m: args.output_dir / f"{m}.fmu" for m in models})
    return 0


def _cmd_step_response(args: argparse.Namespace) -> int:
    from flexjoint.build import ensure_built
    from flexjoint.cosim.step_response import format_table, plant_step_response

    fmu = ensure_built(args.fmu_dir, ["FlexibleJointPlant"])["FlexibleJointPlant"]
    result = plant_step_response(fmu, voltage=args.voltage, stop_time=args.stop_time,
                                 step_size=args.step_size)
    print(format_table(result, every=args.print_interval))
    return 0


def _cmd_plot_rules(args: argparse.Namespace) -> int:
    from flexjoint.studies.rule_surfaces import plot_rules

    for path in plot_rules(args.output_dir):
        print(path)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of the ``flexjoint`` command."""
    parser = argparse.ArgumentParser(
        prog="flexjoint",
        description="Flexible-joint robot plant and fuzzy PID as FMI 2.0 FMUs (pythonfmu), "
                    "with an fmpy master.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    build = sub.add_parser("build", help="build the FMUs into fmus/",
                           description="Build every FMU (or those named by --only).")
    build.add_argument("-o", "--output-dir", type=Path, default=Path("fmus"),
                       help="folder for the FMUs (default: fmus)")
    build.add_argument("--params", type=Path, default=None, metavar="FILE.toml",
                       help="parameter file whose values become the FMUs' start values")
    build.add_argument("--only", nargs="+", metavar="MODEL", choices=_model_names(),
                       help="build only these FMUs")
    build.add_argument("--cross-check", type=Path, default=None, metavar="DIR",
                       help="also write the FMI cross-check files of each FMU under DIR")
    build.set_defaults(func=_cmd_build)

    step = sub.add_parser("step-response", help="open-loop voltage step of the plant FMU",
                          description="Run the plant FMU alone with a constant armature "
                                      "voltage (the paper's 22 V identification test) and "
                                      "print the speeds of both joints.")
    step.add_argument("--voltage", type=float, default=22.0, help="armature voltage, V")
    step.add_argument("--stop-time", type=float, default=10.0, help="s (default 10)")
    step.add_argument("--step-size", type=float, default=0.005, help="s (default 0.005)")
    step.add_argument("--print-interval", type=float, default=0.5,
                      help="time between printed rows, s (default 0.5)")
    step.add_argument("--fmu-dir", type=Path, default=Path("fmus"),
                      help="where the FMUs are (built when missing or outdated)")
    step.set_defaults(func=_cmd_step_response)

    rules = sub.add_parser("plot-rules", help="PNG pictures of Table 1 and the fuzzy sets",
                           description="Draw the surfaces of the fuzzy outputs over the two "
                                       "inputs and the membership functions (Fig. 7).")
    rules.add_argument("-o", "--output-dir", type=Path, default=Path("results/rules"),
                       help="folder for the PNG files (default: results/rules)")
    rules.set_defaults(func=_cmd_plot_rules)
    from flexjoint.cli.run import add_parser as add_run_parser
    add_run_parser(sub)
    from flexjoint.cli.tune import add_parser as add_tune_parser
    add_tune_parser(sub)
    from flexjoint.cli.sweep import add_parser as add_sweep_parser
    add_sweep_parser(sub)
    from flexjoint.cli.interop import add_parsers as add_interop_parsers
    add_interop_parsers(sub)
    from flexjoint.cli.identify import add_parsers as add_identify_parsers
    add_identify_parsers(sub)
    return parser


def _model_names() -> list[str]:
    from flexjoint.build import SPEC_FACTORIES

    return list(SPEC_FACTORIES)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status (2 for bad input)."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except UserError as exc:
        print(f"flexjoint {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a path the user gave that cannot be read or written
        if exc.filename is None:
            raise  # not about a path (a full disk ...): not the user's input
        name = exc.filename2 if exc.filename2 is not None else exc.filename
        print(f"flexjoint {args.command}: error: {name}: {exc.strerror or exc}",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"flexjoint {args.command}: interrupted", file=sys.stderr)
        return 130


def run() -> NoReturn:
    """The ``flexjoint`` command: :func:`main` on ``sys.argv``, ended by :func:`.process_exit.exit_now`."""
    run_then_exit(main)

