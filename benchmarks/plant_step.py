"""Cost of one co-simulation step of the plant FMU through fmpy, against a trivial FMU.

Prints, measured in the same run:
* the plant FMU's step through fmpy (setReal e_a, doStep, getReal of the five states);
* the same calls on a trivial pass-through pythonfmu FMU (1 input, 5 outputs), and the ratio
  (target: at most 2x);
* the plant core's own step with an unchanged step size (target: at most 10 us).

Run: ``python benchmarks/plant_step.py``.  Each figure is the best of several repeats.
"""

from __future__ import annotations

import sys
import tempfile
import timeit
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "benchmarks")]

from flexjoint.fmu.plant.core import PlantIntegrator, build_model
from passthrough import build_passthrough, fmu_step_cost

from flexjoint.build import build_fmu, specs
from flexjoint.process_exit import run_then_exit

STEPS = 2000
REPEATS = 5
H = 0.005


def core_step_cost() -> float:
    """Seconds per core step at an unchanged step size, friction on, joints sliding."""
    plant = PlantIntegrator(build_model())
    for _ in range(400):
        plant.step(22.0, 0.0, H)
    return min(timeit.repeat(lambda: plant.step(22.0, 0.0, H), number=STEPS,
                             repeat=REPEATS)) / STEPS


def main() -> None:
    """Build both FMUs, measure, print the figures and the ratio."""
    with tempfile.TemporaryDirectory() as tmp:
        plant = build_fmu(specs()["FlexibleJointPlant"], Path(tmp))
        trivial = build_passthrough(Path(tmp), inputs=1, outputs=5)
        states = ["theta1", "omega1", "theta2", "omega2", "i_d"]
        plant_cost = fmu_step_cost(plant, {"e_a": 22.0}, states, H, STEPS, REPEATS)
        trivial_cost = fmu_step_cost(trivial, {"u0": 22.0}, [f"y{k}" for k in range(5)], H,
                                     STEPS, REPEATS)
    core_cost = core_step_cost()
    print(f"plant FMU step through fmpy   : {plant_cost * 1e6:8.2f} us")
    print(f"trivial FMU step through fmpy : {trivial_cost * 1e6:8.2f} us")
    print(f"ratio plant / trivial         : {plant_cost / trivial_cost:8.2f}  (target <= 2)")
    print(f"plant core step (same h)      : {core_cost * 1e6:8.2f} us  (target <= 10)")


if __name__ == "__main__":
    run_then_exit(main)
