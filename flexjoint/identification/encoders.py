"""How the rig measures speed: quadrature encoders, count differences, order-N smoothing.

The paper (section 3) measures both joints with 1000-line encoders (HKT 3004, read in
quadrature: 4000 counts per revolution) sampled every 5 ms, and smooths the speeds with a
filter "of order 4".  Encoder I sits on the motor shaft, before the reducer, so it counts
the motor angle ``i_m * theta1``; encoder II sits on joint II.  A speed is the count
difference over one sample period, and the smoothing is read here as a causal moving
average of the last N speeds (the record starts at rest, so earlier speeds are zero).

The identification applies the same chain, without the rounding, to the model's angles:
:func:`speeds_from_angles` then :func:`moving_average`.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["COUNTS_PER_REV", "encoder_counts", "moving_average", "speeds_from_angles"]

COUNTS_PER_REV = 4000
"""1000 lines read in quadrature (both edges of both channels)."""


def encoder_counts(angle: np.ndarray, counts_per_rev: int = COUNTS_PER_REV,
                   offset: float = 0.0) -> np.ndarray:
    """Counts an incremental encoder reports for a shaft angle.

    Parameters
    ----------
    angle : ndarray
        Shaft angle, rad.
    counts_per_rev : int
        Counts per revolution (4000 for a 1000-line encoder in quadrature).
    offset : float
        Where the shaft's zero lies between two counts, in counts, ``[0, 1)``.  A real
        encoder's zero is arbitrary; a seeded random offset makes the rounding realistic.

    Returns
    -------
    ndarray of float
        Whole counts, relative to the count at ``angle = 0``.
    """
    scaled = np.asarray(angle, dtype=float) * counts_per_rev / (2.0 * math.pi)
    return np.floor(scaled + offset) - math.floor(offset)


def speeds_from_angles(angle: np.ndarray, step: float) -> np.ndarray:
    """Speed as the angle difference over each sample period (the first sample: 0).

    Parameters
    ----------
    angle : ndarray
        Angle at each sample, rad (from rest at sample 0); axis 0 is time.
    step : float
        Sample period, s.

    Returns
    -------
    ndarray
        ``(angle[k] - angle[k-1]) / step``: the mean speed over the period that ends at
        sample k, rad/s.
    """
    angle = np.asarray(angle, dtype=float)
    speed = np.zeros_like(angle)
    speed[1:] = np.diff(angle, axis=0) / step
    return speed


def moving_average(signal: np.ndarray, order: int) -> np.ndarray:
    """Causal moving average of the last ``order`` samples (zeros before the first).

    Parameters
    ----------
    signal : ndarray
        Samples; the axis 0 is time.
    order : int
        Number of samples averaged, >= 1 (1 leaves the signal unchanged).

    Returns
    -------
    ndarray
        ``mean(signal[k-order+1 .. k])``, with the samples before 0 taken as 0 (the
        record starts at rest).
    """
    if order < 1:
        raise ValueError(f"smoothing order must be >= 1, got {order}")
    signal = np.asarray(signal, dtype=float)
    if order == 1:
        return signal.copy()
    total = np.cumsum(signal, axis=0)
    total[order:] = total[order:] - total[:-order]
    return total / order
