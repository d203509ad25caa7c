"""Long closed-loop run: the FlexibleJointLoop FMU for a simulated hour through fmpy.

Prints: the steps run, whether every output stayed finite, the largest deviation of joint
II's speed from the setpoint after the first second (in % of the setpoint), and the wall
time per step over the first and the last 10 % of the steps (median over 100-step chunks; their
ratio: target 1, a cost that grows with the run's length would show here).

Run: ``python benchmarks/long_run.py [SECONDS]`` (default 3600 s: 720,000 steps of 5 ms).
"""

from __future__ import annotations

import math
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT)]

from flexjoint.build import build_fmu, specs
from flexjoint.cosim.fmi_host import ExtractedFmu
from flexjoint.process_exit import run_then_exit

H = 0.005
SETPOINT = 34.906585  # rad/s, the paper's 2000 deg/s
SETTLE_S = 1.0
CHUNK = 100  # steps timed together; the per-step cost is the median over chunks
OUTPUTS = ("theta1", "omega1", "theta2", "omega2", "i_d", "e_a", "Kp", "Ki", "Kd")


@dataclass(frozen=True)
class LongRun:
    """What a long run measured.

    Attributes
    ----------
    steps : int
        Communication steps run.
    finite : bool
        Every output finite at every step.
    max_deviation_pct : float
        Largest ``|omega2 - setpoint|`` after ``SETTLE_S``, in % of the setpoint.
    first_us, last_us : float
        Wall time per step (doStep and getReal through fmpy) over the first and the
        last 10 % of the steps, in microseconds: the median over chunks of ``CHUNK``
        steps, so that a pause of the machine does not count.
    """

    steps: int
    finite: bool
    max_deviation_pct: float
    first_us: float
    last_us: float


def long_run(fmu_path: Path, seconds: float) -> LongRun:
    """Run the loop FMU at the paper's setpoint for ``seconds`` of simulated time.

    Parameters
    ----------
    fmu_path : Path
        ``FlexibleJointLoop.fmu``.
    seconds : float
        Simulated duration.

    Returns
    -------
    LongRun
        The figures.
    """
    steps = round(seconds / H)
    tenth = max(CHUNK, steps // 10)
    with ExtractedFmu(fmu_path) as fmu:
        inst = fmu.instantiate("long")
        try:
            inst.initialize(start_values={"omega_ref": SETPOINT})
            refs = inst.refs(OUTPUTS)
            w2 = OUTPUTS.index("omega2")
            slave = inst.slave
            finite, worst = True, 0.0
            first: list[float] = []
            last: list[float] = []
            t = 0.0
            chunk_start = time.perf_counter()
            for k in range(steps):
                slave.doStep(t, H)
                t = (k + 1) * H
                values = slave.getReal(refs)
                finite = finite and all(math.isfinite(v) for v in values)
                if t > SETTLE_S:
                    worst = max(worst, abs(values[w2] - SETPOINT))
                if (k + 1) % CHUNK == 0:
                    now = time.perf_counter()
                    if k < tenth:
                        first.append(now - chunk_start)
                    elif k >= steps - tenth:
                        last.append(now - chunk_start)
                    chunk_start = now
        finally:
            inst.free()
    return LongRun(steps, finite, 100.0 * worst / SETPOINT,
                   1e6 * statistics.median(first) / CHUNK, 1e6 * statistics.median(last) / CHUNK)


def main() -> None:
    """Build the loop FMU into a temporary folder and run it."""
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 3600.0
    with tempfile.TemporaryDirectory() as out:
        build_fmu(specs()["FlexibleJointLoop"], Path(out))
        started = time.perf_counter()
        r = long_run(Path(out) / "FlexibleJointLoop.fmu", seconds)
        wall = time.perf_counter() - started
    print(f"{r.steps} steps ({seconds:g} s simulated) in {wall:.1f} s: finite {r.finite}, "
          f"max |omega2 - setpoint| after {SETTLE_S:g} s = {r.max_deviation_pct:.4f} %, "
          f"cost per step first 10 % {r.first_us:.1f} us, last 10 % {r.last_us:.1f} us "
          f"(ratio {r.last_us / r.first_us:.3f})")


if __name__ == "__main__":
    run_then_exit(main)
