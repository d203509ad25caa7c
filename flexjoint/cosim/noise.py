"""Band-limited white noise, as Simulink's block of that name: samples held over each step.

A white noise of power spectral density (PSD) height ``psd`` cannot be sampled; its
band-limited version, held over each communication step ``h``, has independent Gaussian
samples of variance ``psd / h`` (Simulink's "noise power" is this PSD height).  The samples
come from numpy's PCG64 generator seeded with ``seed``: the same seed gives the same samples
on every machine and numpy version that keeps PCG64 and ``standard_normal`` stable.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["white_noise"]


def white_noise(psd: float, step_size: float, count: int, seed: int) -> np.ndarray:
    """Return ``count`` samples of band-limited white noise.

    Parameters
    ----------
    psd : float
        Height of the (two-sided, per hertz) power spectral density, SI units squared per Hz.
    step_size : float
        The sample period ``h`` in seconds, > 0.
    count : int
        Number of samples.
    seed : int
        Seed of the generator, >= 0.

    Returns
    -------
    numpy.ndarray
        Independent samples of mean 0 and variance ``psd / step_size``.

    Examples
    --------
    >>> x = white_noise(0.4, 0.005, 100000, seed=1)
    >>> round(float(x.var()) / (0.4 / 0.005), 1)
    1.0
    """
    if not (step_size > 0 and psd >= 0 and count >= 0 and seed >= 0):
        raise ValueError("white_noise needs step_size > 0, psd >= 0, count >= 0, seed >= 0")
    generator = np.random.Generator(np.random.PCG64(seed))
    return math.sqrt(psd / step_size) * generator.standard_normal(count)
