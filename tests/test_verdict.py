"""The fit's verdict: the noise level read off residuals, against noise of known size, and
the verdict on speeds the model does or does not measure as the data were measured."""

from __future__ import annotations

import numpy as np
import pytest

from flexjoint.fmu.encoder.core import difference_speeds, estimates, moving_mean, speed_estimates
from flexjoint.identification.model import simulate_speeds
from flexjoint.identification.records import record_from_arrays
from flexjoint.identification.rig_test import RigTest, voltage_profile
from flexjoint.identification.verdict import LIMIT, judge, noise_level

N = 2000
RNG = np.random.default_rng(7)


def test_white_noise_level_is_its_standard_deviation():
    noise = RNG.normal(0.0, 0.01, N)
    assert noise_level(noise, 1) == pytest.approx(0.01, rel=0.1)


def test_smoothed_white_noise_level_is_that_of_the_smoothed_noise():
    """A moving average of 4 divides white noise's standard deviation by 2."""
    noise = moving_mean(RNG.normal(0.0, 0.01, N), 4)
    assert noise_level(noise, 4) == pytest.approx(0.005, rel=0.1)


def test_encoder_rounding_level_is_the_rms_of_the_rounding_error():
    """Count differences of a ramp through an encoder, smoothed: the level the residual
    shows is the RMS of its rounding error (one count difference over 4 samples)."""
    step = 0.005
    t = np.arange(N) * step
    angle = 47.0 * t + 0.3 * np.sin(9.7 * t)
    exact = estimates(difference_speeds(angle, step), 4)
    rounded = speed_estimates(angle, 4000, 1.0, 4, 0.37, step)
    error = (rounded - exact)[8:]
    assert noise_level(error, 4) == pytest.approx(np.sqrt(np.mean(error**2)), rel=0.15)


def test_the_level_ignores_a_slow_systematic_error_and_a_start_up_miss():
    """An error 20 times the noise, one period over the record, and three samples 1000
    times the noise: the level stays the noise's, far below the RMS error."""
    noise = RNG.normal(0.0, 0.01, N)
    slow = 0.2 * np.sin(2 * np.pi * np.arange(N) / N)
    spike = np.zeros(N)
    spike[:3] = 10.0
    residual = noise + slow + spike
    assert noise_level(residual, 1) == pytest.approx(0.01, rel=0.1)
    assert np.sqrt(np.mean(residual**2)) > 10 * LIMIT * 0.01


def _record(speeds: np.ndarray, e_a: np.ndarray, step: float):
    return record_from_arrays("data.csv", np.arange(len(e_a)) * step, e_a, speeds[:, 0],
                              speeds[:, 1])


def test_the_verdict_on_a_model_that_measures_as_the_data_and_one_that_does_not():
    """The plant's instantaneous speeds with white noise: the same speeds as a model
    reproduce them within the noise; the angle differences of the same motion do not, the
    error sits at the start, and the speed convention comes first among the causes."""
    spec = RigTest(smooth=1)
    e_a = voltage_profile(spec)
    instantaneous = simulate_speeds({}, e_a, spec.step, 1, "instantaneous")
    differences = simulate_speeds({}, e_a, spec.step, 1, "difference")
    data = instantaneous.copy()
    data[1:] += RNG.normal(0.0, 0.002, data[1:].shape)
    record = _record(data, e_a, spec.step)

    good = judge([record], [instantaneous], 1, "instantaneous")
    assert good.reproduces and good.causes == ()
    for speed in good.speeds:
        assert speed.noise == pytest.approx(0.002, rel=0.1)
        assert speed.rms == pytest.approx(0.002, rel=0.1)

    bad = judge([record], [differences], 1, "difference")
    assert not bad.reproduces
    omega1 = bad.speeds[0]
    assert omega1.speed == "omega1" and omega1.rms > 10 * LIMIT * omega1.noise
    assert omega1.start_share > 0.9
    assert bad.causes[0].startswith("the speed convention: the speeds were read as difference")
