"""A long closed-loop run stays finite and holds the setpoint.

``benchmarks/long_run.py`` runs a simulated hour (720,000 steps) and prints the
cost per step of its first and last 10 % (speed is a benchmark's business, never a timed
test's: the machine is shared); this test runs five simulated minutes of the same loop FMU.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from long_run import long_run

SECONDS = 300.0


@pytest.mark.slow
def test_five_minutes_stay_finite_and_on_setpoint(
        fmu_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    r = long_run(fmu_dir / "FlexibleJointLoop.fmu", SECONDS)
    with capsys.disabled():
        print(f"\n{r.steps} steps: max deviation {r.max_deviation_pct:.4f} %, "
              f"{r.first_us:.1f} us/step first 10 %, {r.last_us:.1f} us/step last 10 %")
    assert r.steps == 60_000
    assert r.finite
    assert r.max_deviation_pct < 2.0  # inside the settling band for the whole run
