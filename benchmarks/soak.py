"""Lifecycle soak: many instantiate-initialize-step-terminate-free cycles per FMU, one process.

Prints, per FMU: resident memory after a warm-up and after the cycles (growth in MB, and at
half-way, to show a trend), open file descriptors before and after, and what is left in the
temporary folder (the soak gives the process a private ``TMPDIR``, so anything left there
is ours).  Target: less than 5 MB growth over 1,000 cycles, nothing left behind.

Run: ``python benchmarks/soak.py [CYCLES]`` (default 1000; 100 steps of 5 ms per cycle).
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT)]

from flexjoint.build import SPEC_FACTORIES, build_fmu, specs
from flexjoint.cosim.fmi_host import ExtractedFmu
from flexjoint.process_exit import run_then_exit

WARMUP = 20
STEPS = 100
H = 0.005
DRIVE = {"FlexibleJointPlant": {"e_a": 22.0},
         "PID": {"omega_ref": 34.9, "omega2": 33.0, "omega1": 34.0},
         "FuzzyPID": {"omega_ref": 34.9, "omega2": 33.0, "omega1": 34.0},
         "FlexibleJointLoop": {"omega_ref": 34.9},
         "EncoderSpeed": {"theta": 3.0}}


@dataclass(frozen=True)
class SoakResult:
    """What one soak measured.

    Attributes
    ----------
    model : str
        The FMU's model name.
    cycles : int
        Measured cycles (after the warm-up).
    rss_growth_mb : float
        Resident memory after the cycles minus after the warm-up, in MB.
    rss_growth_half_mb : float
        The same at half of the cycles.
    fd_leak : int
        Open file descriptors after the soak minus before it.
    leftovers : list of str
        Entries left in the private temporary folder.
    seconds : float
        Wall time of the measured cycles.
    """

    model: str
    cycles: int
    rss_growth_mb: float
    rss_growth_half_mb: float
    fd_leak: int
    leftovers: list[str]
    seconds: float


def rss_mb() -> float:
    """Resident memory of this process in MB (Linux ``/proc``)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")


def open_fds() -> int:
    """The number of open file descriptors of this process."""
    return len(os.listdir("/proc/self/fd"))


def cycle(fmu: ExtractedFmu, model: str, k: int) -> None:
    """One host lifecycle: instantiate, initialize, 100 steps, terminate, free.

    Parameters
    ----------
    fmu : ExtractedFmu
        The FMU, extracted once.
    model : str
        Its model name (selects the inputs).
    k : int
        The cycle number (gives the instance name).
    """
    inst = fmu.instantiate(f"soak{k}")
    try:
        inst.initialize(start_values=DRIVE[model])
        for _ in range(STEPS):
            inst.do_step(H)
        values = inst.get(inst.fmu.variables)
        if not all(math.isfinite(v) for v in values):
            raise RuntimeError(f"{model}: non-finite value after cycle {k}")
    finally:
        inst.free()


def soak(fmu_path: Path, cycles: int) -> SoakResult:
    """Run ``cycles`` lifecycles of one FMU after a warm-up, with a private temp folder.

    Parameters
    ----------
    fmu_path : Path
        The ``.fmu`` file.
    cycles : int
        How many measured cycles.

    Returns
    -------
    SoakResult
        Memory growth, descriptor leak and leftovers.
    """
    model = fmu_path.stem
    fds_before = open_fds()
    saved_env, saved_dir = os.environ.get("TMPDIR"), tempfile.tempdir
    with tempfile.TemporaryDirectory(prefix="flexjoint_soak_") as private:
        os.environ["TMPDIR"], tempfile.tempdir = private, private
        try:
            with ExtractedFmu(fmu_path) as fmu:
                for k in range(WARMUP):
                    cycle(fmu, model, k)
                start_rss, half_rss = rss_mb(), 0.0
                started = time.perf_counter()
                for k in range(cycles):
                    cycle(fmu, model, WARMUP + k)
                    if k == cycles // 2:
                        half_rss = rss_mb()
                seconds = time.perf_counter() - started
                end_rss = rss_mb()
            leftovers = sorted(os.listdir(private))
        finally:
            tempfile.tempdir = saved_dir
            if saved_env is None:
                os.environ.pop("TMPDIR", None)
            else:
                os.environ["TMPDIR"] = saved_env
    return SoakResult(model, cycles, end_rss - start_rss, half_rss - start_rss,
                      open_fds() - fds_before, leftovers, seconds)


def main() -> None:
    """Build the FMUs into a temporary folder and soak each one."""
    cycles = int(sys.argv[1]) if len(sys.argv) > 1 else 1000
    with tempfile.TemporaryDirectory() as out:
        for spec in specs().values():
            build_fmu(spec, Path(out))
        for model in SPEC_FACTORIES:
            r = soak(Path(out) / f"{model}.fmu", cycles)
            print(f"{model:20s} {r.cycles} cycles in {r.seconds:6.1f} s: RSS growth "
                  f"{r.rss_growth_mb:+.2f} MB ({r.rss_growth_half_mb:+.2f} MB at half-way), "
                  f"fd leak {r.fd_leak:+d}, temp leftovers {r.leftovers or 'none'}",
                  flush=True)


if __name__ == "__main__":
    run_then_exit(main)
