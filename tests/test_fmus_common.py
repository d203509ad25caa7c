"""Every FMU checked the same way: validation, metadata, hosts, instances side by side, state."""

from __future__ import annotations

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from flexjoint.build import SPEC_FACTORIES, specs
from flexjoint.cosim.fmi_host import ExtractedFmu

MODELS = list(SPEC_FACTORIES)

# Inputs that make each model do something (SI units).
DRIVE = {
    "FlexibleJointPlant": {"e_a": 22.0},
    "PID": {"omega_ref": 34.906585, "omega2": 33.0, "omega1": 34.0},
    "FuzzyPID": {"omega_ref": 34.906585, "omega2": 33.0, "omega1": 34.0},
    "FlexibleJointLoop": {"omega_ref": 34.906585, "tau_d2": -1e-3},
    "EncoderSpeed": {"theta": 3.0},
}


def outputs_of(model: str) -> list[str]:
    """The output names of a model, from its variable table."""
    return [row.name for row in specs()[model].variables if row.causality == "output"]


def varying_inputs(model: str, k: int) -> dict[str, float]:
    """Inputs that change from step to step, so that the state matters."""
    return {name: value * (1.0 + 0.3 * np.sin(0.05 * k + i))
            for i, (name, value) in enumerate(DRIVE[model].items())}


def trajectory(instance, model, first_step, steps, h=0.005):
    """Drive ``steps`` steps with :func:`varying_inputs`; return the output rows."""
    rows = []
    for k in range(first_step, first_step + steps):
        instance.set(varying_inputs(model, k))
        instance.do_step(h)
        rows.append(instance.get(outputs_of(model)))
    return rows


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_validate_reports_nothing(fmu_dir, model):
    assert validate_fmu(str(fmu_dir / f"{model}.fmu")) == []


@pytest.mark.parametrize("model", MODELS)
def test_every_variable_has_causality_variability_unit_description(fmu_dir, model):
    md = fmpy.read_model_description(str(fmu_dir / f"{model}.fmu"))
    assert {v.name for v in md.modelVariables} == {row.name for row in specs()[model].variables}
    for v in md.modelVariables:
        assert v.causality in ("input", "output", "parameter"), v.name
        assert v.variability in ("continuous", "discrete", "fixed", "tunable"), v.name
        assert v.unit, v.name
        assert v.description, v.name
    assert float(md.defaultExperiment.startTime) == 0.0
    assert float(md.defaultExperiment.stopTime) == 10.0
    assert float(md.defaultExperiment.stepSize) == 0.005
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate


@pytest.mark.parametrize("model", MODELS)
def test_runs_alone_in_fmpy_simulate(fmu_dir, model):
    result = fmpy.simulate_fmu(str(fmu_dir / f"{model}.fmu"), start_values=DRIVE[model],
                               output=outputs_of(model))
    assert result["time"][-1] == pytest.approx(10.0)
    for name in outputs_of(model):
        assert np.all(np.isfinite(result[name])), name


@pytest.mark.parametrize("model", MODELS)
def test_instances_side_by_side_equal_instances_alone(fmu_dir, model):
    with ExtractedFmu(fmu_dir / f"{model}.fmu") as fmu:
        alone = []
        for name in ("a", "b"):
            inst = fmu.instantiate(name)
            inst.initialize()
            alone.append(trajectory(inst, model, 0 if name == "a" else 7, 60))
            inst.free()
        a, b, c = (fmu.instantiate(n) for n in ("a", "b", "c"))
        for inst in (a, b, c):
            inst.initialize()
        together_a, together_b = [], []
        for k in range(60):
            together_a += trajectory(a, model, k, 1)
            together_b += trajectory(b, model, 7 + k, 1)
            trajectory(c, model, 100 + k, 1)
        for inst in (a, b, c):
            inst.free()
    assert together_a == alone[0]
    assert together_b == alone[1]
    assert together_a != together_b


@pytest.mark.parametrize("model", MODELS)
def test_get_set_and_serialized_state_replay_bit_for_bit(fmu_dir, model):
    with ExtractedFmu(fmu_dir / f"{model}.fmu") as fmu:
        inst = fmu.instantiate("replay")
        inst.initialize()
        trajectory(inst, model, 0, 40)
        state = inst.slave.getFMUstate()
        serialized = inst.slave.serializeFMUstate(state)
        saved_time, saved_outputs = inst.time, inst.get(outputs_of(model))
        first = trajectory(inst, model, 40, 80)
        inst.slave.setFMUstate(state)
        inst.time = saved_time
        assert inst.get(outputs_of(model)) == saved_outputs  # outputs restored, not reset
        assert trajectory(inst, model, 40, 80) == first
        inst.slave.setFMUstate(inst.slave.deSerializeFMUstate(serialized))
        inst.time = saved_time
        assert inst.get(outputs_of(model)) == saved_outputs
        assert trajectory(inst, model, 40, 80) == first
        inst.slave.freeFMUstate(state)
        inst.free()


@pytest.mark.parametrize("model", MODELS)
def test_runs_in_libcosim_with_the_same_outputs_as_fmpy(fmu_dir, model):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    path = fmu_dir / f"{model}.fmu"
    md = fmpy.read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    execution = CosimExecution.from_step_size(step_size=5_000_000)  # nanoseconds
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(path), instance_name="m"))
    for name, value in DRIVE[model].items():
        execution.real_initial_value(index, vr[name], value)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    assert execution.step(300)
    names = outputs_of(model)
    theirs = observer.last_real_values(index, [vr[n] for n in names])
    with ExtractedFmu(path) as fmu:
        inst = fmu.instantiate("m")
        inst.initialize(start_values=DRIVE[model])
        for _ in range(300):
            inst.do_step(0.005)
        ours = inst.get(names)
        inst.free()
    assert np.max(np.abs(np.array(theirs) - np.array(ours))) < 1e-12
