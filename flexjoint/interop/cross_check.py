"""FMI cross-check files for every FMU: ``flexjoint build --cross-check DIR``.

The FMI Cross-Check rules (modelica/fmi-cross-check, ``FMI-CROSS-CHECK-RULES.md``, 9.1.4 and
9.1.5) ask an exporting tool for, per FMU, the folder
``fmus/2.0/cs/linux64/<tool>/<version>/<Model>/`` holding ``<Model>.fmu``, ``<Model>_in.csv``
(the inputs), ``<Model>_ref.csv`` (the reference result) and ``<Model>_ref.opt`` (start, stop,
step and tolerance), with CSVs whose first line holds the quoted variable names, ``"time"``
first, numbers unquoted, at most 1 MB.

Each model gets a fixed input program (:data:`CASES`): piecewise-constant inputs that change
only on communication points, written as the rules' example does, a repeated time row at each
change.  The reference is computed here with :mod:`flexjoint.cosim.fmi_host` holding every input
over each step; ``fmpy.simulate_fmu`` on ``_in.csv`` reproduces it (tests/test_cross_check.py).
"""

from __future__ import annotations

import math
import shutil
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np

from flexjoint.atomic import check_output_folder, write_folder_atomically
from flexjoint.cosim.fmi_host import ExtractedFmu

__all__ = ["CASES", "TOOL", "CrossCheckCase", "input_rows", "model_folder", "reference_result",
           "tool_version", "write_cross_check"]

TOOL = "flexjoint"
"""The exporting tool's name in the cross-check layout."""
PLATFORM = "linux64"
STEP = 0.005
REL_TOL = 1e-6
REF = 34.906585  # rad/s: 2000 deg/s, the paper's setpoint

Program = Mapping[str, Sequence[tuple[float, float]]]


@dataclass(frozen=True)
class CrossCheckCase:
    """The experiment of one FMU's cross-check.

    Attributes
    ----------
    stop_time : float
        End of the run (s), from 0 at :data:`STEP`.
    inputs : mapping
        Input name -> ``[(time, value), ...]``: the value from that time on (the first at 0).
    outputs : sequence of str
        The variables of ``_ref.csv`` (the rules recommend at most 10).
    """

    stop_time: float
    inputs: Program
    outputs: tuple[str, ...]

    def held(self, name: str, t: float) -> float:
        """The value of input ``name`` held over the step that starts at ``t``."""
        value = self.inputs[name][0][1]
        for when, new in self.inputs[name]:
            if when <= t + 1e-9 * STEP:
                value = new
        return value


_STATES = ("theta1", "omega1", "theta2", "omega2", "i_d")
_CONTROLLER_INPUTS: Program = {
    "omega_ref": [(0.0, REF)],
    "omega2": [(0.0, 0.0), (0.5, 20.0), (1.0, 34.0), (1.5, 40.0)],
    "omega1": [(0.0, 0.0), (0.5, 25.0), (1.0, 33.0), (1.5, 36.0)],
}
CASES: dict[str, CrossCheckCase] = {
    "FlexibleJointPlant": CrossCheckCase(
        3.0, {"e_a": [(0.0, 22.0), (1.0, 12.0), (2.0, -6.0)],
              "tau_d2": [(0.0, 0.0), (1.5, -1e-3)]}, _STATES),
    "PID": CrossCheckCase(2.0, _CONTROLLER_INPUTS, ("e_a", "Kp", "Ki", "Kd")),
    "FuzzyPID": CrossCheckCase(
        2.0, _CONTROLLER_INPUTS, ("e_a", "Kp", "Ki", "Kd", "dKp", "dKi", "dKd")),
    "FlexibleJointLoop": CrossCheckCase(
        3.0, {"omega_ref": [(0.0, REF)], "tau_d2": [(0.0, 0.0), (1.5, -1e-3)]},
        (*_STATES, "e_a", "Kp", "Ki", "Kd")),
    "EncoderSpeed": CrossCheckCase(
        1.0, {"theta": [(0.0, 0.0), (0.2, 0.01), (0.4, 0.5), (0.6, 2.0), (0.8, 1.7)]},
        ("omega",)),
}
"""The cross-check experiment of each model of ``flexjoint build``."""


def tool_version() -> str:
    """The installed flexjoint version, the ``<version>`` level of the layout."""
    try:
        return metadata.version("flexjoint")
    except metadata.PackageNotFoundError:
        return "0+unknown"


def model_folder(root: Path, model: str, version: str | None = None) -> Path:
    """``root/fmus/2.0/cs/linux64/flexjoint/<version>/<model>``."""
    return (Path(root) / "fmus" / "2.0" / "cs" / PLATFORM / TOOL / (version or tool_version())
            / model)


def reference_result(fmu_path: Path, case: CrossCheckCase) -> np.ndarray:
    """Run the FMU on the case's inputs; rows after initialization and after each step.

    Returns
    -------
    ndarray
        Structured: ``time`` then the case's outputs.
    """
    steps = round(case.stop_time / STEP)
    rows = []
    with ExtractedFmu(fmu_path) as fmu:
        inst = fmu.instantiate("reference")
        inst.initialize(stop_time=case.stop_time,
                        start_values={n: case.held(n, 0.0) for n in case.inputs})
        rows.append((0.0, *inst.get(case.outputs)))
        for k in range(steps):
            inst.set({n: case.held(n, k * STEP) for n in case.inputs})
            inst.do_step(STEP)
            rows.append(((k + 1) * STEP, *inst.get(case.outputs)))
        inst.free()
    return np.array(rows, dtype=[("time", float)] + [(n, float) for n in case.outputs])


def input_rows(case: CrossCheckCase) -> list[tuple[float, ...]]:
    """The ``_in.csv`` rows: a repeated time row at each change, the last row at stop."""
    names = list(case.inputs)
    changes = sorted({t for program in case.inputs.values() for t, _ in program if t > 0.0})
    rows = [(0.0, *(case.held(n, 0.0) for n in names))]
    for t in changes:
        rows.append((t, *rows[-1][1:]))
        rows.append((t, *(case.held(n, t) for n in names)))
    rows.append((case.stop_time, *rows[-1][1:]))
    return rows


def write_cross_check(root: Path, fmus: Mapping[str, Path], version: str | None = None,
                      overwrite: bool = False) -> list[Path]:
    """Write the cross-check folder of each FMU under ``root``; return the folders.

    Parameters
    ----------
    root : Path
        Where the ``fmus/`` tree goes.
    fmus : mapping
        Model name -> built ``.fmu`` (each name must be one of :data:`CASES`).
    version : str, optional
        The tool version level (default: the installed flexjoint version).
    overwrite : bool
        Write into model folders that hold files the tool did not write (beside them).

    Returns
    -------
    list of Path

    Raises
    ------
    UserError
        A model folder holds files the tool did not write (checked for all before any is
        written).

    Each folder is written as :func:`flexjoint.atomic.write_folder_atomically` writes one.
    """
    folders = {model: model_folder(root, model, version) for model in fmus}
    for folder in folders.values():
        check_output_folder(folder, overwrite)
    for model, path in fmus.items():
        write_folder_atomically(folders[model], lambda staging, m=model, p=Path(path):
                                _write_model(staging, m, p, CASES[m]), overwrite=overwrite)
    return list(folders.values())


def _write_model(folder: Path, model: str, fmu_path: Path, case: CrossCheckCase) -> None:
    shutil.copy2(fmu_path, folder / f"{model}.fmu")
    reference = reference_result(fmu_path, case)
    _write_csv(folder / f"{model}_ref.csv", reference.dtype.names, reference.tolist())
    _write_csv(folder / f"{model}_in.csv", ("time", *case.inputs), input_rows(case))
    (folder / f"{model}_ref.opt").write_text(_options(case))
    (folder / "README.md").write_text(_readme(model, case))


def _write_csv(path: Path, names: Iterable[str], rows: Iterable[Sequence[float]]) -> None:
    lines = [",".join(f'"{name}"' for name in names)]
    lines += [",".join(_number(v) for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n")


def _number(value: float) -> str:
    if not math.isfinite(value):
        raise ValueError(f"a cross-check CSV holds finite numbers only, got {value!r}")
    return repr(float(value))


def _options(case: CrossCheckCase) -> str:
    return (f"StartTime, 0.0\nStopTime, {case.stop_time!r}\nStepSize, {STEP!r}\n"
            f"RelTol, {REL_TOL!r}\nOutputIntervalLength, {STEP!r}\n")


def _readme(model: str, case: CrossCheckCase) -> str:
    held = "; ".join(f"`{name}`: " + ", ".join(f"{v!r} from {t!r} s" for t, v in program)
                     for name, program in case.inputs.items())
    return (f"# {model}\n\nExported by flexjoint {tool_version()} (pythonfmu 0.7.0), FMI 2.0 "
            f"co-simulation, fixed communication step {STEP} s from 0 to {case.stop_time} s.\n\n"
            f"Inputs, piecewise constant, each held over a whole step ({model}_in.csv): {held}."
            f"\n\nThe FMU needs Python 3 with numpy in the importing process (pythonfmu; "
            f"`pythonfmu deploy {model}.fmu` installs resources/requirements.txt). "
            f"documentation/index.html in the FMU describes its variables and equations.\n")
