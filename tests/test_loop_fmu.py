"""The loop FMU ``FlexibleJointLoop`` against the two FMUs it replaces, in fmpy and in libcosim."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from flexjoint.cosim.fmi_host import ExtractedFmu

REF = math.radians(2000.0)
H = 0.005
STEPS = 400
TAU_AT = 1.0  # s: the load step of -1 mN.m on joint II
PLANT_OUT = ["theta1", "omega1", "theta2", "omega2", "i_d"]
CONTROLLER_OUT = ["e_a", "Kp", "Ki", "Kd", "dKp", "dKi", "dKd"]
OUTPUTS = PLANT_OUT + CONTROLLER_OUT


def tau_d2(k: int, h: float = H) -> float:
    """The disturbance held over step ``k``."""
    return -1e-3 if k * h >= TAU_AT - 1e-12 else 0.0


def two_fmu_loop(fmu_dir, steps: int = STEPS, retune: tuple[int, str, float] | None = None
                 ) -> np.ndarray:
    """FuzzyPID FMU then plant FMU each step (gauss-seidel); the outputs after each step."""
    with ExtractedFmu(fmu_dir / "FuzzyPID.fmu") as cfmu, \
            ExtractedFmu(fmu_dir / "FlexibleJointPlant.fmu") as pfmu:
        ctrl, plant = cfmu.instantiate("controller"), pfmu.instantiate("plant")
        ctrl.initialize(start_values={"omega_ref": REF})
        plant.initialize()
        rows = []
        for k in range(steps):
            if retune and k == retune[0]:
                ctrl.set({retune[1]: retune[2]})
            omega1, omega2 = plant.get(["omega1", "omega2"])
            ctrl.set({"omega2": omega2, "omega1": omega1})
            ctrl.do_step(H)
            plant.set({"e_a": ctrl.get(["e_a"])[0], "tau_d2": tau_d2(k)})
            plant.do_step(H)
            rows.append(plant.get(PLANT_OUT) + ctrl.get(CONTROLLER_OUT))
        ctrl.free()
        plant.free()
    return np.array(rows)


def loop_fmu_run(fmu_dir, steps: int = STEPS, h: float = H,
                 retune: tuple[int, str, float] | None = None) -> np.ndarray:
    """The loop FMU through fmpy at communication step ``h``; the outputs after each step."""
    with ExtractedFmu(fmu_dir / "FlexibleJointLoop.fmu") as fmu:
        inst = fmu.instantiate("loop")
        inst.initialize(start_values={"omega_ref": REF})
        rows = []
        for k in range(steps):
            if retune and k == retune[0]:
                inst.set({retune[1]: retune[2]})
            inst.set({"tau_d2": tau_d2(k, h)})
            inst.do_step(h)
            rows.append(inst.get(OUTPUTS))
        assert inst.errors() == []
        inst.free()
    return np.array(rows)


@pytest.fixture(scope="module")
def reference(fmu_dir) -> np.ndarray:
    """The two-FMU gauss-seidel run."""
    return two_fmu_loop(fmu_dir)


def test_loop_fmu_in_fmpy_equals_the_two_fmus_in_gauss_seidel_order(fmu_dir, reference):
    ours = loop_fmu_run(fmu_dir)
    assert np.max(np.abs(ours - reference)) < 1e-12
    assert np.ptp(reference[:, OUTPUTS.index("omega2")]) > 30.0  # it did move
    assert np.any(reference[:, OUTPUTS.index("dKp")] != 0.0)  # and the fuzzy part acted


def test_loop_fmu_in_libcosim_equals_the_two_fmus_in_gauss_seidel_order(fmu_dir, reference):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    path = fmu_dir / "FlexibleJointLoop.fmu"
    with ExtractedFmu(path) as fmu:
        vr = {name: fmu.value_reference(name) for name in OUTPUTS + ["omega_ref", "tau_d2"]}
    execution = CosimExecution.from_step_size(step_size=5_000_000)  # nanoseconds
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(path), instance_name="loop"))
    execution.real_initial_value(index, vr["omega_ref"], REF)
    observer, override = CosimObserver.create_last_value(), CosimManipulator.create_override()
    execution.add_observer(observer)
    execution.add_manipulator(override)
    rows = []
    for k in range(STEPS):
        override.slave_real_values(index, [vr["tau_d2"]], [tau_d2(k)])
        assert execution.step()
        rows.append(observer.last_real_values(index, [vr[n] for n in OUTPUTS]))
    assert np.max(np.abs(np.array(rows) - reference)) < 1e-12


def test_a_step_of_two_control_periods_is_two_periods(fmu_dir, reference):
    twice = loop_fmu_run(fmu_dir, steps=STEPS // 2, h=2 * H)
    assert np.max(np.abs(twice - reference[1::2])) < 1e-12


def test_retuning_acts_like_retuning_the_controller_fmu(fmu_dir):
    change = (150, "Kp0", 0.4)
    ours, theirs = loop_fmu_run(fmu_dir, retune=change), two_fmu_loop(fmu_dir, retune=change)
    assert np.max(np.abs(ours - theirs)) < 1e-12
    assert np.max(np.abs(ours - loop_fmu_run(fmu_dir))) > 1e-3  # and it did change the run


def test_a_step_that_is_no_whole_number_of_periods_is_refused_with_a_reason(fmu_dir):
    with ExtractedFmu(fmu_dir / "FlexibleJointLoop.fmu") as fmu:
        inst = fmu.instantiate("odd")
        inst.initialize(start_values={"omega_ref": REF})
        with pytest.raises(FMICallException):
            inst.do_step(0.0075)
        assert any("whole multiple of control_period" in e for e in inst.errors())
        inst.time = 0.0
        inst.do_step(0.01)  # a good step is still accepted
        assert inst.get(["i_d"])[0] > 0.0
        inst.free()


@pytest.mark.parametrize(("name", "value"), [("J2", 0.0), ("u_max", -1.0),
                                             ("control_period", 0.0)])
def test_impossible_parameters_of_either_part_refuse_every_step(fmu_dir, name, value):
    with ExtractedFmu(fmu_dir / "FlexibleJointLoop.fmu") as fmu:
        inst = fmu.instantiate("bad")
        inst.initialize(start_values={name: value})
        with pytest.raises(FMICallException):
            inst.do_step(H)
        assert any(name in e for e in inst.errors())
        inst.free()


def test_a_parameter_file_for_the_plant_and_the_controller_feeds_the_loop(tmp_path):
    from flexjoint.cli.main import main

    params = tmp_path / "p.toml"
    params.write_text("[FlexibleJointPlant]\nK = 0.002\n[FuzzyPID]\nKp0 = 2.5\nq_e = 0.2\n"
                      "[FlexibleJointLoop]\nq_e = 0.3\n")
    assert main(["build", "--only", "FlexibleJointLoop", "-o", str(tmp_path),
                 "--params", str(params)]) == 0
    with ExtractedFmu(tmp_path / "FlexibleJointLoop.fmu") as fmu:
        inst = fmu.instantiate("baked")
        assert inst.get(["K", "Kp0", "q_e"]) == [0.002, 2.5, 0.3]  # the loop's own table wins
        inst.free()
