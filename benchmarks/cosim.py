"""Cost of the co-simulation master on the paper's Fig. 8 run, against trivial FMUs.

Prints, measured in the same run (each the best of several repeats on one master, whose
instances are reset between repeats, as a tuner would use it):

* the 10 s ``fuzzy_pid`` run of ``scenarios/fig8_step.toml`` (2000 steps of 5 ms, the
  controller and the plant FMU, Gauss-Seidel), and its real-time factor (target >= 100);
* the same master stepping two trivial pass-through pythonfmu FMUs with the same inputs,
  outputs, connections and recorded columns, and the ratio (target <= 1.5).

Until the ``FuzzyPID`` FMU exists, the controller is a pass-through stand-in (it says so).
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

from flexjoint.build import SPEC_FACTORIES, build_fmu, specs
from flexjoint.master import Experiment, Master
from flexjoint.runner import experiment_for, prepare

REPEATS = 5
ROLES = {
    "controller": (("omega_ref", "omega2", "omega1"),
                   ("e_a", "Kp", "Ki", "Kd", "dKp", "dKi", "dKd")),
    "plant": (("e_a", "tau_d2"), ("theta1", "omega1", "theta2", "omega2", "i_d")),
}
"""Instance -> (inputs, outputs) of the fig8 FMUs, mirrored by the pass-through FMUs."""
FIG8_WIRING = {"plant.e_a": "controller.e_a", "controller.omega2": "plant.omega2",
               "controller.omega1": "plant.omega1"}


def best_time(master: Master, experiment: Experiment) -> float:
    """Seconds of the fastest of REPEATS simulations (after one warm-up run)."""
    master.simulate(experiment)
    best = float("inf")
    for _ in range(REPEATS):
        start = time.perf_counter()
        master.simulate(experiment)
        best = min(best, time.perf_counter() - start)
    return best


def fig8_fuzzy_experiment(fmu_dir: Path) -> tuple[Experiment, str]:
    """The fig8 ``fuzzy_pid`` run; with no FuzzyPID FMU yet, a pass-through controller."""
    if "FuzzyPID" in SPEC_FACTORIES:
        [(scenario, infos)] = prepare([ROOT / "scenarios" / "fig8_step.toml"], fmu_dir)
        run = next(r for r in scenario.runs if r.name == "fuzzy_pid")
        return experiment_for(scenario, run, infos[run.name]), "FuzzyPID + FlexibleJointPlant"
    plant = build_fmu(specs()["FlexibleJointPlant"], fmu_dir)
    reference = Experiment({"controller": plant, "plant": plant}, FIG8_WIRING,
                           inputs={"controller.omega_ref": 34.906585, "plant.tau_d2": 0.0},
                           stop_time=10.0, step_size=0.005)
    return (with_pass_through(reference, fmu_dir, ["controller"]),
            "pass-through controller stand-in (no FuzzyPID FMU yet) + FlexibleJointPlant")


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
        fuzzy_time = best_time(master, fuzzy)
        trivial_time = best_time(master, trivial)
    simulated = fuzzy.stop_time - fuzzy.start_time
    print(f"fig8 fuzzy run: {what}, {fuzzy.step_count()} steps, {fuzzy.ordering}")
    print(f"fig8 fuzzy run            : {fuzzy_time * 1e3:8.1f} ms  "
          f"({fuzzy_time / fuzzy.step_count() * 1e6:6.1f} us/step)")
    print(f"two pass-through FMUs     : {trivial_time * 1e3:8.1f} ms  "
          f"({trivial_time / trivial.step_count() * 1e6:6.1f} us/step)")
    print(f"real-time factor          : {simulated / fuzzy_time:8.1f} x  (target >= 100)")
    print(f"ratio fuzzy / pass-through: {fuzzy_time / trivial_time:8.2f}    (target <= 1.5)")


if __name__ == "__main__":
    main()
