"""Time of one identification of a 10 s record (target: at most 20 s).

Builds the plant FMU into a temporary folder, records the paper's test on it with
``flexjoint experiment`` (22 V for 10 s at 5 ms, encoders, smoothing of order 4), and then
times ``flexjoint identify``'s library call (RLS, output-error fit, standard errors, the
sensitivity to the known parameters), with the progress display on stderr.  The same for the
three-level test.  Prints wall and CPU time and the number of model simulations.

Run: ``python benchmarks/identify.py``.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from flexjoint.build import build_fmu, specs
from flexjoint.cli.identify import EXPECTED_SIMULATIONS, SimulationCounter
from flexjoint.identification.fit import identify
from flexjoint.identification.records import record_from_arrays
from flexjoint.identification.rig_test import RigTest, run_rig_test
from flexjoint.process_exit import run_then_exit
from flexjoint.progress import Progress

TARGET = 20.0
TESTS = {"22 V (the paper's test)": (22.0,), "8, 15, 22 V (three levels)": (8.0, 15.0, 22.0)}


def time_identification(label: str, rows) -> tuple[float, float, int]:
    """Identify one record with a progress display; return wall s, CPU s, simulations."""
    record = record_from_arrays(label, rows["time"], rows["e_a"], rows["omega1"],
                                rows["omega2"])
    wall, cpu = time.perf_counter(), time.process_time()
    with Progress(EXPECTED_SIMULATIONS, f"identify {label}") as progress:
        counter = SimulationCounter(progress)
        result = identify(record, on_simulation=counter)
        counter.finish()
    return time.perf_counter() - wall, time.process_time() - cpu, result.fit.simulations


def main() -> None:
    """Build, record, identify, print the figures."""
    with tempfile.TemporaryDirectory() as tmp:
        fmu = build_fmu(specs()["FlexibleJointPlant"], Path(tmp))
        records = {label: run_rig_test(fmu, RigTest(levels=levels))
                   for label, levels in TESTS.items()}
    for label, rows in records.items():
        wall, cpu, sims = time_identification(label, rows)
        verdict = "ok" if wall <= TARGET else "OVER TARGET"
        print(f"identification of a 10 s record, {label:28}: {wall:6.2f} s wall, "
              f"{cpu:6.2f} s CPU, {sims} simulations  (target <= {TARGET:g} s: {verdict})")


if __name__ == "__main__":
    run_then_exit(main)
