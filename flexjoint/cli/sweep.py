"""``flexjoint sweep SCENARIO --vary NAME=LOW:HIGH ... --samples N``: a Monte Carlo study.

Every sample runs every run of the scenario (:mod:`flexjoint.studies.sweep`) on a local process pool
(default), in this process (``--workers 1``... no: ``--in-process``), or on a Dask cluster
(``--scheduler tcp://HOST:PORT``); the table of metric distributions is printed and the
output folder gets ``summary.json``, ``samples.csv`` and the plots
(:mod:`flexjoint.studies.sweep_outputs`).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from flexjoint.build import FMU_DIR
from flexjoint.errors import UserError

__all__ = ["add_parser", "sweep"]

DEFAULT_SCATTER = "settling_time_s"


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``sweep`` subcommand to the ``flexjoint`` parser."""
    parser = subparsers.add_parser(
        "sweep", help="Monte Carlo study of a scenario over parameter ranges",
        description="Run every run of a scenario for N sampled parameter sets and report the "
                    "distribution of each metric (median, 5th/95th percentile) and the "
                    "fraction of samples meeting each --spec. Writes DIR/summary.json, "
                    "DIR/samples.csv, DIR/boxplots.png and DIR/scatter.png.")
    parser.add_argument("scenario", type=Path, metavar="SCENARIO")
    parser.add_argument("--vary", action="append", required=True, metavar="NAME=LOW:HIGH",
                        help="a parameter range: factors of the nominal value "
                             "(plant.K=0.7:1.3) or SI values (plant.K=abs:0.05:0.09); "
                             "repeat for more parameters")
    parser.add_argument("--samples", type=int, default=100, help="samples (default 100)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the sampler (default 1)")
    parser.add_argument("--method", choices=("lhs", "mc"), default="lhs",
                        help="Latin hypercube (default) or plain Monte Carlo")
    parser.add_argument("--spec", action="append", default=[], metavar="METRIC<=BOUND",
                        help="a requirement whose fraction of samples met is reported, "
                             "e.g. settling_time_s<=0.5; repeatable")
    parser.add_argument("--scatter-metric", default=None, metavar="METRIC",
                        help="the metric of scatter.png (default: the first spec's, "
                             f"else {DEFAULT_SCATTER})")
    parser.add_argument("-o", "--output-dir", type=Path, default=None, metavar="DIR",
                        help="output folder (default results/sweep_<scenario name>)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None,
                       help="local worker processes (default: the number of cores)")
    where.add_argument("--in-process", action="store_true",
                       help="run every sample in this process (no pool)")
    where.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                       help="run on this Dask distributed scheduler instead")
    parser.add_argument("--ordering", choices=("gauss-seidel", "jacobi"), default=None,
                        help="override the scenario's ordering")
    parser.add_argument("--fmu-dir", type=Path, default=FMU_DIR,
                        help="where the FMUs are (built when missing or outdated)")
    parser.set_defaults(func=_cmd_sweep)
    return parser


def _cmd_sweep(args: argparse.Namespace) -> int:
    from flexjoint.studies.sweep_outputs import format_summary

    summary, folder = sweep(args)
    print(format_summary(summary))
    print(f"written: {folder}/")
    return 0


def sweep(args: argparse.Namespace) -> tuple[dict[str, Any], Path]:
    """Check the arguments, run the sweep, write its folder; return the summary and folder.

    Raises
    ------
    UserError
        A bad argument, scenario or range (before anything runs).
    """
    from flexjoint.scenarios.metrics import METRIC_NAMES
    from flexjoint.scenarios.runner import prepare
    from flexjoint.studies.sweep import (
        make_plan,
        nominal_value,
        parse_spec,
        parse_vary,
        sample_table,
        summarize,
    )
    from flexjoint.studies.sweep_outputs import write_sweep

    if args.samples < 1 or args.seed < 0 or (args.workers is not None and args.workers < 1):
        raise UserError("--samples and --workers must be >= 1 and --seed >= 0")
    variations = [parse_vary(text) for text in args.vary]
    names = [v.name for v in variations]
    if len(set(names)) < len(names):
        raise UserError(f"--vary names a parameter twice: {', '.join(names)}")
    specs = [parse_spec(text) for text in args.spec]
    if args.scatter_metric is not None and args.scatter_metric not in METRIC_NAMES:
        raise UserError(f"--scatter-metric {args.scatter_metric}: unknown metric (one of "
                        f"{', '.join(METRIC_NAMES)})")
    [(scenario, infos)] = prepare([args.scenario], args.fmu_dir)
    if scenario.metrics_output is None or scenario.setpoint is None:
        raise UserError(f"{scenario.source}: metrics: a sweep needs [setpoint] and "
                        "[metrics] output to measure the runs")
    nominals = [nominal_value(scenario, infos, name) for name in names]
    values = sample_table(variations, nominals, args.samples, args.seed, args.method)
    plan = make_plan(scenario, infos, names, values, args.ordering)
    results = _execute(plan, args)
    summary = summarize(plan, results, specs, variations, nominals, args.seed, args.method)
    folder = args.output_dir or Path("results") / f"sweep_{scenario.name}"
    scatter = args.scatter_metric or (specs[0].metric if specs else DEFAULT_SCATTER)
    write_sweep(folder, plan, results, summary, scatter)
    return summary, folder


def _execute(plan: Any, args: argparse.Namespace) -> list:
    from flexjoint.progress import Progress
    from flexjoint.studies.executors import LocalPool, run_in_process, run_on_dask

    with Progress(plan.count, "sweep") as progress:
        def done(result: Any) -> None:
            progress.advance(f"sample {result.index}")

        if args.in_process:
            return run_in_process(plan, done)
        if args.scheduler:
            return run_on_dask(plan, args.scheduler, done)
        return LocalPool(args.workers).run(plan, done)
