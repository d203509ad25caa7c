"""Events a co-simulation schedules on inputs: a step at a time, white noise from a time on.

The master turns each driven input into one value per communication step: the value held
over ``[t_k, t_k + h)``.  An event at time ``T`` acts from the first communication point
``t_k >= T`` on (a point within a millionth of a step of ``T`` counts as ``T``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from flexjoint.cosim.noise import white_noise

__all__ = ["NoiseEvent", "StepEvent", "first_step_at", "input_schedule"]


@dataclass(frozen=True)
class StepEvent:
    """From ``time`` on, the (unconnected) input ``variable`` holds ``value`` (SI).

    Attributes
    ----------
    variable : str
        ``instance.variable`` of an input.
    time : float
        When the step happens, s.
    value : float
        The input's value from then on, SI.
    """

    variable: str
    time: float
    value: float


@dataclass(frozen=True)
class NoiseEvent:
    """From ``start`` on, band-limited white noise is added to the input ``variable``.

    Attributes
    ----------
    variable : str
        ``instance.variable`` of an input (connected or not).
    start : float
        When the noise starts, s.
    psd : float
        PSD height in SI units squared per hertz; per-sample variance ``psd / h``.
    seed : int
        Seed of the noise generator.
    """

    variable: str
    start: float
    psd: float
    seed: int


def whole_steps(start_time: float, stop_time: float, step_size: float) -> int | None:
    """The number of steps of ``step_size`` from start to stop, None if not a whole number.

    Whole means within a billionth of a step, plus the rounding of long runs (``0.3 / 0.1``
    counts as 3, and so does a billion steps of a nanosecond).
    """
    span = stop_time - start_time
    count = round(span / step_size)
    tolerance = 1e-9 * step_size + 1e-12 * abs(span)
    return count if abs(count * step_size - span) <= tolerance else None


def first_step_at(time: float, start_time: float, step_size: float) -> int:
    """Index of the first communication point at or after ``time``.

    Parameters
    ----------
    time, start_time, step_size : float
        The event time, the run's start and its step, s.

    Returns
    -------
    int
        ``k`` with ``start_time + k * step_size >= time`` (to a millionth of a step), >= 0.
    """
    return max(0, math.ceil((time - start_time) / step_size - 1e-6))


def input_schedule(base: float, steps: Iterable[StepEvent], noises: Iterable[NoiseEvent],
                   start_time: float, step_size: float, count: int) -> np.ndarray:
    """The value of one input over each of ``count`` steps: held value plus noise.

    Parameters
    ----------
    base : float
        The value before any step (0 for a connected input: the schedule is then an offset).
    steps, noises : iterables of StepEvent and NoiseEvent
        The events on this input; steps are applied in time order.
    start_time, step_size : float
        The run's start and communication step, s.
    count : int
        Number of communication steps.

    Returns
    -------
    numpy.ndarray
        ``count`` values, entry ``k`` held over ``[t_k, t_k + h)``.
    """
    values = np.full(count, float(base))
    for event in sorted(steps, key=lambda e: e.time):
        values[first_step_at(event.time, start_time, step_size):] = event.value
    for event in noises:
        k = first_step_at(event.start, start_time, step_size)
        if k < count:
            values[k:] += white_noise(event.psd, step_size, count - k, event.seed)
    return values
