"""The batch engine: its lanes against the scalar loop, and its speed against the FMU engine.

Prints, measured in the same run:

* the lane-by-lane error: the largest difference (rad/s) of the speeds of joints I and II
  between each lane of one batch and the scalar closed loop
  (:class:`flexjoint.fmu.loop.closed_loop.ClosedLoop`, itself the FMUs through the master),
  over the runs of Figs. 8, 9a and 9b, for both controllers, on lanes that stick, slip and
  saturate (target <= 1e-9);
* samples per second of a sweep of Fig. 8 (three runs per sample) and of Fig. 9a (two) over
  K and J2 within +-30 %, each engine on one worker (this process): the FMU engine on
  ``--fmu-samples`` samples (its time per sample does not depend on their number), the batch
  engine on ``--samples`` (default 1,000), in CPU seconds (``time.process_time``: a shared
  machine's load changes the wall time of each by a factor of several, not its CPU time);
  and the ratio of the two engines' CPU rates (target >= 50), in
  ``--rounds`` rounds (default 3) of one engine's sweep after the other's, each round's
  ratio and their median (the machine's load moves a sweep's rate by up to a half).  The
  batch engine runs ``--chunk`` samples per batch, by default what ``flexjoint sweep
  --workers 1`` runs (the samples, at most ``DEFAULT_CHUNK``);
* the wall time of a sweep of Fig. 9a over 10,000 plants on the batch engine with the
  default pool (one worker per core; target under 5 minutes on 2 cores);
* what bounds the ratio: the CPU time per step of a batch without friction (so without a
  stick-slip event) of 2 lanes (what a step costs whatever the lanes) and of
  ``DEFAULT_CHUNK`` lanes (each the best of five runs), per controller, against the FMU
  engine's CPU time per step of a run in the Fig. 9a sweep; and Fig. 9a's run on as many
  plants, its steps with stick-slip events per lane and its CPU time with and without
  friction; and the Fig. 9a sweep without friction (``f1 = f2 = 0``: no stick-slip event
  at all) on the batch engine, in each round, its ratio against the FMU engine's sweep with
  friction: what the batch engine would reach if its event steps cost nothing.

Run: ``python benchmarks/batch.py [--samples 1000] [--fmu-samples 40] [--study 10000]
[--rounds 3] [--chunk N]``.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT)]

import numpy as np
from flexjoint.fmu.controller.tuned import FUZZY_TUNED, PID_TUNED

from flexjoint.batch.loop import BatchLoop
from flexjoint.build import FMU_DIR
from flexjoint.cli.ranges import parse_vary
from flexjoint.cosim.noise import white_noise
from flexjoint.fmu.loop.closed_loop import ClosedLoop
from flexjoint.process_exit import run_then_exit
from flexjoint.scenarios.runner import prepare
from flexjoint.studies.batch_runs import DEFAULT_CHUNK, exact_start_values
from flexjoint.studies.executors import LocalPool, run_in_process
from flexjoint.studies.sweep import make_plan, nominal_value, sample_table
from flexjoint.studies.tuning import simulate_loop

REF = math.radians(2000.0)
H = 0.005
TUNED = {"FuzzyPID": FUZZY_TUNED, "PID": PID_TUNED}
LANES = {  # name -> (plant parameters, controller parameters over the shipped ones)
    "nominal": ({}, {}),
    "K -30 %, J2 +30 %": ({"K": 0.7 * 0.00183, "J2": 1.3 * 2e-5}, {}),
    "K +30 %, J2 -30 %": ({"K": 1.3 * 0.00183, "J2": 0.7 * 2e-5}, {}),
    "stick-slip (f2 x7, slow PI)": ({"f2": 0.01}, {"Kp0": 0.2, "Ki0": 150.0, "Kd0": 0.0,
                                                   "k_sync": 0.0, "tau_de": 0.0}),
    "joint II stops (f1 = 4 N.m)": ({"f1": 4.0}, {}),
    "saturated (u_max 6 V)": ({}, {"u_max": 6.0}),
    "no friction": ({"f1": 0.0, "f2": 0.0}, {}),
    "high gains": ({}, {"Kp0": 5.0, "Kd0": 0.2, "tau_de": 0.0}),
}
RUNS = {"fig8": (10.0, None, None), "fig9a": (5.0, 2.0, None), "fig9b": (5.0, None, 2.0)}
SCENARIOS = {"fig8": "fig8_step.toml", "fig9a": "fig9a_step_disturbance.toml"}


def lane_errors() -> dict[tuple[str, str], list[float]]:
    """(controller, run) -> each lane's largest speed difference from the scalar loop."""
    out = {}
    for controller, shipped in TUNED.items():
        params = [{**shipped, **c} for _, c in LANES.values()]
        plants = [p for p, _ in LANES.values()]
        for run, (stop, load_at, noise_at) in RUNS.items():
            steps = round(stop / H)
            tau = np.zeros(steps)
            disturbances = ()
            if load_at is not None:
                tau[round(load_at / H):] = -1e-3
                disturbances = ((load_at, -1e-3),)
            noise = None
            if noise_at is not None:
                noise = np.zeros((steps, len(plants)))
                k = round(noise_at / H)
                for lane in range(len(plants)):
                    noise[k:, lane] = white_noise(math.radians(1.0) ** 2 * 0.4, H, steps - k,
                                                  lane)
            batch = BatchLoop(controller, params, plants, H).run(
                steps, omega_ref=REF, tau_d2=tau, noise_omega2=noise,
                record=("omega1", "omega2"))
            errors = []
            for lane in range(len(plants)):
                rows = simulate_loop(ClosedLoop(controller, params[lane], plants[lane]), REF,
                                     stop, H, disturbances,
                                     None if noise is None else noise[:, lane])
                errors.append(max(float(np.max(np.abs(batch.signals[name][:, lane]
                                                      - rows[name])))
                                  for name in ("omega1", "omega2")))
            out[controller, run] = errors
    return out


def event_free_costs(lanes: int, steps: int = 1000) -> dict[str, tuple[float, float]]:
    """Controller -> CPU microseconds per step of a batch of 2 and of ``lanes`` lanes
    without friction (K spread over +-30 %), the shipped gains, the best of five runs."""
    costs = {}
    for controller, shipped in TUNED.items():
        per_step = []
        for count in (2, lanes):
            plants = [{"f1": 0.0, "f2": 0.0, "K": 0.00183 * (0.7 + 0.6 * k / count)}
                      for k in range(count)]
            loop = BatchLoop(controller, [shipped] * count, plants, H)
            best = math.inf
            for _ in range(5):
                start = time.process_time()
                loop.run(steps, omega_ref=REF, record=("omega2", "theta1", "theta2", "e_a"))
                best = min(best, time.process_time() - start)
            per_step.append(1e6 * best / steps)
        costs[controller] = (per_step[0], per_step[1])
    return costs


def event_share(lanes: int) -> dict[str, tuple[float, float, float]]:
    """Controller -> the lane-steps with stick-slip events per lane-run of Fig. 9a's run
    (5 s, the load step at 2 s) on ``lanes`` plants with K and J2 within +-30 %, its CPU
    seconds, and the CPU seconds of the same run without friction (no events)."""
    rng = np.random.default_rng(1)
    factors = rng.uniform(0.7, 1.3, (lanes, 2))
    plants = [{"K": 0.00183 * k, "J2": 2e-5 * j} for k, j in factors]
    steps = round(5.0 / H)
    tau = np.zeros(steps)
    tau[round(2.0 / H):] = -1e-3
    shares = {}
    for controller, shipped in TUNED.items():
        seconds = []
        for friction in (None, 0.0):
            lane_plants = plants if friction is None else [
                {**p, "f1": friction, "f2": friction} for p in plants]
            loop = BatchLoop(controller, [shipped] * lanes, lane_plants, H)
            start = time.process_time()
            loop.run(steps, omega_ref=REF, tau_d2=tau,
                     record=("omega2", "theta1", "theta2", "e_a"))
            seconds.append(time.process_time() - start)
            if friction is None:
                events = sum(loop.plants.event_steps) / lanes
        shares[controller] = (events, *seconds)
    return shares


def plan_for(name: str, samples: int, engine: str, chunk: int | None = None,
             frictionless: bool = False):
    """A sweep of a shipped scenario over K and J2 within +-30 %, on ``engine``, the batch
    engine's samples ``chunk`` per batch (default: as the sweep shares them out, at most
    ``DEFAULT_CHUNK``); ``frictionless``: every sample with ``f1 = f2 = 0``."""
    [(scenario, infos)] = prepare([ROOT / "scenarios" / SCENARIOS[name]], FMU_DIR)
    variations = [parse_vary("plant.K=0.7:1.3"), parse_vary("plant.J2=0.7:1.3")]
    nominals = [nominal_value(scenario, infos, v.name) for v in variations]
    values = sample_table(variations, nominals, samples, seed=1)
    names = [v.name for v in variations]
    if frictionless:
        names += ["plant.f1", "plant.f2"]
        values = np.hstack([values, np.zeros((samples, 2))])
    if engine == "batch":
        infos = exact_start_values(infos)
    return make_plan(scenario, infos, names, values, engine=engine,
                     chunk=chunk or min(DEFAULT_CHUNK, samples))


def rate(plan, workers: int) -> tuple[float, float]:
    """Samples per second and seconds of the whole sweep on a fresh pool."""
    start = time.perf_counter()
    LocalPool(workers).run(plan)
    seconds = time.perf_counter() - start
    return plan.count / seconds, seconds


def cpu_rate(plan) -> float:
    """Samples per CPU second of the sweep in this process."""
    cpu = time.process_time()
    run_in_process(plan)
    return plan.count / (time.process_time() - cpu)


def engine_ratios(args: argparse.Namespace, chunk: int
                  ) -> tuple[dict[str, float], list[float]]:
    """Print each scenario's samples per CPU second of both engines, ``args.rounds`` rounds
    of one FMU sweep and one batch sweep after the other (the machine's load moves either
    by up to a half between runs), the ratio of each round and their median; return the FMU
    engine's CPU microseconds per step of a run (its median rate) and, by round, the ratio
    of Fig. 9a's batch sweep without friction to the FMU engine's with it."""
    fmu_step, free_ratios = {}, []
    for name in SCENARIOS:
        fmu_plan = plan_for(name, args.fmu_samples, "fmu")
        plans = [plan_for(name, args.samples, "batch", chunk)]
        if name == "fig9a":
            plans.append(plan_for(name, args.samples, "batch", chunk, frictionless=True))
        fmu_rates, batch_rates, ratios = [], [], []
        for _ in range(args.rounds):
            fmu_rates.append(cpu_rate(fmu_plan))
            rates = [cpu_rate(plan) for plan in plans]
            batch_rates.append(rates[0])
            ratios.append(rates[0] / fmu_rates[-1])
            if len(rates) > 1:
                free_ratios.append(rates[1] / fmu_rates[-1])
        steps = len(fmu_plan.scenario.runs) * round(fmu_plan.scenario.stop_time / H)
        fmu_step[name] = 1e6 / (statistics.median(fmu_rates) * steps)
        print(f"{name}, one worker each, samples per CPU second by round: FMU engine "
              f"{_listed(fmu_rates, 2)} ({args.fmu_samples} samples), batch engine "
              f"{_listed(batch_rates)} ({args.samples}, {chunk} per batch): ratio "
              f"{_listed(ratios)}, median {statistics.median(ratios):.1f} (target >= 50)")
    return fmu_step, free_ratios


def _listed(values: list[float], digits: int = 1) -> str:
    return ", ".join(f"{v:.{digits}f}" for v in values)


def main() -> None:
    """Measure and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1000,
                        help="samples of the batch engine's sweeps (default 1000)")
    parser.add_argument("--fmu-samples", type=int, default=40,
                        help="samples of the FMU engine's sweeps (default 40)")
    parser.add_argument("--study", type=int, default=10000,
                        help="plants of the Fig. 9a study (default 10000; 0: skip it)")
    parser.add_argument("--rounds", type=int, default=3,
                        help="rounds of the two engines' sweeps, one after the other "
                             "(default 3)")
    parser.add_argument("--chunk", type=int, default=None,
                        help="batch engine: samples per batch (default: as flexjoint sweep "
                             f"shares them out, at most {DEFAULT_CHUNK})")
    args = parser.parse_args()
    chunk = args.chunk or min(DEFAULT_CHUNK, args.samples)
    errors = lane_errors()
    print("largest speed difference between each lane and the scalar loop (rad/s):")
    print(f"{'lane':30s} " + " ".join(f"{c[:5]}-{r:5s}" for c, r in errors))
    for lane, name in enumerate(LANES):
        print(f"{name:30s} " + " ".join(f"{values[lane]:11.1e}" for values in errors.values()))
    worst = max(max(values) for values in errors.values())
    print(f"worst {worst:.1e} rad/s (target <= 1e-9)\n")
    fmu_step, free_ratios = engine_ratios(args, chunk)
    lanes = DEFAULT_CHUNK
    costs = event_free_costs(lanes)
    print("\nwithout stick-slip events (no friction), CPU microseconds per step:")
    for controller, (few, many) in costs.items():
        print(f"  {controller:8s} 2 lanes {few:6.1f}, {lanes} lanes {many:6.1f} "
              f"({many / lanes:.3f} per lane-step)")
    per_lane = 0.5 * sum(many for _, many in costs.values()) / lanes
    for controller, (events, with_events, without) in event_share(lanes).items():
        print(f"  {controller:8s} Fig. 9a's run on {lanes} plants: {events:.1f} steps with "
              f"events per lane, {with_events:.2f} s CPU, {without:.2f} s without friction: "
              f"the events {100 * (1 - without / with_events):.0f} % of it")
    print(f"  the FMU engine on fig9a (two closed-loop runs per sample): "
          f"{fmu_step['fig9a']:.1f} us per step of a run; a lane-step of the event-free batch "
          f"(both controllers' mean) is {fmu_step['fig9a'] / per_lane:.0f} times cheaper")
    print(f"  bound: the Fig. 9a sweep without friction (no events) on the batch engine, "
          f"against the FMU engine's sweep with friction, by round: {_listed(free_ratios)}, "
          f"median {statistics.median(free_ratios):.1f} (the ratio if events cost nothing)")
    if args.study:
        plan = plan_for("fig9a", args.study, "batch", args.chunk)
        _, seconds = rate(plan, 0)
        print(f"\nfig9a over {args.study} plants, batch engine, one worker per core: "
              f"{seconds:.0f} s (target < 300 s)")


if __name__ == "__main__":
    run_then_exit(main)
