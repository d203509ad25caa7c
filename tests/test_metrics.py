"""Metrics against responses whose figures are known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexjoint.scenarios.metrics import (
    response_metrics,
    settle_time,
    step_metrics,
    vibration_metrics,
)

TAU, R = 0.1, 30.0
T = np.linspace(0.0, 2.0, 200_001)


def test_first_order_step() -> None:
    y = R * (1.0 - np.exp(-T / TAU))
    m = step_metrics(T, y, R)
    assert m["overshoot_pct"] == 0.0
    assert m["rise_time_s"] == pytest.approx(TAU * math.log(9.0), rel=1e-6)
    assert m["settling_time_s"] == pytest.approx(TAU * math.log(50.0), rel=1e-6)
    assert m["steady_state_error_pct"] == pytest.approx(0.0, abs=1e-6)


def test_second_order_overshoot() -> None:
    zeta, wn = 0.3, 20.0
    wd = wn * math.sqrt(1 - zeta ** 2)
    y = R * (1 - np.exp(-zeta * wn * T) * (np.cos(wd * T) + zeta / math.sqrt(1 - zeta ** 2)
                                              * np.sin(wd * T)))
    m = step_metrics(T, y, R)
    expected = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2))
    assert m["overshoot_pct"] == pytest.approx(expected, rel=1e-6)
    # the last entry into +-2 %: the envelope bound 4/(zeta wn) is an upper bound
    assert 0.0 < m["settling_time_s"] < 4.0 / (zeta * wn) * 1.1


def test_a_negative_setpoint_is_mirrored() -> None:
    y = -R * (1.0 - np.exp(-T / TAU))
    assert step_metrics(T, y, -R) == pytest.approx(step_metrics(T, -y, R))


def test_never_settling_is_none() -> None:
    y = R * (1.0 + 0.1 * np.sin(10 * T))
    assert step_metrics(T, y, R)["settling_time_s"] is None
    assert settle_time(T, y, R) is None


def test_disturbance_recovery_and_deviation() -> None:
    # at speed, a dip of 10 % at t = 1 decaying with TAU: back within 2 % after TAU ln 5
    y = np.where(T < 1.0, R, R * (1 - 0.1 * np.exp(-(T - 1.0) / TAU)))
    m = response_metrics(T, y, R, disturbance=1.0)
    assert m["recovery_time_s"] == pytest.approx(TAU * math.log(5.0), rel=1e-6)
    assert m["max_deviation_pct"] == pytest.approx(10.0, rel=1e-9)
    assert m["overshoot_pct"] == 0.0 and m["settling_time_s"] == 0.0
    # the jump at t = 1 costs the trapezoid half a sample: 0.5 * 1e-5 s * 3 rad/s
    assert m["iae"] == pytest.approx(0.1 * R * TAU * (1 - math.exp(-1 / TAU)), abs=2e-5)


def test_rms_after_noise() -> None:
    y = np.where(T < 1.0, R, R + 0.3 * np.sin(2 * math.pi * 50 * T))
    m = response_metrics(T, y, R, disturbance=1.0, noise=1.0)
    assert m["rms_deviation_pct"] == pytest.approx(0.3 / math.sqrt(2) / R * 100, rel=1e-3)
    assert m["recovery_time_s"] == 0.0


def test_an_event_at_the_start_leaves_no_step_metrics_and_no_error() -> None:
    t = np.linspace(0.0, 1.0, 201)
    y = np.full_like(t, 2.0)
    result = response_metrics(t, y, 2.0, disturbance=0.0)
    assert result["overshoot_pct"] is None and result["settling_time_s"] is None
    assert result["recovery_time_s"] == 0.0
    assert result["iae"] == 0.0


def test_open_loop_metrics_read_the_ring_of_a_known_damped_oscillation() -> None:
    """A twist rate ringing at 1.5 Hz with zeta 0.015 on a rising speed: both read back."""
    from flexjoint.scenarios.metrics import open_loop_metrics

    t = np.arange(0.0, 10.0 + 1e-9, 0.005)
    f, zeta = 1.5, 0.015
    wn = 2 * np.pi * f / np.sqrt(1 - zeta**2)
    ring = 5.0 * np.exp(-zeta * wn * t) * np.sin(2 * np.pi * f * t)
    omega2 = 40.0 * (1 - np.exp(-t / 0.8))
    found = open_loop_metrics(t, omega2 + ring, omega2)
    assert found["ring_frequency_hz"] == pytest.approx(f, rel=1e-3)
    assert found["damping_ratio"] == pytest.approx(zeta, rel=1e-2)
    assert found["final_omega2_rad_s"] == pytest.approx(np.mean(omega2[t > 10 - 1 / f]),
                                                        rel=1e-12)


def test_open_loop_metrics_without_a_ring_give_the_last_speeds_and_no_frequency() -> None:
    from flexjoint.scenarios.metrics import open_loop_metrics

    t = np.linspace(0.0, 1.0, 201)
    found = open_loop_metrics(t, 2.0 * t, 2.0 * t)
    assert found == {"final_omega1_rad_s": 2.0, "final_omega2_rad_s": 2.0,
                     "ring_frequency_hz": None, "damping_ratio": None}


def _ringing_twist() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A spring wound up from rest to 1 rad in 0.5 s (no overshoot), then ringing about it:
    ``0.05 rad * exp(-(t - 0.5)) * sin(2 pi 2 (t - 0.5))``, decayed by the end (6 s)."""
    t = np.arange(0.0, 6.0 + 1e-9, 0.001)
    after = np.clip(t - 0.5, 0.0, None)
    ring = 0.05 * np.exp(-after) * np.sin(2.0 * math.pi * 2.0 * after)
    return t, np.where(t < 0.5, t / 0.5, 1.0 + ring), ring


def test_the_twist_rings_about_its_steady_value_and_the_wind_up_is_left_out() -> None:
    t, twist, ring = _ringing_twist()
    m = vibration_metrics(t, twist, np.zeros(len(t)))
    steady = np.mean(twist[t >= 0.9 * t[-1]])  # ~1 rad, the ring decayed
    first = np.flatnonzero(twist >= steady)[0]  # the wind-up reaches it
    departure = twist[first:] - steady
    assert m["twist_peak_mrad"] == pytest.approx(1e3 * np.max(np.abs(departure)), rel=1e-12)
    assert m["twist_peak_mrad"] == pytest.approx(1e3 * np.max(np.abs(ring)), rel=1e-3)
    assert m["twist_rms_mrad"] == pytest.approx(1e3 * math.sqrt(np.mean(departure**2)),
                                                rel=1e-12)
    assert m["twist_rms_mrad"] < 0.05e3  # not the 1 rad of the wind-up


def test_after_an_event_the_twist_and_the_effort_are_measured_from_it() -> None:
    t, twist, _ = _ringing_twist()
    shifted = np.where(t < 3.0, 1.0, twist[np.searchsorted(t, t - 2.5)] + 0.5)  # wind-up at 3 s
    voltage = np.where(t < 3.0, 5.0, 5.0 + np.sin(t))
    m = vibration_metrics(t, shifted, voltage, disturbance=3.0)
    after = t >= 3.0 - 1e-9
    reference = vibration_metrics(t[after] - 3.0, shifted[after], np.r_[0.0, voltage[after]])
    assert m == pytest.approx(reference, rel=1e-12)
    steps = np.diff(voltage[after])
    assert m["effort_rms_v"] == pytest.approx(math.sqrt(np.mean(steps**2)), rel=1e-12)


def test_the_effort_is_the_rms_change_of_the_command_the_first_from_rest_left_out() -> None:
    t = np.arange(6) * 0.005
    voltage = np.array([0.0, 24.0, 24.0, 20.0, 23.0, 23.0])  # row 0: before the first step
    m = vibration_metrics(t, np.ones(6), voltage)
    assert m["effort_rms_v"] == pytest.approx(math.sqrt((0 + 16 + 9 + 0) / 4))
    assert m["twist_peak_mrad"] == m["twist_rms_mrad"] == 0.0  # a twist that never moves


def _responses() -> tuple[np.ndarray, np.ndarray]:
    """Times and a stack of responses: ringing steps, one that never rises, one that never
    settles, one that starts at its setpoint, and noisy ones."""
    rng = np.random.default_rng(7)
    t = np.arange(1201) * 0.005
    rows = []
    for k in range(12):
        zeta, wn = rng.uniform(0.1, 1.2), rng.uniform(5.0, 60.0)
        rows.append(R * (1.0 - np.exp(-zeta * wn * t) * np.cos(wn * math.sqrt(
            abs(1.0 - zeta ** 2)) * t)) + rng.normal(0.0, (0.0, 0.05)[k % 2], t.size))
    rows += [np.zeros(t.size), R * (1.0 + 0.1 * np.sin(7.0 * t)), np.full(t.size, R)]
    return t, np.array(rows)


@pytest.mark.parametrize("events", [(None, None), (2.0, None), (1.5, 3.0), (0.0, 0.0)])
def test_a_stack_of_responses_gets_each_response_s_metrics_to_the_bit(events) -> None:
    """Stacked (one response per row, as the batch engine measures its lanes), every metric
    is the single response's, bit for bit, NaN where it is None."""
    t, ys = _responses()
    disturbance, noise = events
    stacked = response_metrics(t, ys, R, disturbance, noise)
    stacked.update(vibration_metrics(t, ys / R - 1.0, ys * 0.3, disturbance))
    assert math.isnan(stacked["rise_time_s"][12]) or disturbance == 0.0
    for row, y in enumerate(ys):
        one = response_metrics(t, y, R, disturbance, noise)
        one.update(vibration_metrics(t, y / R - 1.0, y * 0.3, disturbance))
        assert one.keys() == stacked.keys()
        for name, value in one.items():
            got = float(stacked[name][row])
            assert (value is None and math.isnan(got)) or got == value, (row, name)
    assert settle_time(t, ys[12], R) is None
    assert np.isnan(settle_time(t, ys, R)[12]) and settle_time(t, ys, R)[14] == t[0]
