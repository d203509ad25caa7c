"""``flexjoint sweep SCENARIO --vary NAME=LOW:HIGH ... --samples N``: a Monte Carlo study.

Parses the arguments, calls :func:`flexjoint.studies.sweep_run.run_sweep` (on a local process
pool by default, in this process with ``--in-process``, or on a Dask cluster with
``--scheduler tcp://HOST:PORT``; on the FMUs, or with ``--engine batch`` on the batch engine)
and prints the table of metric distributions.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from flexjoint.cli.options import add_fmu_dir, add_overwrite
from flexjoint.cli.ranges import parse_spec, parse_vary
from flexjoint.cosim.names import ORDERINGS
from flexjoint.studies.sweep import ENGINES, METHODS
from flexjoint.studies.sweep_run import DEFAULT_SCATTER

__all__ = ["add_parser"]


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``sweep`` subcommand to the ``flexjoint`` parser."""
    parser = subparsers.add_parser(
        "sweep", help="Monte Carlo study of a scenario over parameter ranges",
        description="Run every run of a scenario for N sampled parameter sets and report the "
                    "distribution of each metric (median, 5th/95th percentile) and the "
                    "fraction of samples meeting each --spec. Writes DIR/summary.json, "
                    "DIR/samples.csv, DIR/boxplots.png and DIR/scatter.png.")
    parser.add_argument("scenario", type=Path, metavar="SCENARIO",
                        help="the scenario file (TOML) whose runs every sample runs")
    parser.add_argument("--vary", action="append", required=True, metavar="NAME=LOW:HIGH",
                        help="a parameter range: factors of the nominal value "
                             "(plant.K=0.7:1.3) or SI values (plant.K=abs:0.0013:0.0024), or a "
                             "list of values drawn in equal shares (enc2.smoothing=abs:1,2,4,8: "
                             "for a parameter that must hold a whole number); repeat for more "
                             "parameters")
    parser.add_argument("--samples", type=int, default=100, help="samples (default 100)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the sampler (default 1)")
    parser.add_argument("--method", choices=METHODS, default="lhs",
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
    parser.add_argument("--ordering", choices=ORDERINGS, default=None,
                        help="override the scenario's ordering")
    parser.add_argument("--engine", choices=ENGINES, default="fmu",
                        help="what runs the samples: the FMUs through the master (default), "
                             "or the batch engine (the model cores, many samples as the lanes "
                             "of one batch, the same metrics; it refuses a scenario it does "
                             "not model)")
    parser.add_argument("--chunk", type=int, default=None, metavar="N",
                        help="batch engine: samples per batch (default: the samples shared "
                             "out over the workers, at most 500)")
    add_fmu_dir(parser)
    add_overwrite(parser)
    parser.set_defaults(func=_cmd_sweep)
    return parser


def _cmd_sweep(args: argparse.Namespace) -> int:
    from flexjoint.progress import Progress
    from flexjoint.studies.sweep_outputs import format_summary
    from flexjoint.studies.sweep_run import run_sweep

    variations = [parse_vary(text) for text in args.vary]
    specs = [parse_spec(text) for text in args.spec]
    with Progress(args.samples, "sweep") as progress:
        result = run_sweep(
            args.scenario, variations, samples=args.samples, seed=args.seed,
            method=args.method, specs=specs, output_dir=args.output_dir,
            workers=args.workers, in_process=args.in_process, scheduler=args.scheduler,
            ordering=args.ordering, fmu_dir=args.fmu_dir, scatter_metric=args.scatter_metric,
            overwrite=args.overwrite, engine=args.engine, chunk=args.chunk,
            on_sample=lambda sample: progress.advance(f"sample {sample.index}"))
    print(format_summary(result.summary))
    print(f"written: {result.folder}/")
    return 0
