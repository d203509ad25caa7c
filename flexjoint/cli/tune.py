"""``flexjoint tune SCENARIO... --controller FuzzyPID|PID``: tune a controller on scenarios.

Parses the arguments, calls :func:`flexjoint.studies.tuning_cases.tune_controller`, writes the
parameter file with the command that made it in its header, and prints the costs.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from flexjoint.cli.ranges import parse_vary
from flexjoint.studies.tuning import BOUNDS, NOISE_WEIGHT
from flexjoint.studies.tuning_cases import DEFAULT_VARIATIONS, TunedController

__all__ = ["add_parser"]


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``tune`` subcommand to the ``flexjoint`` parser."""
    parser = subparsers.add_parser(
        "tune", help="tune a controller's parameters on scenarios",
        description="Search the controller's parameters by differential evolution on the "
                    "runs of the scenarios that use it; the cost is ITAE + settling + "
                    "0.5*overshoot%, + recovery + 0.05*max deviation% with a load step, "
                    "+ RMS deviation% with noise, + 100 per percent or second above "
                    "--rms-limit or a held requirement (see flexjoint.studies.tuning).")
    parser.add_argument("scenarios", nargs="+", type=Path, metavar="SCENARIO",
                        help="scenario files (TOML); their runs that use the controller are "
                             "the tuning cases")
    parser.add_argument("--controller", required=True, choices=sorted(BOUNDS),
                        help="the controller model to tune")
    parser.add_argument("--population", type=int, default=50,
                        help="members of the population, >= 5 (default 50, the same for "
                             "both)")
    parser.add_argument("--generations", type=int, default=40,
                        help="generations of differential evolution (default 40)")
    parser.add_argument("--seed", type=int, default=1,
                        help="seed of the search and of the sampled plants (default 1)")
    parser.add_argument("--noise-weight", type=float, default=NOISE_WEIGHT,
                        help=f"weight of the RMS deviation %% under noise (default "
                             f"{NOISE_WEIGHT:g})")
    parser.add_argument("--rms-limit", type=float, default=None, metavar="PCT",
                        help="a requirement on the RMS deviation %% under noise: every "
                             "percent above it costs 100 (e.g. the PID's, with --start-from)")
    parser.add_argument("--start-from", type=Path, default=None, metavar="FILE.toml",
                        help="a parameter file ([PID] or [FuzzyPID]) put into the initial "
                             "population; a PID's values start the fuzzy PID from the "
                             "equivalent fuzzy PID (scales 0), so it ends no worse on the cost")
    parser.add_argument("--hold-requirements", action="store_true",
                        help="hold each run to its scenario's [[requirements]] on metrics "
                             "(max of overshoot, settling, recovery, deviation, RMS) at its "
                             "own plant: each percent or second above costs 100 (robust: "
                             "the nominal plant joins the sampled ones)")
    robust = parser.add_argument_group(
        "robust tuning", "optimise the worst case (or a percentile) of the cost over a fixed "
        "set of plants sampled within ranges (Latin hypercube, the same --seed)")
    robust.add_argument("--robust", action="store_true", help="tune over sampled plants")
    robust.add_argument("--vary", action="append", default=None, metavar="plant.NAME=LOW:HIGH",
                        help="a plant parameter range, factors (plant.K=0.7:1.3) or SI "
                             "(plant.K=abs:LOW:HIGH); default plant.K=0.7:1.3 and "
                             "plant.J2=0.7:1.3")
    robust.add_argument("--plants", type=int, default=8, help="sampled plants (default 8)")
    robust.add_argument("--percentile", type=float, default=100.0,
                        help="percentile of the cost over the plants (default 100: worst)")
    robust.add_argument("--workers", type=int, default=None,
                        help="processes evaluating candidates (default: the number of cores)")
    parser.add_argument("-o", "--output", type=Path, default=None, metavar="FILE.toml",
                        help="parameter file to write (default tuned_<controller>.toml)")
    parser.set_defaults(func=_cmd_tune)
    return parser


def _cmd_tune(args: argparse.Namespace) -> int:
    from flexjoint.progress import Progress
    from flexjoint.studies.tuning_cases import tune_controller, write_tuned

    variations = [parse_vary(text) for text in args.vary] if args.vary else None
    with Progress(args.generations, f"tune {args.controller}") as progress:
        tuned = tune_controller(
            args.scenarios, args.controller, population=args.population,
            generations=args.generations, seed=args.seed, noise_weight=args.noise_weight,
            rms_limit=args.rms_limit, start_from=args.start_from, robust=args.robust,
            variations=variations, plants=args.plants, percentile=args.percentile,
            workers=args.workers, hold_requirements=args.hold_requirements,
            on_generation=lambda gen, cost: progress.advance(f"best cost {cost:.4f}"))
    output = args.output or Path(f"tuned_{args.controller}.toml")
    write_tuned(output, tuned, _provenance(args, tuned))
    missed = 0
    for case, cost, metrics in zip(tuned.cases, tuned.case_costs(), tuned.case_metrics()):
        print(f"{case.name}: cost {cost:.4f} at its own plant; {_shown(metrics)}"
              f"{_held(case.limits, metrics)}")
        missed += sum(not _met(metrics.get(metric), limit) for metric, limit in case.limits)
    if tuned.plants is not None:
        count = len(tuned.plants)
        plants = (f"the nominal plant and {count} sampled ones" if any(
            case.limits for case in tuned.cases) else f"{count} sampled plants")
        print(f"robust cost (percentile {args.percentile:g} over {plants}): "
              f"{tuned.result.cost:.4f}")
    params = ", ".join(f"{k} = {v:.6g}" for k, v in tuned.result.params.items())
    print(f"written: {output}: {params}")
    if missed:
        print(f"warning: {missed} held requirement(s) NOT met; a larger budget (--population, "
              "--generations) or looser requirements may meet them")
    return 0


_SHOWN = (("overshoot_pct", "overshoot", "%"), ("settling_time_s", "settling", "s"),
          ("recovery_time_s", "recovery", "s"), ("rms_deviation_pct", "RMS under noise", "%"),
          ("twist_peak_mrad", "twist peak", "mrad"), ("twist_rms_mrad", "twist RMS", "mrad"),
          ("effort_rms_v", "effort", "V"))


def _shown(metrics: dict) -> str:
    """A case's metrics as the report prints them."""
    cells = []
    for name, label, unit in _SHOWN:
        if name in metrics:
            value = metrics[name]
            cells.append(f"{label} never" if value is None else f"{label} {value:.4g} {unit}")
    return ", ".join(cells)


def _held(limits: tuple[tuple[str, float], ...], metrics: dict) -> str:
    """The limits a case is held to, each with whether the tuned response meets it."""
    cells = []
    for metric, limit in limits:
        met = _met(metrics.get(metric), limit)
        cells.append(f"{metric} <= {limit:g} {'met' if met else 'NOT met'}")
    return f"; held to {', '.join(cells)}" if cells else ""


def _met(value: float | None, limit: float) -> bool:
    """Whether a metric meets a held limit (a time that never comes does not)."""
    return value is not None and value <= limit


def _provenance(args: argparse.Namespace, tuned: TunedController) -> str:
    """The parameter file's header: the command that made it, and the cost it reached."""
    lines = [(f"flexjoint tune --controller {args.controller} --population {args.population} "
             f"--generations {args.generations} --seed {args.seed}"),
             f"scenarios: {' '.join(str(p) for p in args.scenarios)}",
             (f"cost {tuned.result.cost:.6f} over {len(tuned.cases)} case(s), "
             f"{tuned.result.evaluations} evaluations")]
    if tuned.plants is not None:
        vary = " ".join(args.vary or [v.text() for v in DEFAULT_VARIATIONS])
        lines.append(f"robust: --vary {vary} --plants {args.plants} --percentile "
                     f"{args.percentile:g} (cost over the plants)")
    if args.noise_weight != NOISE_WEIGHT or args.start_from or args.rms_limit:
        lines.append(f"--noise-weight {args.noise_weight:g} --rms-limit {args.rms_limit} "
                     f"--start-from {args.start_from}")
    if args.hold_requirements:
        lines.append("--hold-requirements")
    return "\n".join(lines)
