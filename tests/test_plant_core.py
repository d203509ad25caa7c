"""The plant core (plant_src): matrix exponential, step-size invariance, stick-slip friction."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from flexjoint.fmu.plant import core
from flexjoint.fmu.plant.core import PlantIntegrator, build_model, steady_state_voltage
from flexjoint.fmu.plant.expm import expm
from flexjoint.fmu.plant.parameters import DEFAULTS, validate

P = {name: par.value for name, par in DEFAULTS.items()}
BREAKAWAY_V = P["f1"] * P["R"] / (P["Km"] * P["i_m"])


def run(model, voltage, stop_time, h, tau_at=None, sample_every=0.05):
    """Speeds and state sampled every ``sample_every`` s, with an optional -1 mN.m step."""
    plant = PlantIntegrator(model)
    stride = round(sample_every / h)
    samples = []
    for k in range(round(stop_time / h)):
        tau = -1e-3 if tau_at is not None and k * h >= tau_at - 1e-12 else 0.0
        plant.step(voltage, tau, h)
        if (k + 1) % stride == 0:
            samples.append(plant.x)
    return np.array(samples), plant


@pytest.mark.parametrize(
    ("t", "rel"), [(1e-5, 1e-13), (1e-3, 1e-13), (5e-3, 1e-13), (0.05, 1e-13), (1.0, 1e-11)]
)
def test_expm_matches_scipy_on_plant_matrices(t, rel):
    """Over the communication steps to machine precision; over 1 s (norm ~1e4) to 1e-11."""
    model = build_model()
    augmented = np.zeros((9, 9))
    augmented[:5, :5] = model.a * t
    augmented[:5, 5:] = model.b * t
    reference = scipy.linalg.expm(augmented)
    assert np.max(np.abs(expm(augmented) - reference)) <= rel * np.max(np.abs(reference))


def test_expm_matches_scipy_on_random_matrices():
    rng = np.random.default_rng(7)
    for scale in (1e-3, 1.0, 30.0):
        m = rng.normal(size=(6, 6)) * scale
        reference = scipy.linalg.expm(m)
        assert np.allclose(expm(m), reference, rtol=1e-12, atol=1e-14 * np.abs(reference).max())


def test_c1_term_uses_corrected_scaling():
    """docs/model.md: the viscous term of joint I is C1*omega1/(J*i_m**2), not /(J*i_m)."""
    model = build_model()
    j = P["J1"] / P["i_m"] ** 2 + P["J0"] + P["Jr"]  # eq. (1)
    assert model.a[1, 1] == pytest.approx(-P["C1"] / (j * P["i_m"] ** 2), rel=1e-14)
    assert model.a[1, 4] == pytest.approx(P["Km"] / (j * P["i_m"]), rel=1e-14)


def test_trajectory_does_not_depend_on_the_communication_step():
    """With friction and a load step: the same speeds at common points for 1e-5 .. 0.05 s."""
    model = build_model()
    reference, _ = run(model, 22.0, 3.0, 1e-4, tau_at=2.0)
    for h in (1e-3, 5e-3, 0.05):
        samples, _ = run(model, 22.0, 3.0, h, tau_at=2.0)
        assert np.max(np.abs(samples[:, [1, 3]] - reference[:, [1, 3]])) < 1e-6, h
    fine, _ = run(model, 22.0, 1.0, 1e-5)
    assert np.max(np.abs(fine[:, [1, 3]] - reference[:20, [1, 3]])) < 1e-6


def test_joint_stays_exactly_at_rest_below_breakaway():
    samples, plant = run(build_model(), 0.99 * BREAKAWAY_V, 2.0, 0.005)
    assert np.all(samples[:, :4] == 0.0)
    assert plant.modes == [0, 0]
    assert samples[-1, 4] == pytest.approx(0.99 * BREAKAWAY_V / P["R"], rel=1e-9)


def test_joint_starts_just_above_breakaway():
    samples, plant = run(build_model(), 1.01 * BREAKAWAY_V, 2.0, 0.005)
    assert samples[-1, 1] > 0.0
    assert plant.modes[0] == 1


def test_speed_settles_to_the_force_balance():
    """Steady sliding: Km*i_m*(e_a - Ke*i_m*w)/R = (C1 + C2)*w + f1 + f2."""
    voltage = 22.0
    drive = P["Km"] * P["i_m"] / P["R"]
    omega = (drive * voltage - P["f1"] - P["f2"]) / (drive * P["Ke"] * P["i_m"] + P["C1"] + P["C2"])
    samples, _ = run(build_model(), voltage, 100.0, 0.05)
    assert samples[-1, 1] == pytest.approx(omega, rel=1e-4)
    assert samples[-1, 3] == pytest.approx(omega, rel=1e-4)


def test_steady_state_voltage_gives_the_target_speed():
    target = 34.906585  # 2000 deg/s
    voltage = steady_state_voltage(None, target)
    samples, _ = run(build_model(), voltage, 100.0, 0.05)
    assert samples[-1, 3] == pytest.approx(target, rel=1e-4)


def test_a_sliding_joint_that_stops_sticks_without_chatter():
    model = build_model()
    plant = PlantIntegrator(model)
    for _ in range(400):
        plant.step(22.0, 0.0, 0.005)
    speeds = []
    for _ in range(2000):  # voltage off: both joints coast down and stop
        plant.step(0.0, 0.0, 0.005)
        speeds.append(plant.x[[1, 3]])
    speeds = np.array(speeds)
    for j in (0, 1):
        stopped = np.flatnonzero(speeds[:, j] == 0.0)
        assert stopped.size, f"joint {j + 1} never stopped"
        assert np.all(speeds[stopped[0] :, j] == 0.0), f"joint {j + 1} chatters after stopping"
    assert plant.modes == [0, 0]


def test_a_secant_root_on_an_end_of_the_bracket_is_nudged_inside_it():
    """The root finding's estimate when the end ``lo`` sits at the crossing (its guard zero to
    rounding, so the secant's root rounds onto ``lo``): half the tolerance inside ``lo``,
    which closes the bracket; without a nudge left, the midpoint; equal guards, the
    midpoint; a secant root inside, kept."""
    lo, hi = 0.003177980309050704, 0.0031779803090628265
    margin = 0.5 * core._ROOT_TOL
    assert core.illinois_estimate(lo, hi, 8.9e-16, -1.2e-10) == (lo + margin, True)
    assert core.illinois_estimate(lo, hi, 1.2e-10, -8.9e-16) == (hi - margin, True)
    assert core.illinois_estimate(lo, hi, 8.9e-16, -1.2e-10, False) == (lo + 0.5 * (hi - lo),
                                                                         False)
    assert core.illinois_estimate(lo, hi, -1e-3, -1e-3) == (lo + 0.5 * (hi - lo), False)
    c, nudged = core.illinois_estimate(0.0, 1e-3, 1.0, -3.0)
    assert (c, nudged) == (1e-3 - (-3.0) * 1e-3 / (-3.0 - 1.0), False)


def test_every_event_of_a_chattering_loop_is_located_in_a_dozen_iterations(monkeypatch):
    """A PID whose command chatters between the limits (joint I stops and reverses almost
    every step): every bracket closes to the tolerance within 12 estimates (the midpoint's
    halving from a scan interval would take about 40)."""
    from flexjoint.fmu.loop.closed_loop import ClosedLoop
    from flexjoint.studies.tuning import simulate_loop

    counts, estimates = [], [0]
    estimate, bisect = core.illinois_estimate, PlantIntegrator._bisect

    def counted_estimate(*args):
        estimates[0] += 1
        return estimate(*args)

    def counted_bisect(self, lo, hi, *rest):
        estimates[0] = 0
        end = bisect(self, lo, hi, *rest)
        counts.append(estimates[0])
        return end

    monkeypatch.setattr(core, "illinois_estimate", counted_estimate)
    monkeypatch.setattr(PlantIntegrator, "_bisect", counted_bisect)
    chatter = {"u_max": 24.0, "Kp0": 3.396, "Ki0": 4.576, "Kd0": 0.131, "k_sync": 4.121,
               "tau_de": 0.001}
    simulate_loop(ClosedLoop("PID", chatter, {}), np.radians(2000.0), 3.0, 0.005,
                  ((2.0, -1e-3),), None)
    assert len(counts) > 100
    assert max(counts) <= 12


def test_linear_without_friction_matches_its_own_matrix_exponential():
    """f1 = f2 = 0 leaves eq. (10): one step equals expm of the augmented system."""
    model = build_model({"f1": 0.0, "f2": 0.0})
    plant = PlantIntegrator(model)
    x0 = np.array([0.1, 2.0, -0.3, 1.0, 0.5])
    plant.load_state(list(x0))
    plant.step(12.0, 1e-4, 0.02)
    augmented = np.zeros((9, 9))
    augmented[:5, :] = np.hstack([model.a, model.b]) * 0.02
    expected = scipy.linalg.expm(augmented)[:5] @ np.concatenate([x0, [12.0, 1e-4, 0, 0]])
    assert np.allclose(plant.x, expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", ["J0", "Jr", "J1", "J2", "i_m", "R", "L", "Ke", "Km"])
def test_validate_refuses_non_positive(name):
    assert any(name in p for p in validate({name: 0.0}))
    assert any(name in p for p in validate({name: -1.0}))


@pytest.mark.parametrize("name", ["K", "C1", "C2", "f1", "f2"])
def test_validate_refuses_negative_but_accepts_zero(name):
    assert validate({name: 0.0}) == []
    assert any(name in p for p in validate({name: -1e-9}))


def test_validate_refuses_non_finite_and_unknown():
    assert validate({"K": float("nan")})
    assert validate({"R": float("inf")})
    assert validate({"Q": 1.0})
