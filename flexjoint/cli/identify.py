"""``flexjoint experiment`` and ``flexjoint identify``: the identification test and its fit.

``experiment`` runs the paper's test (section 3) on the plant FMU and measures it as the rig
does (:mod:`flexjoint.identification.rig_test`); ``identify`` estimates K, C1, C2, f1, f2
from one record or several (:mod:`flexjoint.identification.fit`), prints the report, writes
the parameter file that ``flexjoint build --params`` accepts, and with ``--plot`` the figures
like Figs. 4-5.  A fit that does not converge, or whose model does not reproduce the data,
prints its report and exits with status 1; it writes no parameter file (a poor fit's only
with ``--accept-poor-fit``), and never one that the build would refuse.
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
from flexjoint.fmu.encoder.core import COUNTS_PER_REV
from flexjoint.identification.model import SPEEDS, load_known_parameters
from flexjoint.progress import Progress

__all__ = [
    "EXPECTED_SIMULATIONS",
    "SimulationCounter",
    "add_parser",
    "parse_columns",
    "run_experiment",
    "run_identify",
]

PLANT = "FlexibleJointPlant"
EXPECTED_SIMULATIONS = 100
"""A typical identification's simulations, the length of its progress bar."""
_FAILED = 1
"""Exit status of a fit that did not converge, does not reproduce its data or gives values
the build refuses."""
_COLUMNS_HINT = "--columns time=T,e_a=U,omega1=W1,omega2=W2 reads other names"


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
                    "differences, a causal moving mean (the paper's smoothing of order 4): the "
                    "model of the EncoderSpeed FMU, whose output on the same plant run the "
                    "record's speeds are. Writes the CSV time, e_a, omega1, omega2.")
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
                     help="order of the causal moving mean on the speeds, the mean of the "
                          "last N (of fewer while fewer exist; default 4; 1: none)")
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
        "identify", help="estimate K, C1, C2, f1, f2 from test records",
        description="Estimate K, C1, C2, f1, f2 (the others known) from one record or "
                    "several, each a CSV of time, e_a, omega1, omega2 that starts at rest "
                    "(the layouts of flexjoint experiment, flexjoint run and fmpy simulate "
                    "are read as they stand): RLS (eqs. 13-14), then an output-error fit "
                    "simulating the plant core, bounded to physical values.  Prints the "
                    "estimates, standard errors, RMS errors against the noise with a verdict, "
                    "correlations and what the data do not determine; writes a parameter "
                    "file for flexjoint build --params when the model reproduces the data.  "
                    "Exit status 1: the fit did not converge or does not reproduce the data.")
    ide.add_argument("data", type=Path, nargs="+", metavar="DATA.csv",
                     help="the records (several: one parameter set fitted to all, each "
                          "simulated from its own start at rest; one sample period)")
    ide.add_argument("-o", "--output", type=Path, default=None, metavar="PARAMS.toml",
                     help="the parameter file to write (default: DATA_params.toml beside "
                          "the first record)")
    ide.add_argument("--speeds", choices=tuple(SPEEDS), default="difference",
                     help="what the speed columns are: difference, the angle change over the "
                          "sample period (an encoder rig, flexjoint experiment; the default), "
                          "or instantaneous, the speed at the sample instant (a tachometer, "
                          "flexjoint run, fmpy simulate); the model's speeds are measured the "
                          "same way")
    ide.add_argument("--smooth", type=int, default=4, metavar="N",
                     help="the moving average order the data went through, applied to the "
                          "model too (default 4; 1: none)")
    ide.add_argument("--columns", default=None, metavar="Q=NAME,...",
                     help="the columns to read for time, e_a, omega1, omega2 when their "
                          "names fit no known layout, e.g. time=t,e_a=u,omega1=w1,omega2=w2 "
                          "(default: time, e_a, omega1, omega2, or one instance's "
                          "INSTANCE.e_a, INSTANCE.omega1, INSTANCE.omega2)")
    ide.add_argument("--accept-poor-fit", action="store_true",
                     help="write the parameter file even when the model does not reproduce "
                          "the data (the exit status is still 1)")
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


def parse_columns(text: str | None) -> dict[str, str]:
    """``--columns time=t,e_a=u,...`` as a mapping of quantity to column name.

    Parameters
    ----------
    text : str or None
        The option's value.

    Returns
    -------
    dict
        Quantity to column, checked (empty for None).

    Raises
    ------
    UserError
        An item that is not ``QUANTITY=COLUMN``, an unknown quantity, or a column given twice.
    """
    from flexjoint.identification.records import check_columns

    if text is None:
        return {}
    mapping: dict[str, str] = {}
    for item in text.split(","):
        quantity, equals, name = item.partition("=")
        if not equals:
            raise UserError(f"--columns: {item.strip()!r} is not QUANTITY=COLUMN (e.g. "
                            "time=t,e_a=u,omega1=w1,omega2=w2)")
        if quantity.strip() in mapping:
            raise UserError(f"--columns: {quantity.strip()} given twice")
        mapping[quantity.strip()] = name
    try:
        return check_columns(mapping)
    except UserError as exc:
        raise UserError(f"--columns: {exc}") from None


def run_identify(args: argparse.Namespace) -> int:
    """``flexjoint identify``: fit, report, verdict, write the parameter file (and plots)."""
    from flexjoint.identification.fit import check_records, identify
    from flexjoint.identification.records import LayoutError, read_record
    from flexjoint.identification.report import (
        format_report,
        parameter_problems,
        plot_fit,
        write_parameter_file,
    )
    if args.smooth < 1:
        raise UserError(f"--smooth: {args.smooth} must be >= 1 (1: no smoothing)")
    if args.max_evaluations < 1:
        raise UserError(f"--max-evaluations: {args.max_evaluations} must be >= 1")
    columns = parse_columns(args.columns)
    known = load_known_parameters(args.params)
    try:
        records = check_records([read_record(path, columns) for path in args.data])
    except LayoutError as exc:
        raise UserError(f"{exc} ({_COLUMNS_HINT})") from None
    if args.plot is not None:
        check_output_folder(args.plot, args.overwrite)
    started = time.perf_counter()
    with Progress(EXPECTED_SIMULATIONS * len(records), "identify") as progress:
        counter = SimulationCounter(progress)
        ident = identify(records, known, args.smooth, args.max_evaluations, counter,
                         speeds=args.speeds)
        counter.finish()
    report = format_report(ident, time.perf_counter() - started)
    print(report)
    if not ident.fit.converged:
        print(f"flexjoint identify: the fit did not converge within {args.max_evaluations} "
              "evaluations per stage; no parameter file written", file=sys.stderr)
        return _FAILED
    if args.plot is not None:  # the figures show where a poor fit misses, too
        for path in plot_fit(args.plot, ident, args.overwrite):
            print(f"written: {path}")
    problems = parameter_problems(ident)
    if problems:
        print(f"flexjoint identify: flexjoint build would refuse the estimates "
              f"({'; '.join(problems)}); no parameter file written", file=sys.stderr)
        return _FAILED
    status = 0
    if not ident.verdict.reproduces:
        status = _FAILED
        written = ("written anyway (--accept-poor-fit)" if args.accept_poor_fit else
                   "no parameter file written (--accept-poor-fit writes it anyway)")
        print(f"flexjoint identify: the model does not reproduce the data (see the verdict "
              f"above): check --speeds (here {args.speeds}), --smooth (here {args.smooth}), "
              f"that each record starts at rest, and the known parameters (--params); "
              f"{written}", file=sys.stderr)
        if not args.accept_poor_fit:
            return status
    output = args.output or args.data[0].with_name(f"{args.data[0].stem}_params.toml")
    write_parameter_file(output, ident, report)
    print(f"written: {output}")
    return status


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
