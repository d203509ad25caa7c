"""The encoder model (flexjoint.fmu.encoder.core): counts, count speeds, the moving mean, its
implementations against each other, and the synthetic experiment on the plant FMU."""

from __future__ import annotations

import math

import numpy as np
import pytest
from flexjoint.fmu.plant.core import steady_state_voltage
from scipy.optimize import brentq

from flexjoint.fmu.encoder.core import (
    Encoder,
    difference_speeds,
    encoder_counts,
    estimates,
    moving_mean,
    speed_estimate,
    speed_estimates,
    validate,
)
from flexjoint.identification.model import simulate_angles, simulate_speeds
from flexjoint.identification.rig_test import (
    RigTest,
    measure,
    run_plant_fmu,
    run_rig_test,
    voltage_profile,
)

COUNT = 2 * math.pi / 4000


def test_encoder_counts_floor_whole_counts_from_the_zero():
    angles = np.array([0.0, 0.4, 1.0, 1.6, -0.4]) * COUNT
    assert encoder_counts(angles, offset=0.0).tolist() == [0, 0, 1, 1, -1]
    assert encoder_counts(angles, offset=0.7).tolist() == [0, 1, 1, 2, 0]
    assert encoder_counts(angles / 19, gear_ratio=19.0, offset=0.7).tolist() == [0, 1, 1, 2, 0]


def test_moving_mean_averages_the_last_samples_and_fewer_at_the_start():
    rng = np.random.default_rng(3)
    signal = rng.normal(size=50)
    for order in (1, 2, 4, 7, 80):
        reference = [np.mean(signal[max(0, k - order + 1): k + 1]) for k in range(50)]
        assert np.allclose(moving_mean(signal, order), reference, rtol=0, atol=1e-14)
    two = np.column_stack([signal, 2 * signal])  # along axis 0, column by column
    assert np.array_equal(moving_mean(two, 4)[:, 1], moving_mean(2 * signal, 4))
    with pytest.raises(ValueError):
        moving_mean(signal, 0)


def test_count_difference_speeds_sum_to_the_rounded_angle():
    """The running sum of count-difference speeds is the quantized angle: no drift."""
    t = np.arange(401) * 0.005
    angle = 3.0 * t + 0.5 * np.sin(4 * t)
    rounded = encoder_counts(angle, offset=0.3) * COUNT
    speed = estimates(difference_speeds(rounded, 0.005), 1)
    assert speed[0] == 0.0
    assert np.allclose(0.005 * np.cumsum(speed), rounded, atol=1e-12)
    assert np.max(np.abs(rounded - angle)) <= COUNT
    assert np.allclose(speed, speed_estimates(angle, 4000, 1.0, 1, 0.3, 0.005), atol=1e-12)


ENCODERS = [(4000, 19.0, 4, 0.37), (1000, 1.0, 1, 0.0), (16000, 1.0, 8, 0.999), (977, 2.5, 3, 0.5)]


@pytest.mark.parametrize(("cpr", "gear", "smoothing", "offset"), ENCODERS)
def test_the_three_implementations_agree_bit_for_bit(cpr, gear, smoothing, offset):
    """speed_estimate (pure Python, from the angles so far), speed_estimates (numpy, a whole
    record) and Encoder (a sample at a time, the FMU's) give the very same floats."""
    rng = np.random.default_rng(cpr)
    t = np.arange(300) * 0.005
    angles = 30.0 * t + 0.4 * np.sin(9.0 * t) + rng.normal(0.0, 1e-4, len(t))
    record = speed_estimates(angles, cpr, gear, smoothing, offset, 0.005)
    encoder = Encoder(cpr, gear, smoothing, offset)
    streamed = []
    for theta in angles.tolist():
        problem, count, speed, estimate = encoder.next_sample(theta, 0.005)
        assert problem == ""
        encoder.take(count, speed)
        streamed.append(estimate)
    pure = [speed_estimate(angles[: k + 1].tolist(), cpr, gear, smoothing, offset, 0.005)
            for k in range(len(angles))]
    assert record.tolist() == streamed == pure
    assert len(encoder.speeds) == smoothing  # only the speeds still averaged are kept
    window = np.minimum(np.arange(len(t)), smoothing)[1:]  # and the mean is the count change
    counts = encoder_counts(angles, cpr, gear, offset)
    change = (counts[1:] - counts[np.arange(1, len(t)) - window]) * 2 * math.pi / (cpr * gear)
    assert np.allclose(record[1:], change / (window * 0.005), rtol=1e-13, atol=1e-12)


def test_validate_names_each_impossible_parameter():
    assert validate({"counts_per_rev": 4000.0, "gear_ratio": 19.0, "smoothing": 4.0,
                     "offset": 0.5}) == []
    bad = validate({"counts_per_rev": 2.5, "gear_ratio": 0.0, "smoothing": 1001.0,
                    "offset": 1.0})
    assert [problem.split(" ")[0] for problem in bad] == [
        "counts_per_rev", "gear_ratio", "smoothing", "offset"]
    for value in (0.0, 1.5, math.nan, math.inf, -4.0):
        assert validate({"smoothing": value})[0].startswith(f"smoothing = {value!r} must be")
    assert validate({"counts_per_rev": 1e300, "gear_ratio": 1e300})[0].endswith(
        "overflows float64")


def test_a_count_beyond_2_53_or_an_infinite_speed_is_refused_and_nothing_changes():
    encoder = Encoder(4000, 19.0, 4, 0.0)
    _, count, speed, _ = encoder.next_sample(1.0, 0.005)
    encoder.take(count, speed)
    before = encoder.state()
    assert "beyond 2**53" in encoder.next_sample(1e13, 0.005)[0]
    assert "not finite" in encoder.next_sample(2.0, 5e-324)[0]
    assert encoder.state() == before


def test_measured_speeds_are_whole_counts_of_each_encoder():
    """Encoder I turns i_m times faster than joint I; speeds are counts / (m h), m the speeds
    averaged (min(k, 4))."""
    spec = RigTest(smooth=4, seed=5)
    t = np.arange(201) * spec.step
    omega1, omega2 = measure(2.0 * t, 30.0 * t, spec, i_m=19.0)
    window = np.minimum(np.arange(len(t)), 4)
    per_step1 = omega1 * window * spec.step * 19.0 / COUNT
    per_step2 = omega2 * window * spec.step / COUNT
    assert np.allclose(per_step1, np.round(per_step1), atol=1e-6)
    assert np.allclose(per_step2, np.round(per_step2), atol=1e-6)
    assert omega1[-1] == pytest.approx(2.0, abs=COUNT / (19 * spec.step))
    assert omega2[-1] == pytest.approx(30.0, abs=COUNT / spec.step)


def test_noise_is_seeded():
    spec = RigTest(noise=0.1, seed=11, quantize=False, smooth=1)
    t = np.arange(101) * spec.step
    first = measure(t, t, spec, 19.0)
    again = measure(t, t, spec, 19.0)
    other = measure(t, t, RigTest(noise=0.1, seed=12, quantize=False, smooth=1), 19.0)
    assert np.array_equal(first[1], again[1])
    assert not np.array_equal(first[1], other[1])
    assert np.std(first[1][1:] - 1.0) == pytest.approx(0.1, rel=0.2)


def test_voltage_profile_holds_each_level_over_the_steps_that_follow_its_switch():
    spec = RigTest(levels=(8.0, 15.0, 22.0), switch_times=(0.01, 0.02), duration=0.5)
    e_a = voltage_profile(spec)
    assert len(e_a) == 101
    # row k holds the voltage of the step (t[k-1], t[k]]: 15 V from the step starting at 0.01
    assert e_a[:3].tolist() == [8.0, 8.0, 8.0]
    assert e_a[3:5].tolist() == [15.0, 15.0]
    assert set(e_a[5:].tolist()) == {22.0}
    equal = voltage_profile(RigTest(levels=(4.0, 8.0), duration=1.0))
    assert (equal == 4.0).sum() == 101 and (equal == 8.0).sum() == 100


def test_rig_test_problems_name_the_attribute():
    assert RigTest(duration=0.2).problems()[0].startswith("duration 0.2 s at step")
    assert RigTest(levels=(1.0, 2.0), switch_times=(11.0,)).problems()[0].startswith(
        "switch_times: must increase")
    assert RigTest(smooth=0).problems() == ["smooth: 0 must be >= 1 (1: no smoothing)"]
    assert RigTest(levels=(math.nan,)).problems() == ["levels: nan is not finite"]


def test_the_fmu_experiment_matches_the_core_and_the_force_balance(plant_fmu):
    """The FMU run (through fmpy) agrees with the core; joint I settles where the torques
    balance (steady_state_voltage inverted), an independent check of the 22 V test."""
    params = {"K": 0.0025, "f1": 0.1, "C1": 2e-4}
    spec = RigTest(quantize=False, smooth=1, parameters=params)
    e_a = voltage_profile(spec)
    states = run_plant_fmu(plant_fmu, e_a, spec.step, params)
    core = simulate_angles({**params}, e_a, spec.step)
    assert np.allclose(states["theta1"], core[:, 0], rtol=1e-9, atol=1e-9)
    assert np.allclose(states["theta2"], core[:, 1], rtol=1e-9, atol=1e-9)
    omega = brentq(lambda w: steady_state_voltage(params, w) - 22.0, 1.0, 200.0)
    rows = run_rig_test(plant_fmu, spec)
    assert rows.dtype.names == ("time", "e_a", "omega1", "omega2")
    assert np.mean(rows["omega1"][-400:]) == pytest.approx(omega, rel=1e-3)
    assert rows["time"][-1] == pytest.approx(10.0) and rows["omega1"][0] == 0.0


def test_the_models_instantaneous_speeds_are_the_fmus_own(plant_fmu):
    """``simulate_speeds(..., "instantaneous")`` is what the plant FMU outputs as omega1,
    omega2 (through fmpy), smoothed as asked; ``"difference"`` is the FMU's angle change over
    each sample period."""
    params = {"K": 0.00215, "C1": 1.6e-4, "f1": 0.121}
    spec = RigTest(duration=1.0, parameters=params)
    e_a = voltage_profile(spec)
    states = run_plant_fmu(plant_fmu, e_a, spec.step, params)
    fmu_speeds = np.column_stack([states["omega1"], states["omega2"]])
    fmu_angles = np.column_stack([states["theta1"], states["theta2"]])
    for smooth in (1, 4):
        model = simulate_speeds(params, e_a, spec.step, smooth, "instantaneous")
        assert np.allclose(model, moving_mean(fmu_speeds, smooth), rtol=1e-9, atol=1e-9)
        model = simulate_speeds(params, e_a, spec.step, smooth, "difference")
        expected = estimates(difference_speeds(fmu_angles, spec.step), smooth)
        assert np.allclose(model, expected, rtol=1e-9, atol=1e-9)
    # at the start of the step the two differ by about a factor of two
    assert 1.6 < fmu_speeds[1, 0] / difference_speeds(fmu_angles, spec.step)[0, 0] < 2.4
