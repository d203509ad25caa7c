"""``flexjoint experiment`` and ``flexjoint identify``: the identification test and its fit.

``experiment`` runs the paper's test (section 3) on the plant FMU and measures it as the rig
does (:mod:`flexjoint.identification.rig_test`); ``identify`` estimates K, C1, C2, f1, f2 from such
a record (:mod:`flexjoint.identification.fit`), prints the report, writes the parameter file that
``flexjoint build --params`` accepts, and with ``--plot`` the figures like Figs. 4-5.
A fit that does not converge prints its figures, writes nothing and exits with status 1.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from flexjoint.atomic import check_output_folder
from flexjoint.cli.options import add_fmu_dir, add_overwrite
from flexjoint.errors import UserError
from flexjoint.identification.encoders import COUNTS_PER_REV
from flexjoint.identification.model import load_known_parameters
from flexjoint.progress import Progress

__all__ = [
    "EXPECTED_SIMULATIONS",
    "SimulationCounter",
    "add_parser",
    "run_experiment",
    "run_identify",
]

PLANT = "FlexibleJointPlant"
EXPECTED_SIMULATIONS = 100
"""A typical identification's simulations, the length of its progress bar."""
_NOT_CONVERGED = 1


def add_parser(subparsers: Any) -> None:
    """Add the ``experiment`` and ``identify`` subcommands to the ``flexjoint`` parser.

    Parameters
    ----------
    subparsers : argparse subparsers action
        What ``ArgumentParser.add_subparsers`` returned.
    """
    _add_experiment(subparsers)
    _add_identify(subparsers)


def _add_experiment(subparsers: Any) -> None:
    exp = subparsers.add_parser(
        "experiment", help="synthetic measurements of the identification test (plant FMU)",
        description="Run the identification test on the plant FMU (from rest, a constant "
                    "voltage or a sequence of levels) and measure it as the rig does: "
                    "encoder I on the motor shaft, encoder II on joint II, speeds from count "
                    "differences, a causal moving average (the paper's smoothing of order 4). "
                    "Writes the CSV time, e_a, omega1, omega2.")
    exp.add_argument("-o", "--output", type=Path, default=Path("results/experiment.csv"),
                     help="the CSV to write (default: results/experiment.csv)")
    exp.add_argument("--voltage", type=float, default=22.0, help="constant voltage, V "
                     "(default 22, the paper's test)")
    exp.add_argument("--levels", type=float, nargs="+", metavar="V",
                     help="voltage levels held one after the other (overrides --voltage), "
                          "e.g. --levels 8 15 22")
    exp.add_argument("--switch-times", type=float, nargs="+", metavar="T",
                     help="when each level after the first starts, s (default: equal shares)")
    exp.add_argument("--duration", type=float, default=10.0, help="s (default 10)")
    exp.add_argument("--step", type=float, default=0.005, help="sample period, s (default 0.005)")
    exp.add_argument("--smooth", type=int, default=4, metavar="N",
                     help="order of the causal moving average on the speeds (default 4; "
                          "1: none)")
    exp.add_argument("--no-quantize", action="store_true",
                     help="ideal encoders: angles not rounded to whole counts")
    exp.add_argument("--noise", type=float, default=0.0, metavar="STD",
                     help="white noise added to each speed before smoothing, rad/s")
    exp.add_argument("--seed", type=int, default=0, help="seed of the noise and the encoder "
                     "offsets (default 0)")
    exp.add_argument("--counts-per-rev", type=int, default=COUNTS_PER_REV,
                     help=f"encoder counts per revolution (default {COUNTS_PER_REV}: 1000 lines "
                          "in quadrature)")
    exp.add_argument("--params", type=Path, metavar="FILE.toml",
                     help=f"plant parameters of the simulated rig ([{PLANT}] table)")
    add_fmu_dir(exp)
    exp.set_defaults(func=run_experiment)


def _add_identify(subparsers: Any) -> None:
    ide = subparsers.add_parser(
        "identify", help="estimate K, C1, C2, f1, f2 from a test record",
        description="Estimate K, C1, C2, f1, f2 (the others known) from a CSV time, e_a, "
                    "omega1, omega2 that starts at rest: RLS (eqs. 13-14), then an "
                    "output-error fit simulating the plant core.  Prints the estimates, "
                    "standard errors, RMS errors, correlations and what the data do not "
                    "determine; writes a parameter file for flexjoint build --params.")
    ide.add_argument("data", type=Path, metavar="DATA.csv", help="the record")
    ide.add_argument("-o", "--output", type=Path, default=None, metavar="PARAMS.toml",
                     help="the parameter file to write (default: DATA_params.toml beside "
                          "the data)")
    ide.add_argument("--smooth", type=int, default=4, metavar="N",
                     help="the moving average order the data went through, applied to the "
                          "model too (default 4; 1: none)")
    ide.add_argument("--plot", type=Path, default=None, metavar="DIR",
                     help="write fig4_joint1.png and fig5_joint2.png (like Figs. 4-5) here")
    add_overwrite(ide)
    ide.add_argument("--params", type=Path, default=None, metavar="FILE.toml",
                     help=f"known plant parameters ([{PLANT}]; the defaults for the others; "
                          "values of K, C1, C2, f1, f2 there are ignored)")
    ide.add_argument("--max-evaluations", type=int, default=40, metavar="N",
                     help="evaluations per stage of the fit before it counts as not "
                          "converged (default 40)")
    ide.set_defaults(func=run_identify)


def run_experiment(args: argparse.Namespace) -> int:
    """``flexjoint experiment``: run, measure, write the CSV; print a summary line."""
    from flexjoint.build import ensure_built
    from flexjoint.identification.rig_test import RigTest, run_rig_test, write_record

    levels = tuple(args.levels) if args.levels else (args.voltage,)
    spec = RigTest(levels=levels, switch_times=tuple(args.switch_times)
                          if args.switch_times else None, duration=args.duration,
                          step=args.step, quantize=not args.no_quantize, smooth=args.smooth,
                          noise=args.noise, seed=args.seed, counts_per_rev=args.counts_per_rev,
                          parameters=load_known_parameters(args.params))
    problems = spec.problems()
    if problems:
        raise UserError("; ".join(problems))
    fmu = ensure_built(args.fmu_dir, [PLANT])[PLANT]
    rows = run_rig_test(fmu, spec)
    write_record(args.output, rows)
    print(f"written: {args.output} ({len(rows)} samples, levels {list(levels)} V, "
          f"{'encoder counts' if spec.quantize else 'ideal encoders'}, smoothing {spec.smooth})")
    return 0


def run_identify(args: argparse.Namespace) -> int:
    """``flexjoint identify``: fit, report, write the parameter file (and plots)."""
    from flexjoint.identification.fit import identify
    from flexjoint.identification.records import read_record
    from flexjoint.identification.report import format_report, plot_fit, write_parameter_file
    if args.smooth < 1:
        raise UserError(f"--smooth: {args.smooth} must be >= 1 (1: no smoothing)")
    if args.max_evaluations < 1:
        raise UserError(f"--max-evaluations: {args.max_evaluations} must be >= 1")
    known = load_known_parameters(args.params)
    record = read_record(args.data)
    if args.plot is not None:
        check_output_folder(args.plot, args.overwrite)
    started = time.perf_counter()
    with Progress(EXPECTED_SIMULATIONS, "identify") as progress:
        counter = SimulationCounter(progress)
        ident = identify(record, known, args.smooth, args.max_evaluations, counter)
        counter.finish()
    report = format_report(ident, time.perf_counter() - started)
    print(report)
    if not ident.fit.converged:
        print(f"flexjoint identify: the fit did not converge within {args.max_evaluations} "
              "evaluations per stage; no parameter file written", file=sys.stderr)
        return _NOT_CONVERGED
    output = args.output or args.data.with_name(f"{args.data.stem}_params.toml")
    write_parameter_file(output, ident, report)
    print(f"written: {output}")
    if args.plot is not None:
        for path in plot_fit(args.plot, ident, args.overwrite):
            print(f"written: {path}")
    return 0


class SimulationCounter:
    """Counts the fit's simulations and advances a progress display (every 25 off a terminal).

    Parameters
    ----------
    progress : Progress
        The display; :meth:`finish` ends it at the true count.
    """

    def __init__(self, progress: Progress) -> None:
        """Start at zero simulations."""
        self.progress = progress
        self.count = 0

    def __call__(self) -> None:
        """One more simulation done."""
        self.count += 1
        if self.progress.interactive:
            self.progress.advance(f"simulation {self.count}")
        elif self.count % 25 == 0:
            self.progress.advance(f"{self.count} simulations", count=25)

    def finish(self) -> None:
        """End the display at the number of simulations the fit ran."""
        self.progress.finish(self.count, f"{self.count} simulations")
