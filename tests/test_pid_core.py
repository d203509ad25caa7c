"""The discrete PID core and the fuzzy gain schedule, against closed forms and bounds."""

from __future__ import annotations

import json
import math
from typing import NamedTuple

import numpy as np
import pytest
from flexjoint.fmu.controller import fuzzy
from flexjoint.fmu.controller.fuzzy_pid import FuzzyPidLaw, validate_fuzzy_pid_parameters
from flexjoint.fmu.controller.pid import Gains, PidLaw, PidState, validate_parameters

H = 0.005
FUZZY = {"q_e": 0.2, "q_de": 0.01, "s_Kp": 0.3, "s_Ki": 1.0, "s_Kd": 0.002}


class Step(NamedTuple):
    """A law's ``step`` result with its fields named."""

    u: float
    e: float
    de: float
    gains: Gains
    state: PidState


def _step(law, state, omega_ref, omega2, omega1, h=H):
    """One step of ``law`` (a :class:`PidLaw` or :class:`FuzzyPidLaw`) from ``state``."""
    return Step(*law.step(state, omega_ref, omega2, omega1, h))


def _run(errors, **kwargs):
    """PID steps on the error sequence ``errors`` (omega_ref = e, omega2 = omega1 = 0)."""
    law = PidLaw(**kwargs)
    state, steps = PidState(), []
    for e in errors:
        step = _step(law, state, float(e), 0.0, 0.0)
        steps.append(step)
        state = step.state
    return steps


def test_proportional_only_is_the_clipped_proportional_term():
    rng = np.random.default_rng(1)
    law = PidLaw(Kp=0.7, Ki=0.0, Kd=0.0, u_max=24.0)
    state = PidState()
    for omega_ref, omega2, omega1 in rng.uniform(-80.0, 80.0, size=(500, 3)):
        step = _step(law, state, omega_ref, omega2, omega1)
        assert step.u == max(-24.0, min(24.0, 0.7 * (omega_ref - omega2)))
        state = step.state


def test_output_never_leaves_the_limits():
    rng = np.random.default_rng(2)
    state = fuzzy_state = PidState()
    for k in range(3000):
        gains = dict(zip(("Kp0", "Ki0", "Kd0"), rng.uniform(-50.0, 50.0, 3), strict=True))
        speeds = rng.uniform(-100.0, 100.0, 3)
        common = {"k_sync": rng.uniform(0, 5), "u_max": 12.0, "tau_de": 0.01 * (k % 2)}
        params = {**gains, **common}
        step = _step(PidLaw.from_parameters(params), state, *speeds)
        fuzzy_law = FuzzyPidLaw.from_parameters({**params, **FUZZY})
        fuzzy_step = _step(fuzzy_law, fuzzy_state, *speeds)
        assert abs(step.u) <= 12.0 and abs(fuzzy_step.u) <= 12.0
        state, fuzzy_state = step.state, fuzzy_step.state


def test_integrator_does_not_wind_up_in_a_long_saturation():
    # While e > 0 the integral grows only until Kp*e + I = u_max (Kd = k_sync = 0), so
    # I <= u_max - Kp*e_sat during the saturation. Once e = -E the integral falls by
    # Ki*E*h a step, and u = -Kp*E + I turns negative within
    # floor((u_max - Kp*e_sat - Kp*E) / (Ki*E*h)) + 1 steps; a wound-up integral
    # (Ki*e_sat*10 s = 5000 V) would need 100,000 steps.
    kp, ki, u_max, e_sat, e_back = 0.1, 10.0, 24.0, 50.0, 1.0
    steps = _run([e_sat] * 2000 + [-e_back] * 2000, Kp=kp, Ki=ki, Kd=0.0, u_max=u_max)
    saturated = steps[:2000]
    peak = max(s.state.integral for s in saturated)
    assert peak == pytest.approx(u_max - kp * e_sat, abs=1e-12)  # held right at the limit
    assert saturated[-1].u == u_max  # the last increment is cut to reach u_max, not dropped
    bound = math.floor((u_max - kp * e_sat - kp * e_back) / (ki * e_back * H)) + 1
    first_negative = next(n for n, s in enumerate(steps[2000:], start=1) if s.u < 0.0)
    assert first_negative <= bound


def test_anti_windup_only_blocks_integration_in_the_direction_of_the_error():
    start = PidState(integral=1.0, e_prev=0.0, de_filt=0.0, started=True)
    law = PidLaw(Kp=0.0, Ki=2.0, Kd=0.0, k_sync=10.0, u_max=24.0)
    # omega1 - omega2 = -10 saturates u high (+100 V) whatever the error:
    blocked = _step(law, start, omega_ref=13.0, omega2=10.0, omega1=0.0)
    assert blocked.u == 24.0 and blocked.state.integral == 1.0  # e = +3: blocked
    kept = _step(law, start, omega_ref=7.0, omega2=10.0, omega1=0.0)
    assert kept.u == 24.0 and kept.state.integral == pytest.approx(1.0 + 2.0 * -3.0 * H)


def test_rate_is_zero_on_the_first_step_then_the_backward_difference():
    for tau_de in (0.0, 0.02):
        first, second = _run([5.0, 6.0], Kp=1.0, Ki=0.0, Kd=100.0, tau_de=tau_de)
        assert first.de == 0.0 and first.u == 5.0
        expected = (6.0 - 5.0) / H * (1.0 if tau_de == 0.0 else -math.expm1(-H / tau_de))
        assert second.de == pytest.approx(expected, rel=1e-12)


def test_filtered_rate_of_a_ramp_matches_the_continuous_filter():
    # e = r*t has the rate r from t_0 on: the filter's output is r*(1 - exp(-(t - t_0)/tau)).
    r, tau = 3.0, 0.04
    steps = _run([r * k * H for k in range(300)], Kp=0.0, Ki=0.0, Kd=0.0, tau_de=tau)
    got = np.array([s.de for s in steps])
    t = np.arange(300) * H
    np.testing.assert_allclose(got, r * (1.0 - np.exp(-t / tau)), rtol=1e-12, atol=1e-12)


def test_filtered_rate_of_a_step_matches_the_continuous_filter():
    # A step E at step k0 is a rate E/h held over (t_(k0-1), t_k0]: the filter's output
    # is (E/h)*(1 - exp(-h/tau)) at t_k0, then decays as exp(-(t - t_k0)/tau).
    big_e, tau, k0 = 2.0, 0.015, 10
    steps = _run([0.0] * k0 + [big_e] * 200, Kp=0.0, Ki=0.0, Kd=0.0, tau_de=tau)
    got = np.array([s.de for s in steps])
    t = (np.arange(k0 + 200) - k0) * H
    expected = np.where(t >= 0, big_e / H * (1 - np.exp(-H / tau)) * np.exp(-t / tau), 0.0)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def test_a_change_of_ki_does_not_kick_the_output():
    # I = sum(Ki*e*h): after 100 steps of e = 2 with Ki = 1, I = 1; switching to Ki = 5 adds
    # only 5*2*h = 0.05 (a Ki*integral(e) form would jump by (5 - 1)*1 = 4).
    before = _run([2.0] * 100, Kp=1.0, Ki=1.0, Kd=0.0)[-1]
    assert before.state.integral == pytest.approx(1.0, rel=1e-12)
    after = _step(PidLaw(Kp=1.0, Ki=5.0, Kd=0.0), before.state, 2.0, 0.0, 0.0)
    assert after.u - before.u == pytest.approx(5.0 * 2.0 * H, rel=1e-9)


def test_speed_difference_term_opposes_joint_one_running_ahead():
    law = PidLaw(Kp=0.0, Ki=0.0, Kd=0.0, k_sync=0.5)
    for omega1, expected in ((12.0, -1.0), (8.0, 1.0)):
        step = _step(law, PidState(), omega_ref=10.0, omega2=10.0, omega1=omega1)
        assert step.u == expected


def test_gain_schedule_is_k0_plus_scaled_engine_output_floored_at_zero():
    rng = np.random.default_rng(7)
    floored = 0
    for d, dd, q_e, q_de, s_p, s_i, s_d, k_p, k_i, k_d in rng.uniform(-1, 1, (400, 10)):
        d, dd, q_e, q_de = 40 * d, 4000 * dd, abs(q_e), 0.01 * abs(q_de)
        law = FuzzyPidLaw(
            q_e=q_e, q_de=q_de, s_Kp=s_p, s_Ki=s_i, s_Kd=s_d, Kp0=k_p, Ki0=k_i, Kd0=k_d
        )
        d_kp, d_ki, d_kd, kp, ki, kd = law.gains(d, dd)
        y = fuzzy.infer(float(np.clip(q_e * d, -3, 3)), float(np.clip(q_de * dd, -3, 3)))
        assert (d_kp, d_ki, d_kd) == (s_p * y[0], s_i * y[1], s_d * y[2])
        assert (kp, ki, kd) == (
            max(0.0, k_p + d_kp),
            max(0.0, k_i + d_ki),
            max(0.0, k_d + d_kd),
        )
        floored += (k_p + d_kp < 0) + (k_i + d_ki < 0) + (k_d + d_kd < 0)
    assert floored > 20  # the floor at 0 was exercised


def test_fuzzy_pid_law_is_the_pid_law_with_the_scheduled_gains():
    rng = np.random.default_rng(8)
    state = PidState()
    k0 = {"Kp0": 0.5, "Ki0": 2.0, "Kd0": 0.01}
    common = {"k_sync": 0.2, "tau_de": 0.01}
    law = FuzzyPidLaw(**k0, **FUZZY, **common)
    schedule = FuzzyPidLaw(**k0, **FUZZY)  # the gain schedule alone
    for omega2, omega1 in rng.uniform(0.0, 40.0, size=(200, 2)):
        step = _step(law, state, 34.9, omega2, omega1)
        gains = schedule.gains(-step.e, -step.de)
        assert step.gains == gains
        _, _, _, kp, ki, kd = gains
        plain = _step(PidLaw(Kp=kp, Ki=ki, Kd=kd, **common), state, 34.9, omega2, omega1)
        assert (step.u, step.e, step.de, step.state) == (plain.u, plain.e, plain.de, plain.state)
        state = step.state


def test_a_slow_joint_falls_on_the_nb_row():
    # Joint II far below the setpoint: d = -e <= -3/q_e, dd = 0 on the first step: row NB,
    # column Z of Table 1 (PM, NM, NB) dominates: more Kp, less Ki (the paper's rule 1).
    law = FuzzyPidLaw(Kp0=1.0, Ki0=1.0, Kd0=1.0, **FUZZY)
    step = _step(law, PidState(), omega_ref=34.9, omega2=0.0, omega1=0.0)
    d_kp, d_ki = step.gains[:2]
    y = fuzzy.infer(-3.0, 0.0)
    assert d_kp == FUZZY["s_Kp"] * y[0] and y[0] > 1.9
    assert d_ki == FUZZY["s_Ki"] * y[1] and y[1] < -1.9


def test_state_round_trips_through_json():
    state = _run([1.0, 3.0, -2.0], Kp=1.0, Ki=2.0, Kd=0.1, tau_de=0.01)[-1].state
    assert PidState.from_sequence(json.loads(json.dumps(state.to_tuple()))) == state
    assert PidState.from_sequence(PidState().to_tuple()) == PidState()
    for bad in ([1.0, 2.0, 3.0], [0.0, math.nan, 0.0, 1.0], [0.0, 0.0, 0.0, 0.5], ["a"] * 4):
        with pytest.raises(ValueError):
            PidState.from_sequence(bad)


def test_validation_names_every_bad_parameter():
    good = {
        "Kp0": -5.0,
        "Ki0": 0.0,
        "Kd0": 1.0,
        "u_max": 24.0,
        "k_sync": 0.0,
        "tau_de": 0.0,
        "q_e": 0.0,
        "q_de": 1.0,
        "s_Kp": -1.0,
        "s_Ki": 2.0,
        "s_Kd": 0.0,
    }
    assert validate_fuzzy_pid_parameters(good) == []
    bad = {
        "Kp0": math.nan,
        "Ki0": "x",
        "u_max": 0.0,
        "k_sync": -1.0,
        "tau_de": -0.1,
        "q_e": -1.0,
        "q_de": math.inf,
        "s_Kd": math.inf,
        "gain": 1.0,
    }
    problems = validate_fuzzy_pid_parameters(bad)
    assert len(problems) == len(bad)
    for name, problem in zip(bad, problems, strict=True):
        assert problem.startswith(name)
    assert validate_parameters({"u_max": math.nan}) == ["u_max = nan: must be finite and > 0"]
    assert validate_parameters({"q_e": 1.0}) == ["q_e: unknown parameter"]  # not a PID one
