"""Band-limited white noise: mean 0, variance PSD/h, white, and reproducible for a seed.

Bounds are 5 standard errors of each estimate for independent Gaussian samples (the chance
that a correct generator fails one is below 1e-6).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexjoint.cosim.noise import white_noise

PSD, H, N = 0.4 * (math.pi / 180) ** 2, 0.005, 200_000


@pytest.fixture(scope="module")
def samples() -> np.ndarray:
    """Fig. 9b's noise in SI: 0.4 (deg/s)^2/Hz held over 5 ms steps."""
    return white_noise(PSD, H, N, seed=11)


def test_mean_is_zero(samples) -> None:
    sigma = math.sqrt(PSD / H)
    assert abs(samples.mean()) < 5 * sigma / math.sqrt(N)


def test_variance_is_psd_over_step(samples) -> None:
    variance = PSD / H
    # the sample variance of N Gaussian samples has a relative standard error sqrt(2/N)
    assert abs(samples.var() / variance - 1.0) < 5 * math.sqrt(2.0 / N)


def test_samples_are_white(samples) -> None:
    centred = samples - samples.mean()
    for lag in range(1, 21):
        rho = np.dot(centred[:-lag], centred[lag:]) / np.dot(centred, centred)
        assert abs(rho) < 5 / math.sqrt(N), lag


def test_spectrum_is_flat(samples) -> None:
    # periodogram of 100 segments of 2000 samples: |X_f|^2 h / M estimates the PSD at f
    segments = samples.reshape(100, -1)
    spectrum = np.abs(np.fft.rfft(segments, axis=1)[:, 1:1001]) ** 2 * H / segments.shape[1]
    bands = spectrum.reshape(100, 20, 50).mean(axis=(0, 2))  # 20 bands of 5000 values each
    # each value is PSD times an exponential variable: relative standard error 1/sqrt(5000)
    np.testing.assert_allclose(bands, PSD, rtol=5 / math.sqrt(5000))


def test_reproducible_for_a_seed_and_different_for_another() -> None:
    a = white_noise(PSD, H, 1000, seed=5)
    np.testing.assert_array_equal(a, white_noise(PSD, H, 1000, seed=5))
    b = white_noise(PSD, H, 1000, seed=6)
    assert not np.array_equal(a, b)
    assert abs(np.corrcoef(a, b)[0, 1]) < 5 / math.sqrt(1000)


def test_refuses_a_bad_step() -> None:
    with pytest.raises(ValueError):
        white_noise(PSD, 0.0, 10, seed=1)
