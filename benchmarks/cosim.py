"""Cost of the co-simulation master on the paper's Fig. 8 run, against trivial FMUs.

Prints, measured in the same run (each the best of several repeats on one master, whose
instances are reset between repeats, as a tuner would use it):

* the 10 s ``fuzzy_pid`` run of ``scenarios/fig8_step.toml`` (2000 steps of 5 ms, the
  controller and the plant FMU, Gauss-Seidel), and its real-time factor (target >= 100);
* the same master stepping two trivial pass-through pythonfmu FMUs with the same inputs,
  outputs, connections and recorded columns, and the ratio (target <= 1.5).

Run: ``python benchmarks/cosim.py``.
"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "benchmarks")]

from passthrough import build_passthrough

from flexjoint.build import specs
from flexjoint.cosim.master import Experiment, Master
from flexjoint.process_exit import run_then_exit
from flexjoint.scenarios.runner import experiment_for, prepare

REPEATS = 15
ROLES = {instance: tuple(tuple(row[0] for row in specs()[model].variables if row[1] == kind)
                         for kind in ("input", "output"))
         for instance, model in (("controller", "FuzzyPID"), ("plant", "FlexibleJointPlant"))}
"""Instance -> (inputs, outputs) of the fig8 FMUs, from their variable tables."""


def best_times(master: Master, experiments: list[Experiment]) -> list[float]:
    """Fastest of REPEATS simulations of each experiment, the repeats interleaved.

    Interleaving makes both figures see the same moments of a shared machine, so their ratio
    does not follow its speed from one second to the next.
    """
    for experiment in experiments:
        master.simulate(experiment)  # warm-up: extraction, imports, caches
    best = [float("inf")] * len(experiments)
    for _ in range(REPEATS):
        for index, experiment in enumerate(experiments):
            start = time.perf_counter()
            master.simulate(experiment)
            best[index] = min(best[index], time.perf_counter() - start)
    return best


def fig8_fuzzy_experiment(fmu_dir: Path) -> tuple[Experiment, str]:
    """The ``fuzzy_pid`` run of ``scenarios/fig8_step.toml``, as the scenario runner builds it."""
    [(scenario, infos)] = prepare([ROOT / "scenarios" / "fig8_step.toml"], fmu_dir)
    run = next(r for r in scenario.runs if r.name == "fuzzy_pid")
    return experiment_for(scenario, run, infos[run.name]), "FuzzyPID + FlexibleJointPlant"


def with_pass_through(reference: Experiment, fmu_dir: Path, instances: list[str]
                      ) -> Experiment:
    """``reference`` with the named instances replaced by pass-through FMUs of their shape.

    The pass-through FMU of an instance has one input ``u<k>`` per input and one output
    ``y<k>`` per output of :data:`ROLES`; connections, inputs and the recorded columns are
    renamed accordingly, so the master does the same work per step.
    """
    files = dict(reference.instances)
    names: dict[str, str] = {}
    for instance in instances:
        inputs, outputs = ROLES[instance]
        files[instance] = build_passthrough(fmu_dir, len(inputs), len(outputs),
                                            f"{instance.title()}PassThrough")
        names |= {f"{instance}.{n}": f"{instance}.u{k}" for k, n in enumerate(inputs)}
        names |= {f"{instance}.{n}": f"{instance}.y{k}" for k, n in enumerate(outputs)}
    kept = [i for i in files if i not in instances]
    return dataclasses.replace(
        reference, instances=files,
        connections={names.get(t, t): names.get(s, s) for t, s in reference.connections.items()},
        parameters={k: v for k, v in reference.parameters.items() if k.split(".")[0] in kept},
        inputs={names.get(k, k): v for k, v in reference.inputs.items()},
        record=None if reference.record is None else [names.get(n, n) for n in reference.record])


def main() -> None:
    """Build the FMUs, time both co-simulations on one master, print the figures."""
    with tempfile.TemporaryDirectory() as tmp, Master() as master:
        fmu_dir = Path(tmp)
        fuzzy, what = fig8_fuzzy_experiment(fmu_dir)
        trivial = with_pass_through(fuzzy, fmu_dir, ["controller", "plant"])
        fuzzy_time, trivial_time = best_times(master, [fuzzy, trivial])
    simulated = fuzzy.stop_time - fuzzy.start_time
    print(f"fig8 fuzzy run: {what}, {fuzzy.step_count()} steps, {fuzzy.ordering}")
    print(f"fig8 fuzzy run            : {fuzzy_time * 1e3:8.1f} ms  "
          f"({fuzzy_time / fuzzy.step_count() * 1e6:6.1f} us/step)")
    print(f"two pass-through FMUs     : {trivial_time * 1e3:8.1f} ms  "
          f"({trivial_time / trivial.step_count() * 1e6:6.1f} us/step)")
    print(f"real-time factor          : {simulated / fuzzy_time:8.1f} x  (target >= 100)")
    print(f"ratio fuzzy / pass-through: {fuzzy_time / trivial_time:8.2f}    (target <= 1.5)")


if __name__ == "__main__":
    run_then_exit(main)
