"""An incremental encoder read as a speed sensor: whole counts, their differences, a moving mean.

The rig of the paper (section 3) measures both joints with 1000-line encoders read in
quadrature (4000 counts per revolution), sampled every 5 ms.  Encoder I sits on the motor
shaft, before the 19:1 reducer, so it turns 19 times per turn of joint I; encoder II sits on
joint II.  A speed is the count difference over one sample period, smoothed by a moving
average of order 4 (the paper's smoothing "of order 4").

The model.  For one encoder sampled at ``t_0, t_1, ...`` every ``h`` seconds, the joint at
the angle ``theta_k`` at ``t_k``::

    c_k     = floor(theta_k * gear_ratio * counts_per_rev / (2 pi) + offset)
    q       = 2 pi / (counts_per_rev * gear_ratio)          (rad of the joint per count)
    s_k     = (c_k - c_(k-1)) * q / h                       (k >= 1)
    omega_0 = 0,   omega_k = (s_(k-m+1) + ... + s_k) / m,   m = min(k, smoothing)

``c_k`` is the count (``offset``, in ``[0, 1)``, is where the shaft's zero lies between two
counts), ``s_k`` the joint's mean speed over the period that ends at ``t_k`` as the counts
show it, and ``omega_k`` the estimate: the mean of the last ``smoothing`` speeds, of fewer
while fewer exist, 0 before any.  ``omega_k`` uses the counts up to ``t_k`` and nothing
later: a controller sampling at ``t_k`` sees it without a further step of delay.

Floating point.  Every function here evaluates these formulas in one order, so they agree
bit for bit: the count as ``floor(((theta * gear_ratio) * counts_per_rev) / TWO_PI +
offset)``, ``q`` as ``TWO_PI / (counts_per_rev * gear_ratio)``, the speed as ``((c_k -
c_(k-1)) * q) / h``, the mean as a sum that starts from ``0.0`` and adds the oldest speed
first, divided by ``m``.  Another implementation that keeps this order (a vectorised one adds
the lagged speeds as whole arrays, the largest lag first) gives the same numbers; one that
does not agrees to a few units in the last place.

=========================  ==============================================================
:func:`speed_estimate`     the estimate at the last of a sequence of angles: pure Python,
                           the reference for other implementations
:func:`speed_estimates`    the estimate at every sample of a record (numpy)
:class:`Encoder`           the same, one sample at a time, as the FMU steps it
:func:`encoder_counts`,    the steps of the chain; the identification takes
:func:`count_speeds`,      :func:`difference_speeds` (angles not rounded to counts) and
:func:`difference_speeds`, :func:`estimates`
:func:`moving_mean`,
:func:`estimates`
:func:`validate`           what the parameters must be
=========================  ==============================================================

Standard library and numpy only: this runs inside the FMU.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from itertools import islice

import numpy as np

__all__ = ["COUNTS_PER_REV", "MAX_COUNT", "MAX_SMOOTHING", "TWO_PI", "Encoder",
           "count_speeds", "difference_speeds", "encoder_counts", "estimates", "moving_mean",
           "per_count", "speed_estimate", "speed_estimates", "validate"]

TWO_PI = 2.0 * math.pi
COUNTS_PER_REV = 4000
"""1000 lines read in quadrature (both edges of both channels)."""
MAX_SMOOTHING = 1000
"""The longest moving average (5 s of samples at 5 ms); a longer one is refused."""
MAX_COUNT = 2.0 ** 53
"""Beyond this many counts from the zero a float64 no longer holds every whole number."""


def validate(values: Mapping[str, float]) -> list[str]:
    """Every problem of a set of encoder parameters (empty when they are possible).

    Parameters
    ----------
    values : mapping
        ``counts_per_rev``, ``gear_ratio``, ``smoothing`` and ``offset`` (the missing ones
        are not checked).

    Returns
    -------
    list of str
        One line per problem, each starting with the parameter's name.
    """
    problems = []
    cpr = values.get("counts_per_rev", COUNTS_PER_REV)
    gear = values.get("gear_ratio", 1.0)
    if not (math.isfinite(cpr) and cpr >= 1 and cpr == math.floor(cpr)):
        problems.append(f"counts_per_rev = {cpr!r} must be a whole number >= 1 (counts per "
                        "revolution of the encoder shaft)")
    if not 0.0 < gear < math.inf:
        problems.append(f"gear_ratio = {gear!r} must be finite and > 0 (encoder shaft turns "
                        "per joint turn)")
    if not problems and not math.isfinite(cpr * gear):
        problems.append(f"counts_per_rev = {cpr!r}: times gear_ratio = {gear!r} it overflows "
                        "float64")
    smoothing = values.get("smoothing", 1.0)
    if not (math.isfinite(smoothing) and 1 <= smoothing <= MAX_SMOOTHING
            and smoothing == math.floor(smoothing)):
        problems.append(f"smoothing = {smoothing!r} must be a whole number from 1 to "
                        f"{MAX_SMOOTHING} (the number of speeds averaged)")
    offset = values.get("offset", 0.0)
    if not 0.0 <= offset < 1.0:
        problems.append(f"offset = {offset!r} must be in [0, 1) (where the zero lies between "
                        "two counts, in counts)")
    return problems


def per_count(counts_per_rev: float, gear_ratio: float) -> float:
    """``q``: the joint angle of one count, rad."""
    return TWO_PI / (counts_per_rev * gear_ratio)


def encoder_counts(angles: np.ndarray, counts_per_rev: float = COUNTS_PER_REV,
                   gear_ratio: float = 1.0, offset: float = 0.0) -> np.ndarray:
    """The counts ``c_k`` the encoder reports for the joint angles.

    Parameters
    ----------
    angles : ndarray
        Joint angle at each sample, rad.
    counts_per_rev : float
        Counts per revolution of the encoder shaft.
    gear_ratio : float
        Encoder shaft turns per joint turn.
    offset : float
        Where the shaft's zero lies between two counts, in counts, ``[0, 1)``.

    Returns
    -------
    ndarray of float
        Whole counts.
    """
    return np.floor(np.asarray(angles, dtype=float) * gear_ratio * counts_per_rev / TWO_PI
                    + offset)


def count_speeds(counts: np.ndarray, quantum: float, step: float) -> np.ndarray:
    """``s_k``, k >= 1: each count difference as a speed over the sample period.

    Parameters
    ----------
    counts : ndarray
        Counts at each sample; axis 0 is time.
    quantum : float
        The joint angle of one count, rad (:func:`per_count`).
    step : float
        Sample period, s.

    Returns
    -------
    ndarray
        One row fewer than ``counts``: row ``k - 1`` holds ``s_k``, rad/s.
    """
    counts = np.asarray(counts, dtype=float)
    return (counts[1:] - counts[:-1]) * quantum / step


def difference_speeds(angles: np.ndarray, step: float) -> np.ndarray:
    """The angle change over each sample period as a speed (an encoder without rounding).

    Parameters
    ----------
    angles : ndarray
        Angle at each sample, rad; axis 0 is time.
    step : float
        Sample period, s.

    Returns
    -------
    ndarray
        One row fewer than ``angles``: ``(angles[k] - angles[k-1]) / step`` in row ``k - 1``.
    """
    angles = np.asarray(angles, dtype=float)
    return (angles[1:] - angles[:-1]) / step


def moving_mean(samples: np.ndarray, order: int) -> np.ndarray:
    """The mean of the last ``order`` samples at each sample, of fewer while fewer exist.

    Parameters
    ----------
    samples : ndarray
        Samples; axis 0 is time.
    order : int
        How many are averaged, >= 1 (1 returns them unchanged).

    Returns
    -------
    ndarray of float
        Row ``k``: ``(samples[k-m+1] + ... + samples[k]) / m``, ``m = min(k + 1, order)``,
        summed from 0.0 oldest first.
    """
    order = int(order)
    if order < 1:
        raise ValueError(f"the order of the moving mean must be >= 1, got {order}")
    samples = np.asarray(samples, dtype=float)
    n = len(samples)
    total = np.zeros_like(samples)
    for lag in range(min(order, n) - 1, -1, -1):  # the oldest sample first
        total[lag:] += samples[:n - lag]
    count = np.minimum(np.arange(1, n + 1), order).astype(float)
    return total / count.reshape((n,) + (1,) * (samples.ndim - 1))


def estimates(speeds: np.ndarray, smoothing: int) -> np.ndarray:
    """``omega_0 .. omega_n`` from the speeds ``s_1 .. s_n``: 0, then their moving mean.

    Parameters
    ----------
    speeds : ndarray
        ``s_k`` in row ``k - 1`` (:func:`count_speeds`, :func:`difference_speeds`); axis 0
        is time.
    smoothing : int
        How many speeds are averaged, >= 1.

    Returns
    -------
    ndarray
        One row more than ``speeds``: row 0 is 0, row ``k`` is ``omega_k``.
    """
    speeds = np.asarray(speeds, dtype=float)
    out = np.zeros((len(speeds) + 1, *speeds.shape[1:]))
    if len(speeds):
        out[1:] = moving_mean(speeds, smoothing)
    return out


def speed_estimates(angles: np.ndarray, counts_per_rev: float, gear_ratio: float,
                    smoothing: int, offset: float, step: float) -> np.ndarray:
    """``omega_k`` at every sample of a record of angles sampled every ``step`` seconds.

    Parameters
    ----------
    angles : ndarray, shape (n,)
        Joint angle at each sample, rad.
    counts_per_rev, gear_ratio, smoothing, offset : float
        The encoder (see the module's formulas).
    step : float
        Sample period, s.

    Returns
    -------
    ndarray, shape (n,)
        The estimate at each sample, rad/s (row 0: 0).
    """
    counts = encoder_counts(angles, counts_per_rev, gear_ratio, offset)
    return estimates(count_speeds(counts, per_count(counts_per_rev, gear_ratio), step),
                     int(smoothing))


def speed_estimate(angles: Sequence[float], counts_per_rev: float, gear_ratio: float,
                   smoothing: int, offset: float, step: float) -> float:
    """``omega_k`` from the angles ``theta_0 .. theta_k``: the reference, in plain Python.

    Parameters
    ----------
    angles : sequence of float
        The joint's angle at every sample so far, rad (the last one is ``t_k``'s).
    counts_per_rev, gear_ratio, smoothing, offset : float
        The encoder (see the module's formulas).
    step : float
        Sample period, s.

    Returns
    -------
    float
        The estimate at the last sample, rad/s (0.0 for a single sample).
    """
    k = len(angles) - 1
    m = min(k, int(smoothing))
    if m < 1:
        return 0.0
    quantum = per_count(counts_per_rev, gear_ratio)
    counts = [float(math.floor(theta * gear_ratio * counts_per_rev / TWO_PI + offset))
              for theta in angles[k - m:]]
    total = 0.0
    for j in range(1, m + 1):
        total += (counts[j] - counts[j - 1]) * quantum / step
    return total / m


class Encoder:
    """One encoder sampled one sample at a time: the model of the module, as the FMU runs it.

    Parameters
    ----------
    counts_per_rev, gear_ratio, smoothing, offset : float
        Possible values (:func:`validate` finds none wrong).
    """

    def __init__(self, counts_per_rev: float, gear_ratio: float, smoothing: float,
                 offset: float) -> None:
        """Start with no sample taken."""
        self.counts_per_rev, self.gear_ratio = float(counts_per_rev), float(gear_ratio)
        self.smoothing, self.offset = int(smoothing), float(offset)
        self.quantum = per_count(self.counts_per_rev, self.gear_ratio)
        self.last_count: float | None = None
        self.speeds: deque[float] = deque(maxlen=self.smoothing)

    def count(self, theta: float) -> float:
        """``c`` for the joint angle ``theta`` (a float, possibly beyond :data:`MAX_COUNT`)."""
        return float(math.floor(theta * self.gear_ratio * self.counts_per_rev / TWO_PI
                                + self.offset))

    def next_sample(self, theta: float, period: float) -> tuple[str, float, float, float]:
        """What a sample ``period`` seconds after the last one would give; nothing changes.

        Parameters
        ----------
        theta : float
            The joint angle now, rad.
        period : float
            Time since the last sample, s (not used by the first sample).

        Returns
        -------
        tuple
            ``(problem, count, speed, estimate)``: ``problem`` is '' or why the sample cannot
            be taken (a count beyond :data:`MAX_COUNT`, an estimate that is not finite).
        """
        scaled = theta * self.gear_ratio * self.counts_per_rev / TWO_PI + self.offset
        if not -MAX_COUNT <= scaled <= MAX_COUNT:
            problem = (f"theta = {theta!r} rad is {scaled:.6g} counts from the zero, beyond "
                       "2**53, where float64 counts stop being whole numbers")
            return problem, 0.0, 0.0, 0.0
        count = float(math.floor(scaled))
        if self.last_count is None:
            return "", count, 0.0, 0.0
        speed = (count - self.last_count) * self.quantum / period
        kept = self.speeds
        total = 0.0
        for earlier in islice(kept, max(0, len(kept) - self.smoothing + 1), None):
            total += earlier
        total += speed
        estimate = total / min(len(kept) + 1, self.smoothing)
        if not math.isfinite(estimate):
            problem = (f"the speed estimate is not finite ({count - self.last_count:g} counts "
                       f"in {period!r} s)")
            return problem, count, speed, estimate
        return "", count, speed, estimate

    def take(self, count: float, speed: float) -> None:
        """Take the sample :meth:`next_sample` described (its count and speed)."""
        if self.last_count is not None:
            self.speeds.append(speed)
        self.last_count = count

    def state(self) -> list[float]:
        """The state as floats: started (0/1), the last count, the kept speeds."""
        started = self.last_count is not None
        return [float(started), self.last_count if started else 0.0, *self.speeds]

    def load_state(self, values: Sequence[float]) -> None:
        """Restore what :meth:`state` returned."""
        self.last_count = float(values[1]) if values and values[0] else None
        self.speeds = deque((float(v) for v in values[2:]), maxlen=self.smoothing)
