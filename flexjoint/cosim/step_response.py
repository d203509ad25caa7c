"""Open-loop voltage step of the plant FMU alone: the paper's 22 V test (section 3, Figs. 4-5)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from flexjoint.cosim.events import whole_steps
from flexjoint.cosim.fmi_host import ExtractedFmu
from flexjoint.errors import MAX_STEPS, UserError

__all__ = ["format_table", "plant_step_response"]

OUTPUTS = ("omega1", "omega2", "i_d")


def plant_step_response(fmu_path: Path, voltage: float = 22.0, stop_time: float = 10.0,
                        step_size: float = 0.005) -> np.ndarray:
    """Run the plant FMU with a constant ``e_a`` from rest.

    Parameters
    ----------
    fmu_path : Path
        The plant FMU ``FlexibleJointPlant.fmu``.
    voltage : float
        The armature voltage, V.
    stop_time, step_size : float
        Length of the run and the communication step, s.

    Returns
    -------
    numpy.ndarray
        Structured array: ``time``, then ``omega1``, ``omega2`` (rad/s) and ``i_d`` (A).

    Raises
    ------
    UserError
        A value that is not finite, a time that is not > 0, a run that is not a whole
        number of steps or longer than the step limit.
    """
    for name, value in (("voltage", voltage), ("stop time", stop_time),
                        ("step size", step_size)):
        if not math.isfinite(value):
            raise UserError(f"{name} {value!r} is not finite")
    if step_size <= 0 or stop_time <= 0:
        raise UserError("the step size and the stop time must be > 0")
    steps = whole_steps(0.0, stop_time, step_size)
    if steps is None:
        raise UserError(f"stop time {stop_time:g} s is not a whole number of steps of "
                        f"{step_size:g} s")
    if steps > MAX_STEPS:
        raise UserError(f"stop time {stop_time:g} s / step size {step_size:g} s is {steps} "
                        f"steps; at most {MAX_STEPS}")
    rows = np.zeros(steps + 1, dtype=[("time", float)] + [(n, float) for n in OUTPUTS])
    with ExtractedFmu(fmu_path) as fmu:
        plant = fmu.instantiate("plant")
        try:
            plant.initialize(stop_time=stop_time, start_values={"e_a": voltage})
            rows[0] = (0.0, *plant.get(OUTPUTS))
            for k in range(1, steps + 1):
                plant.do_step(step_size)
                rows[k] = (k * step_size, *plant.get(OUTPUTS))
        finally:
            plant.free()
    return rows


def format_table(rows: np.ndarray, every: float = 0.5) -> str:
    """Format the response every ``every`` seconds, speeds in rad/s and deg/s."""
    if not (math.isfinite(every) and every > 0):
        raise UserError(f"print interval {every!r} s must be finite and > 0")
    header = (f"{'t [s]':>7} {'omega1 [rad/s]':>15} {'omega2 [rad/s]':>15} "
              f"{'omega2 [deg/s]':>15} {'i_d [A]':>9}")
    lines = [header]
    step = rows["time"][1] - rows["time"][0] if len(rows) > 1 else 1.0
    stride = max(1, round(every / step))
    for row in rows[::stride]:
        lines.append(f"{row['time']:7.3f} {row['omega1']:15.4f} {row['omega2']:15.4f} "
                     f"{math.degrees(row['omega2']):15.2f} {row['i_d']:9.4f}")
    return "\n".join(lines)
