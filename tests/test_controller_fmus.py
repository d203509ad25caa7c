"""The controller FMUs PID and FuzzyPID: outputs against the cores' definitions, limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from flexjoint.fmu.controller.fuzzy import infer
from flexjoint.fmu.controller.variables import FUZZY_DEFAULTS
from fmpy.fmi1 import FMICallException

from flexjoint.cosim.fmi_host import ExtractedFmu

H = 0.005
GAINS = ["dKp", "dKi", "dKd", "Kp", "Ki", "Kd"]


def instance_factory(path):
    """Yield a function that makes initialized instances of ``path``; free them afterwards."""
    with ExtractedFmu(path) as fmu:
        made = []

        def make(**start):
            inst = fmu.instantiate(f"instance{len(made)}")
            inst.initialize(start_values=start)
            made.append(inst)
            return inst
        yield make
        for inst in made:
            inst.free()


@pytest.fixture()
def fuzzy(fmu_dir):
    """Initialized FuzzyPID instances, made with the start values given."""
    yield from instance_factory(fmu_dir / "FuzzyPID.fmu")


@pytest.fixture()
def pid(fmu_dir):
    """Initialized PID instances, made with the start values given."""
    yield from instance_factory(fmu_dir / "PID.fmu")


def test_fuzzy_increments_are_the_scaled_engine_outputs(fuzzy):
    params = {"q_e": 0.2, "q_de": 0.003, "s_Kp": 0.7, "s_Ki": -3.0, "s_Kd": 0.01, "tau_de": 0.0,
              "Kp0": 0.5, "Ki0": 2.0, "Kd0": 0.001}
    inst = fuzzy(**params)
    rng = np.random.default_rng(3)
    e_prev = None
    for _ in range(200):
        omega_ref, omega2 = rng.uniform(-40, 40, size=2)
        inst.set({"omega_ref": omega_ref, "omega2": omega2, "omega1": omega2})
        inst.do_step(H)
        e = omega_ref - omega2
        de = 0.0 if e_prev is None else (e - e_prev) / H
        e_prev = e
        y = infer(params["q_e"] * -e, params["q_de"] * -de)
        expected = [params["s_Kp"] * y[0], params["s_Ki"] * y[1], params["s_Kd"] * y[2]]
        expected += [max(0.0, params[k] + d) for k, d in zip(("Kp0", "Ki0", "Kd0"), expected)]
        assert inst.get(GAINS) == pytest.approx(expected, rel=1e-12, abs=1e-15)


def test_pid_with_only_kp_is_a_clipped_proportional_controller(pid):
    inst = pid(Kp0=0.8, Ki0=0.0, Kd0=0.0, k_sync=0.0, u_max=24.0)
    for omega_ref, omega2 in [(10.0, 2.0), (40.0, 0.0), (-50.0, 1.0), (3.0, 3.5)]:
        inst.set({"omega_ref": omega_ref, "omega2": omega2, "omega1": 0.0})
        inst.do_step(H)
        expected = max(-24.0, min(24.0, 0.8 * (omega_ref - omega2)))
        assert inst.get(["e_a"]) == [expected]
        assert inst.get(["Kp", "Ki", "Kd"]) == [0.8, 0.0, 0.0]


@pytest.mark.parametrize("model", ["PID", "FuzzyPID"])
def test_output_never_leaves_the_voltage_limit(pid, fuzzy, model):
    inst = (pid if model == "PID" else fuzzy)(u_max=7.5, Kp0=3.0, Ki0=50.0, Kd0=0.05)
    rng = np.random.default_rng(11)
    for _ in range(500):
        inst.set(dict(zip(("omega_ref", "omega2", "omega1"), rng.normal(0, 60, size=3))))
        inst.do_step(H)
        assert abs(inst.get(["e_a"])[0]) <= 7.5


@pytest.mark.parametrize("model", ["PID", "FuzzyPID"])
def test_integrator_has_not_wound_up_after_a_long_saturation(pid, fuzzy, model):
    """10 s pinned at +u_max with e = 50, then e = -5.  Anti-windup held the integral at
    I = u_max - Kp*50 = 19 V, so u = -Kp*5 + I - k*Ki*5*h turns negative after
    (19 - 0.5) / (4*5*0.005) = 185 steps; a wound-up integral (Ki*50*10 s = 2000 V) would
    need 20,000.  (FuzzyPID with zero scale factors: its gains stay K0.)"""
    start = {"Kp0": 0.1, "Ki0": 4.0, "Kd0": 0.0, "k_sync": 0.0}
    if model == "FuzzyPID":
        start.update(s_Kp=0.0, s_Ki=0.0, s_Kd=0.0)
    inst = (pid if model == "PID" else fuzzy)(**start)
    inst.set({"omega_ref": 50.0, "omega2": 0.0, "omega1": 0.0})
    for _ in range(2000):
        inst.do_step(H)
    assert inst.get(["e_a"]) == [24.0]
    inst.set({"omega_ref": 0.0, "omega2": 5.0, "omega1": 5.0})
    commands = []
    for _ in range(400):
        inst.do_step(H)
        commands.append(inst.get(["e_a"])[0])
    first_negative = next(k for k, u in enumerate(commands, start=1) if u < 0.0)
    assert 185 <= first_negative <= 186  # 185 when rounding puts u = 0 just below zero


@pytest.mark.parametrize(("model", "name", "value"), [
    ("PID", "u_max", 0.0), ("PID", "u_max", -24.0), ("PID", "tau_de", -0.01),
    ("PID", "k_sync", -1.0), ("PID", "Kp0", math.inf),
    ("FuzzyPID", "u_max", 0.0), ("FuzzyPID", "q_e", -0.1), ("FuzzyPID", "q_de", -1e-3),
    ("FuzzyPID", "tau_de", -1.0), ("FuzzyPID", "s_Kp", math.nan),
])
def test_impossible_parameter_is_refused_with_a_logged_reason(pid, fuzzy, model, name, value):
    inst = (pid if model == "PID" else fuzzy)(**{name: value})
    assert any(name in e and "impossible parameters" in e for e in inst.errors())
    with pytest.raises(FMICallException) as refused:
        inst.do_step(H)
    assert refused.value.status == 2  # fmi2Discard: pythonfmu offers no safe fmi2Error


@pytest.mark.parametrize("name", ["omega_ref", "omega2", "omega1"])
def test_non_finite_input_is_refused(fuzzy, name):
    inst = fuzzy()
    inst.set({name: math.nan})
    with pytest.raises(FMICallException) as refused:
        inst.do_step(H)
    assert refused.value.status == 2
    assert any(f"non-finite input {name}" in e for e in inst.errors())


def test_retuning_during_the_run_takes_effect_and_bad_values_are_refused(pid):
    inst = pid(Kp0=1.0, Ki0=0.0, Kd0=0.0, k_sync=0.0)
    inst.set({"omega_ref": 5.0, "omega2": 0.0, "omega1": 0.0})
    inst.do_step(H)
    assert inst.get(["e_a"]) == [5.0]
    inst.set({"Kp0": 2.0})
    inst.do_step(H)
    assert inst.get(["e_a"]) == [10.0]
    inst.set({"u_max": -1.0})
    assert any("u_max = -1.0 refused" in e for e in inst.errors())
    inst.do_step(H)
    assert inst.get(["u_max", "e_a"]) == [24.0, 10.0]


def test_shipped_defaults_are_the_tuned_values(fmu_dir):
    with ExtractedFmu(fmu_dir / "FuzzyPID.fmu") as fmu:
        inst = fmu.instantiate("defaults")
        names = list(FUZZY_DEFAULTS)
        assert inst.get(names) == [FUZZY_DEFAULTS[n] for n in names]
        inst.free()
