"""``flexjoint experiment``: synthetic measurements of the identification test, on the plant FMU.

The paper's test (section 3) holds 22 V on the motor for 10 s from rest and records the
speeds of both joints every 5 ms through two encoders, smoothed with order 4.  Here the
plant FMU plays the rig (through fmpy), and the encoder model of the ``EncoderSpeed`` FMU
(:mod:`flexjoint.fmu.encoder.core`) plays the encoders: the record's speeds are what two
``EncoderSpeed`` FMUs give on the same plant run.  Beyond the paper, the voltage may step
through several levels (``levels``), which is what makes the viscous friction ``C1`` separable
from the Coulomb friction ``f1``.

The result is the identification record (the CSV ``time, e_a, omega1, omega2``).
Row 0 is the start, at rest; ``e_a`` in row k is the voltage held over the sample period
that ends at row k (row 0: the voltage applied from the start), as the scenario runner
writes its inputs.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy.fmi1 import FMICallException

from flexjoint.atomic import write_atomically
from flexjoint.cosim.fmi_host import ExtractedFmu
from flexjoint.errors import MAX_STEPS, UserError
from flexjoint.fmu.encoder.core import (
    COUNTS_PER_REV,
    count_speeds,
    difference_speeds,
    encoder_counts,
    estimates,
    per_count,
)
from flexjoint.fmu.plant.parameters import DEFAULTS

__all__ = ["COLUMNS", "RigTest", "encoder_offsets", "measure", "run_plant_fmu", "run_rig_test",
           "voltage_profile", "write_record"]

COLUMNS = ("time", "e_a", "omega1", "omega2")
"""The identification record's columns, in the order written."""


@dataclass(frozen=True)
class RigTest:
    """The identification test of section 3 on a simulated rig: what to apply and how to measure.

    Attributes
    ----------
    levels : tuple of float
        Voltage levels, V, applied one after the other from rest (the paper: ``(22.0,)``).
    switch_times : tuple of float, optional
        When each level after the first starts, s; default: equal shares of ``duration``.
    duration : float
        Length of the record, s.
    step : float
        Sample period, s (also the FMU's communication step).
    quantize : bool
        Round the angles to whole encoder counts (False: an ideal encoder).
    smooth : int
        Order of the causal moving average on the speeds (1: none).
    noise : float
        Standard deviation of white noise added to each speed before smoothing, rad/s.
    seed : int
        Seed of the noise and of the encoders' zero offsets.
    counts_per_rev : int
        Encoder counts per revolution.
    parameters : dict
        Plant parameters (SI) of the simulated rig; the defaults for the others.
    """

    levels: tuple[float, ...] = (22.0,)
    switch_times: tuple[float, ...] | None = None
    duration: float = 10.0
    step: float = 0.005
    quantize: bool = True
    smooth: int = 4
    noise: float = 0.0
    seed: int = 0
    counts_per_rev: int = COUNTS_PER_REV
    parameters: Mapping[str, float] = field(default_factory=dict)

    def problems(self) -> list[str]:
        """Every inconsistency of the test, as ``attribute: what is wrong``."""
        found = []
        numbers = {"duration": self.duration, "step": self.step, "noise": self.noise}
        listed = [("levels", v) for v in self.levels]
        listed += [("switch_times", v) for v in self.switch_times or ()]
        found += [f"{key}: {value!r} is not finite" for key, value in
                  [*numbers.items(), *listed] if not math.isfinite(value)]
        if found:
            return found
        if self.step <= 0 or self.duration <= 0:
            found.append("step and duration must be > 0")
        elif round(self.duration / self.step) < 100:
            found.append(f"duration {self.duration} s at step {self.step} s gives fewer "
                         "than 100 samples")
        elif round(self.duration / self.step) > MAX_STEPS:
            found.append(f"duration {self.duration} s at step {self.step} s gives more "
                         f"than {MAX_STEPS} samples")
        if not self.levels:
            found.append("levels: give at least one voltage")
        if self.switch_times is not None:
            times = list(self.switch_times)
            if len(times) != len(self.levels) - 1:
                found.append(f"switch_times: {len(self.levels) - 1} times needed for "
                             f"{len(self.levels)} levels, {len(times)} given")
            elif times != sorted(times) or any(t <= 0 or t >= self.duration for t in times):
                found.append("switch_times: must increase, inside (0, duration)")
        if self.smooth < 1:
            found.append(f"smooth: {self.smooth} must be >= 1 (1: no smoothing)")
        if self.noise < 0:
            found.append(f"noise: {self.noise} must be >= 0")
        if self.counts_per_rev < 1:
            found.append(f"counts_per_rev: {self.counts_per_rev} must be >= 1")
        return found


def voltage_profile(spec: RigTest) -> np.ndarray:
    """The ``e_a`` column: row k holds the voltage applied over ``(t[k-1], t[k]]``.

    Parameters
    ----------
    spec : RigTest
        Levels, switch times, duration and step.

    Returns
    -------
    ndarray, shape (n + 1,)
        Row 0 is the voltage at the start; level j applies from ``switch_times[j-1]`` on.
    """
    samples = round(spec.duration / spec.step)
    times = spec.switch_times
    if times is None:
        times = tuple(spec.duration * j / len(spec.levels) for j in range(1, len(spec.levels)))
    start_of_step = np.arange(samples) * spec.step  # the step ending at row k starts here
    index = np.searchsorted(np.asarray(times) - 1e-9 * spec.step, start_of_step, side="right")
    held = np.asarray(spec.levels, dtype=float)[index]
    return np.concatenate([held[:1], held])


def run_plant_fmu(fmu_path: Path, e_a: np.ndarray, step: float,
                  parameters: Mapping[str, float] | None = None) -> dict[str, np.ndarray]:
    """Drive the plant FMU from rest with ``e_a`` (row convention of :func:`voltage_profile`).

    Parameters
    ----------
    fmu_path : Path
        A ``FlexibleJointPlant`` FMU (any FMI 2.0 CS FMU with its variable names).
    e_a : ndarray, shape (n + 1,)
        Voltage held over the step that ends at each row, V.
    step : float
        Communication step, s.
    parameters : mapping, optional
        Parameter start values set before initialization ends.

    Returns
    -------
    dict
        ``theta1, omega1, theta2, omega2`` at each row, SI.

    Raises
    ------
    UserError
        When the FMU refuses a step or logs an error (an impossible parameter).
    """
    names = ("theta1", "omega1", "theta2", "omega2")
    out = np.zeros((len(e_a), len(names)))
    with ExtractedFmu(fmu_path) as fmu:
        plant = fmu.instantiate("plant")
        try:
            plant.initialize(stop_time=step * (len(e_a) - 1),
                             start_values={**(parameters or {}), "e_a": float(e_a[0])})
            out[0] = plant.get(names)
            for k in range(1, len(e_a)):
                plant.set({"e_a": float(e_a[k])})
                plant.do_step(step)
                out[k] = plant.get(names)
        except FMICallException as exc:  # a refused step (an impossible parameter, ...)
            raise UserError(f"{fmu_path}: the plant FMU failed ({exc}; "
                            f"{'; '.join(plant.errors()) or 'no message'})") from None
        finally:
            plant.free()
        if plant.errors():
            raise UserError(f"{fmu_path}: {'; '.join(plant.errors())}")
    return {name: out[:, j] for j, name in enumerate(names)}


def measure(theta1: np.ndarray, theta2: np.ndarray, spec: RigTest,
            i_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Speeds of joints I and II as the encoders and the smoothing report them.

    Each encoder is the ``EncoderSpeed`` FMU's model (:mod:`flexjoint.fmu.encoder.core`):
    encoder I counts the motor shaft (``gear_ratio = i_m``), encoder II joint II, both with
    ``spec.counts_per_rev`` and a zero offset drawn from ``spec.seed``; noise, when asked
    for, is added to each count-difference speed before the moving mean.  Without noise, the
    result is what two ``EncoderSpeed`` FMUs with these parameters output on these angles.

    Parameters
    ----------
    theta1, theta2 : ndarray
        Joint angles at each sample, rad, from rest.
    spec : RigTest
        Quantization, noise, smoothing, seed and sample period.
    i_m : float
        Reduction ratio: encoder I turns ``i_m`` times per turn of joint I.

    Returns
    -------
    (ndarray, ndarray)
        ``omega1``, ``omega2`` in rad/s (joint I's speed on the joint side; row 0: 0).
    """
    rng = np.random.default_rng(spec.seed)
    offsets = rng.random(2)
    measured = []
    for angle, gear, offset in ((theta1, i_m, offsets[0]), (theta2, 1.0, offsets[1])):
        if spec.quantize:
            counts = encoder_counts(angle, spec.counts_per_rev, gear, offset)
            speeds = count_speeds(counts, per_count(spec.counts_per_rev, gear), spec.step)
        else:
            speeds = difference_speeds(angle, spec.step)
        if spec.noise > 0:
            speeds = speeds + rng.normal(0.0, spec.noise, len(speeds))
        measured.append(estimates(speeds, spec.smooth))
    return measured[0], measured[1]


def encoder_offsets(seed: int) -> tuple[float, float]:
    """The zero offsets, in counts, that :func:`measure` gives encoders I and II for ``seed``.

    Parameters
    ----------
    seed : int
        :attr:`RigTest.seed`.

    Returns
    -------
    (float, float)
        The ``offset`` parameters of the two ``EncoderSpeed`` FMUs that reproduce the record.
    """
    first, second = np.random.default_rng(seed).random(2).tolist()
    return first, second


def run_rig_test(fmu_path: Path, spec: RigTest) -> np.ndarray:
    """Run the test on the plant FMU and measure it.

    Parameters
    ----------
    fmu_path : Path
        The plant FMU.
    spec : RigTest
        The test and the measurement.

    Returns
    -------
    ndarray
        Structured array with the fields of :data:`COLUMNS`, one row per sample.

    Raises
    ------
    UserError
        When the spec or a parameter is impossible.
    """
    problems = spec.problems()
    if problems:
        raise UserError("; ".join(problems))
    e_a = voltage_profile(spec)
    states = run_plant_fmu(fmu_path, e_a, spec.step, spec.parameters)
    i_m = dict(spec.parameters).get("i_m", DEFAULTS["i_m"].value)
    omega1, omega2 = measure(states["theta1"], states["theta2"], spec, i_m)
    rows = np.zeros(len(e_a), dtype=[(name, float) for name in COLUMNS])
    rows["time"] = np.arange(len(e_a)) * spec.step
    rows["e_a"], rows["omega1"], rows["omega2"] = e_a, omega1, omega2
    return rows


def write_record(path: Path, rows: np.ndarray, columns: Sequence[str] = COLUMNS) -> Path:
    """Write a record as CSV (header line, then one row per sample), atomically.

    Parameters
    ----------
    path : Path
        The CSV file; its folder is created.
    rows : ndarray
        Structured array holding ``columns``.
    columns : sequence of str
        The columns to write, in order.

    Returns
    -------
    Path
        ``path``.
    """
    table = np.column_stack([rows[name] for name in columns])
    return write_atomically(path, lambda partial: np.savetxt(
        partial, table, fmt="%.15g", delimiter=",", header=",".join(columns), comments=""))
