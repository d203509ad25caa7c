"""Benchmarks of the controller cores: the fuzzy engine of Table 1 against simpful.

Run as ``python benchmarks/fuzzy.py``. It times ``flexjoint.fmu.controller.fuzzy.infer`` and
simpful's Sugeno inference of the same rule base (eq. 22) on the same random inputs in one run,
prints the cost per inference of both, their ratio and the largest difference of their
results, and exits with status 1 if the results differ by more than 1e-12.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import random
import sys
import tempfile
import timeit
from collections.abc import Callable, Sequence
from pathlib import Path

import simpful as sf

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
# imported once the checkout is on the path
fuzzy = importlib.import_module("flexjoint.fmu.controller.fuzzy")
run_then_exit = importlib.import_module("flexjoint.process_exit").run_then_exit

N_INPUTS = 1000
SEED = 20240517
TOLERANCE = 1e-12
TARGET_US = 10.0
TARGET_RATIO = 500.0
OUTPUTS = ("yKp", "yKi", "yKd")

Inputs = Sequence[tuple[float, float]]


def random_inputs(n: int = N_INPUTS, seed: int = SEED) -> list[tuple[float, float]]:
    """``n`` pairs (deviation, rate) uniform on [-3.5, 3.5]^2 (a part beyond +-3 is clipped)."""
    rng = random.Random(seed)
    return [(rng.uniform(-3.5, 3.5), rng.uniform(-3.5, 3.5)) for _ in range(n)]


def build_simpful_system() -> sf.FuzzySystem:
    """simpful's Sugeno system of Table 1: the same sets, min for AND, crisp set centres."""

    def variable() -> sf.LinguisticVariable:
        sets = [sf.FuzzySet(function=sf.Gaussian_MF(-3.0, fuzzy.SIGMA), term="NB")]
        for term, centre in zip(fuzzy.SET_NAMES[1:6], fuzzy.CENTRES[1:6], strict=True):
            mf = sf.Triangular_MF(centre - 1.0, centre, centre + 1.0)
            sets.append(sf.FuzzySet(function=mf, term=term))
        sets.append(sf.FuzzySet(function=sf.Gaussian_MF(3.0, fuzzy.SIGMA), term="PB"))
        return sf.LinguisticVariable(sets, universe_of_discourse=[-3.0, 3.0])

    to_set = dict(zip(fuzzy.TABLE_LABELS, fuzzy.SET_NAMES, strict=True))
    with contextlib.redirect_stdout(io.StringIO()):  # simpful prints its model type
        system = sf.FuzzySystem(show_banner=False, verbose=False)
        system.add_linguistic_variable("dev", variable())
        system.add_linguistic_variable("rate", variable())
        for term, centre in zip(fuzzy.SET_NAMES, fuzzy.CENTRES, strict=True):
            system.set_crisp_output_value(term, centre)
        system.add_rules(
            [
                f"IF (dev IS {fuzzy.SET_NAMES[i]}) AND (rate IS {fuzzy.SET_NAMES[j]}) "
                f"THEN ({out} IS {to_set[label]})"
                for i, row in enumerate(fuzzy.RULE_LABELS)
                for j, cell in enumerate(row)
                for out, label in zip(OUTPUTS, cell, strict=True)
            ],
            verbose=False,
        )
    return system


def simpful_infer(system: sf.FuzzySystem, x: float, y: float) -> tuple[float, float, float]:
    """simpful's (y_Kp, y_Ki, y_Kd) at (x, y), the inputs clipped as the engine clips them."""
    system.set_variable("dev", min(max(x, -3.0), 3.0), verbose=False)
    system.set_variable("rate", min(max(y, -3.0), 3.0), verbose=False)
    result = system.Sugeno_inference(list(OUTPUTS))
    return (float(result["yKp"]), float(result["yKi"]), float(result["yKd"]))


def best_time_per_call(
    infer: Callable[[float, float], object], inputs: Inputs, repeat: int, number: int = 1
) -> float:
    """Best over ``repeat`` timeit runs of the time of one call (s), averaged over ``inputs``."""

    def run() -> None:
        for x, y in inputs:
            infer(x, y)

    return min(timeit.repeat(run, repeat=repeat, number=number)) / (number * len(inputs))


def max_abs_difference(
    a: Callable[[float, float], Sequence[float]],
    b: Callable[[float, float], Sequence[float]],
    inputs: Inputs,
) -> float:
    """Largest absolute difference of any output of ``a`` and ``b`` over ``inputs``."""
    return max(max(abs(p - q) for p, q in zip(a(x, y), b(x, y), strict=True)) for x, y in inputs)


def benchmark_engine(inputs: Inputs) -> dict[str, float]:
    """Cost per inference of the engine and of simpful on ``inputs``, ratio, max difference."""
    system = build_simpful_system()

    def reference(x: float, y: float) -> tuple[float, float, float]:
        return simpful_infer(system, x, y)

    engine_s = best_time_per_call(fuzzy.infer, inputs, repeat=7, number=20)
    simpful_s = best_time_per_call(reference, inputs, repeat=3)
    return {
        "engine_us": engine_s * 1e6,
        "simpful_us": simpful_s * 1e6,
        "ratio": simpful_s / engine_s,
        "max_abs_diff": max_abs_difference(fuzzy.infer, reference, inputs),
    }


def print_engine_report(report: dict[str, float], n: int) -> bool:
    """Print the engine benchmark; return whether the results agree to the tolerance."""
    same = report["max_abs_diff"] <= TOLERANCE
    fast = "met" if report["engine_us"] <= TARGET_US else "MISSED"
    faster = "met" if report["ratio"] >= TARGET_RATIO else "MISSED"
    print(f"fuzzy engine vs simpful, {n} random inputs on [-3.5, 3.5]^2 (best of repeats)")
    print(
        f"  engine : {report['engine_us']:10.2f} us per inference "
        f"(target <= {TARGET_US:g} us: {fast})"
    )
    print(f"  simpful: {report['simpful_us']:10.2f} us per inference")
    print(f"  ratio  : {report['ratio']:10.0f} x (target >= {TARGET_RATIO:g} x: {faster})")
    print(
        f"  max abs diff: {report['max_abs_diff']:.3e} "
        f"({'identical to' if same else 'DIFFERS beyond'} {TOLERANCE:g})"
    )
    return same


def main() -> int:
    """Run the benchmarks; exit status 1 if the engine and simpful disagree."""
    inputs = random_inputs()
    engine_ok = print_engine_report(benchmark_engine(inputs), len(inputs))

    print_fmu_report(*benchmark_fmu_step())
    return 0 if engine_ok else 1


def benchmark_fmu_step() -> tuple[float, float]:
    """Seconds per step through fmpy of the FuzzyPID FMU and of a pass-through FMU (3 in, 1 out)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from passthrough import build_passthrough, fmu_step_cost

    from flexjoint.build import build_fmu, specs

    measured = {"omega_ref": 34.906585, "omega2": 30.0, "omega1": 31.0}
    with tempfile.TemporaryDirectory() as tmp:
        fuzzy_fmu = build_fmu(specs()["FuzzyPID"], Path(tmp))
        trivial = build_passthrough(Path(tmp), inputs=3, outputs=1)
        fuzzy_cost = fmu_step_cost(fuzzy_fmu, measured, ["e_a"])
        trivial_cost = fmu_step_cost(trivial, dict(zip(("u0", "u1", "u2"), measured.values())),
                                     ["y0"])
    return fuzzy_cost, trivial_cost


def print_fmu_report(fuzzy_cost: float, trivial_cost: float) -> None:
    """Print the FMU step costs and their ratio (target <= 2)."""
    ratio = fuzzy_cost / trivial_cost
    print("FuzzyPID FMU step through fmpy (setReal 3 inputs, doStep, getReal e_a)")
    print(f"  FuzzyPID   : {fuzzy_cost * 1e6:10.2f} us per step")
    print(f"  pass-through: {trivial_cost * 1e6:9.2f} us per step")
    print(f"  ratio      : {ratio:10.2f} (target <= 2: {'met' if ratio <= 2 else 'MISSED'})")


if __name__ == "__main__":
    run_then_exit(main)
