"""A non-Python host: a small C program (tests/c_host/fmu_host.c) runs the FMUs through dlopen."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import fmpy
import pytest

from flexjoint.cosim.fmi_host import ExtractedFmu

HOST_DIR = Path(__file__).with_name("c_host")
FMI_HEADERS = Path(fmpy.__file__).parent / "c-code"  # the standard's headers, as fmpy ships them
STOP, H = 1.0, 0.005
CASES = {  # model -> (input held constant, its value)
    "FlexibleJointPlant": ("e_a", 22.0),
    "FlexibleJointLoop": ("omega_ref", math.radians(2000.0)),
}
# What the recipe sets, and what the FMUs must not need from the user.
_CLEARED = ("LD_PRELOAD", "PYTHONHOME", "PYTHONPATH", "OPENBLAS_NUM_THREADS")


@pytest.fixture(scope="module")
def host(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The C host, compiled with gcc."""
    if shutil.which("gcc") is None:
        pytest.skip("gcc is not installed: the C host cannot be compiled")
    if not (FMI_HEADERS / "fmi2FunctionTypes.h").exists():
        pytest.skip(f"no FMI 2.0 headers in {FMI_HEADERS}")
    binary = tmp_path_factory.mktemp("c_host") / "fmu_host"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-D_POSIX_C_SOURCE=200809L",
                    f"-I{FMI_HEADERS}", "-o", str(binary), str(HOST_DIR / "fmu_host.c"), "-ldl"],
                   check=True, capture_output=True)
    return binary


def run_in_c_host(host: Path, fmu: ExtractedFmu, input_name: str, value: float
                  ) -> subprocess.CompletedProcess:
    """Run the FMU in the C host under docs/interop.md's recipe (tests/c_host/python_env.sh)."""
    md = fmu.model_description
    identifier = md.coSimulation.modelIdentifier
    library = Path(fmu.directory) / "binaries" / "linux64" / f"{identifier}.so"
    resources = (Path(fmu.directory) / "resources").as_uri()
    refs = [fmu.value_reference(n) for n in (input_name, "omega1", "omega2")]
    env = {k: v for k, v in os.environ.items() if k not in _CLEARED}
    command = ["sh", str(HOST_DIR / "python_env.sh"), sys.executable, str(host), str(library),
               resources, md.guid, str(refs[0]), repr(value), str(refs[1]), str(refs[2]),
               repr(STOP), repr(H)]
    return subprocess.run(command, env=env, capture_output=True, text=True, timeout=120,
                          check=False)


def run_in_fmpy(fmu: ExtractedFmu, input_name: str, value: float) -> list[float]:
    """The same run through fmpy in this process."""
    inst = fmu.instantiate("fmpy")
    inst.initialize(start_values={input_name: value})
    for _ in range(round(STOP / H)):
        inst.do_step(H)
    speeds = inst.get(["omega1", "omega2"])
    inst.free()
    return speeds


@pytest.mark.parametrize("model", list(CASES))
def test_c_host_prints_the_speeds_fmpy_computes_and_exits_cleanly(host, fmu_dir, model):
    input_name, value = CASES[model]
    with ExtractedFmu(fmu_dir / f"{model}.fmu") as fmu:
        done = run_in_c_host(host, fmu, input_name, value)
        ours = run_in_fmpy(fmu, input_name, value)
    assert done.returncode == 0, done.stderr
    assert "corrupted" not in done.stderr and "error" not in done.stderr.lower(), done.stderr
    theirs = [float(v) for v in done.stdout.split()]
    assert len(theirs) == 2
    assert max(abs(a - b) for a, b in zip(theirs, ours)) <= 1e-12
    assert abs(ours[1]) > 10.0  # joint II is moving after 1 s


def test_without_libpython_preloaded_the_host_cannot_load_the_fmu(host, fmu_dir):
    with ExtractedFmu(fmu_dir / "FlexibleJointPlant.fmu") as fmu:
        library = Path(fmu.directory) / "binaries" / "linux64" / "FlexibleJointPlant.so"
        env = {k: v for k, v in os.environ.items() if k not in _CLEARED}
        done = subprocess.run([str(host), str(library), "file:///nowhere", "guid", "0", "0", "1",
                               "2", "1", "0.005"], env=env, capture_output=True, text=True,
                              check=False)
    assert done.returncode == 1
    assert "dlopen failed" in done.stderr and "Py" in done.stderr
