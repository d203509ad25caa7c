"""``flexjoint tune SCENARIO... --controller FuzzyPID|PID``: tune a controller on scenarios.

Each scenario contributes its runs whose ``controller`` instance is the chosen model: the
setpoint step from rest, its ``tau_d2`` step events, its plant parameter overrides and its
measurement noise on ``controller.omega2`` (the very samples the master would add).  The cost and the search are those of
:mod:`flexjoint.studies.tuning`.  The result is a parameter file (``[FuzzyPID]`` or ``[PID]``) that
``flexjoint build --params`` and scenarios accept.  ``--robust`` tunes over a fixed set of
sampled plants (:func:`robust_plants`) for the worst case or a percentile of the cost.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from typing import Any

from flexjoint.atomic import write_text_atomically
from flexjoint.cosim.events import input_schedule
from flexjoint.errors import UserError
from flexjoint.fmu.plant.parameters import validate as validate_plant
from flexjoint.params import format_toml, load_parameter_file
from flexjoint.progress import Progress
from flexjoint.scenarios.schema import Run, Scenario, load_scenario
from flexjoint.studies.tuning import BOUNDS, NOISE_WEIGHT, NoiseTerms, TuningCase, case_cost, tune

__all__ = ["DEFAULT_VARY", "add_parser", "robust_plants", "tuning_cases"]

_SUPPORTED_EVENTS = ("plant.tau_d2",)
DEFAULT_VARY = ("plant.K=0.7:1.3", "plant.J2=0.7:1.3")
"""The ranges of ``--robust`` without ``--vary``: the paper's uncertain K and J2, +-30 %."""


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``tune`` subcommand to the ``flexjoint`` parser."""
    parser = subparsers.add_parser(
        "tune", help="tune a controller's parameters on scenarios",
        description="Search the controller's parameters by differential evolution on the "
                    "runs of the scenarios that use it; the cost is ITAE + settling + "
                    "0.5*overshoot%, + recovery + 0.05*max deviation% with a load step, "
                    "+ RMS deviation% with noise (see flexjoint.studies.tuning).")
    parser.add_argument("scenarios", nargs="+", type=Path, metavar="SCENARIO")
    parser.add_argument("--controller", required=True, choices=sorted(BOUNDS))
    parser.add_argument("--population", type=int, default=50,
                        help="members of the population (default 50, the same for both)")
    parser.add_argument("--generations", type=int, default=40, help="default 40")
    parser.add_argument("--seed", type=int, default=1, help="default 1")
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
    if args.population < 5 or args.generations < 1 or args.seed < 0 or not (
            math.isfinite(args.noise_weight) and args.noise_weight >= 0) or (
            args.rms_limit is not None and not (math.isfinite(args.rms_limit)
                                                and args.rms_limit > 0)):
        raise UserError("--population must be >= 5, --generations >= 1, --seed >= 0, "
                        "--noise-weight a finite number >= 0 and --rms-limit > 0")
    cases = [case for path in args.scenarios
             for case in tuning_cases(load_scenario(path), args.controller)]
    if not cases:
        raise UserError(f"no run of {', '.join(map(str, args.scenarios))} uses the "
                        f"controller {args.controller} (fmus.controller = \"{args.controller}\")")
    plants = robust_plants(args, cases) if args.robust else None
    noise = NoiseTerms(args.noise_weight, args.rms_limit)
    with Progress(args.generations, f"tune {args.controller}") as progress:
        result = tune(args.controller, cases, population=args.population,
                      maxiter=args.generations, seed=args.seed,
                      progress=lambda gen, cost: progress.advance(f"best cost {cost:.4f}"),
                      plants=plants, percentile=args.percentile,
                      workers=args.workers or os.cpu_count() or 1,
                      noise=noise, start_points=_start_points(args))
    output = args.output or Path(f"tuned_{args.controller}.toml")
    header = (f"flexjoint tune --controller {args.controller} --population {args.population} "
              f"--generations {args.generations} --seed {args.seed}\n"
              f"scenarios: {' '.join(str(p) for p in args.scenarios)}\n"
              f"cost {result.cost:.6f} over {len(cases)} case(s), "
              f"{result.evaluations} evaluations")
    if plants is not None:
        header += (f"\nrobust: --vary {' '.join(args.vary or DEFAULT_VARY)} --plants "
                   f"{args.plants} --percentile {args.percentile:g} (cost over the plants)")
    write_text_atomically(output, format_toml({args.controller: result.params}, header))
    if args.noise_weight != NOISE_WEIGHT or args.start_from or args.rms_limit:
        header += (f"\n--noise-weight {args.noise_weight:g} --rms-limit {args.rms_limit} "
                   f"--start-from {args.start_from}")
    for case_number, case in enumerate(cases, start=1):
        cost = case_cost(args.controller, result.params, case, noise)
        print(f"case {case_number}: cost {cost:.4f}")
    if plants is not None:
        print(f"robust cost (percentile {args.percentile:g} over {len(plants)} plants): "
              f"{result.cost:.4f}")
    print(f"{output}: {', '.join(f'{k} = {v:.6g}' for k, v in result.params.items())}")
    return 0


def _start_points(args: argparse.Namespace) -> list[dict[str, float]]:
    """The ``--start-from`` file's [PID] or [FuzzyPID] values that the search knows."""
    if args.start_from is None:
        return []
    data = load_parameter_file(args.start_from)
    tables = [data[m] for m in ("FuzzyPID", "PID") if m in data]
    if not tables:
        raise UserError(f"{args.start_from}: no [PID] or [FuzzyPID] table to start from")
    point = {}
    for name, value in tables[0].items():
        if name in BOUNDS[args.controller]:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value):
                raise UserError(f"{args.start_from}: {name}: {value!r} is not a finite number")
            point[name] = float(value)
    return [point]


def robust_plants(args: argparse.Namespace, cases: list[TuningCase]) -> list[dict[str, float]]:
    """The fixed plant set of ``--robust``: ``--plants`` Latin hypercube samples of the
    ``--vary`` ranges (factors of the cases' plant values, else of the plant's defaults)."""
    from flexjoint.fmu.plant.parameters import DEFAULTS
    from flexjoint.studies.sweep import parse_vary, sample_table

    if args.plants < 1 or not 0.0 <= args.percentile <= 100.0 or (
            args.workers is not None and args.workers < 1):
        raise UserError("--plants and --workers must be >= 1 and --percentile within 0..100")
    variations = [parse_vary(text) for text in args.vary or DEFAULT_VARY]
    nominals = []
    for v in variations:
        instance, _, name = v.name.partition(".")
        if instance != "plant" or name not in DEFAULTS:
            raise UserError(f"--vary {v.text()}: tuning varies plant parameters "
                            f"(plant.{', plant.'.join(DEFAULTS)})")
        values = {case.plant_params.get(name, DEFAULTS[name].value) for case in cases}
        if len(values) > 1 and v.relative:
            raise UserError(f"--vary {v.text()}: the tuning cases give plant.{name} "
                            "different values; give an absolute range (abs:LOW:HIGH)")
        nominals.append(values.pop())
    table = sample_table(variations, nominals, args.plants, args.seed)
    plants = [{v.name.partition(".")[2]: float(x) for v, x in zip(variations, row)}
              for row in table]
    for plant in plants:
        for problem in validate_plant(plant):
            raise UserError(f"--vary: a sampled plant is impossible: {problem}")
    return plants


def tuning_cases(scenario: Scenario, controller: str) -> list[TuningCase]:
    """The tuning cases of a scenario's runs that use ``controller``."""
    if scenario.setpoint is None:
        raise UserError(f"{scenario.source}: setpoint: tuning needs a [setpoint]")
    return [_case(scenario, run) for run in scenario.runs
            if run.fmus.get("controller") == controller]


def _case(scenario: Scenario, run: Run) -> TuningCase:
    source = scenario.source
    if scenario.start_time != 0.0:
        raise UserError(f"{source}: start_time: tuning starts from rest at 0")
    for event in run.steps:
        if event.variable not in _SUPPORTED_EVENTS:
            raise UserError(f"{source}: events: a step of {event.variable} cannot be tuned "
                            f"for (supported: {', '.join(_SUPPORTED_EVENTS)})")
    plant = _overrides(run, "plant")
    for problem in validate_plant(plant):
        raise UserError(f"{source}: parameters.plant.{problem}")
    controller = _overrides(run, "controller")
    for event in run.noises:
        if event.variable != "controller.omega2":
            raise UserError(f"{source}: events: noise on {event.variable} cannot be tuned for "
                            "(supported: controller.omega2)")
    steps = round((scenario.stop_time - scenario.start_time) / scenario.step_size)
    noise = input_schedule(0.0, (), run.noises, scenario.start_time, scenario.step_size,
                           steps) if run.noises else None  # the master's very samples
    return TuningCase(scenario.setpoint.value, scenario.stop_time, scenario.step_size,
                      tuple((e.time, e.value) for e in run.steps), plant, noise,
                      run.noise_start(), controller)


def _overrides(run: Run, instance: str) -> dict[str, float]:
    """The run's parameter values of one instance, by variable name."""
    return {name.split(".", 1)[1]: value for name, value in run.parameters.items()
            if name.startswith(f"{instance}.")}
