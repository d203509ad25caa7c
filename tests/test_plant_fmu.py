"""The plant FMU: model description, accuracy against an independent solution, hosts, state."""

from __future__ import annotations

import math
import zipfile
from xml.etree import ElementTree as ET

import fmpy
import numpy as np
import pytest
from flexjoint.fmu.plant.parameters import DEFAULTS
from fmpy.fmi1 import FMICallException
from scipy.integrate import solve_ivp

from flexjoint.build import build_fmu, specs
from flexjoint.cli.main import main
from flexjoint.cosim.fmi_host import ExtractedFmu

P = {name: par.value for name, par in DEFAULTS.items()}
SPEEDS = ["omega1", "omega2"]
STATES = ["theta1", "omega1", "theta2", "omega2", "i_d"]


def independent_eq10(p: dict[str, float]):
    """Eq. (10) written out apart from the core: x' = A x + B u, C1 term C1*omega1/(J*i_m**2)."""
    j = p["J1"] / p["i_m"] ** 2 + p["J0"] + p["Jr"]  # eq. (1)
    jim2 = j * p["i_m"] ** 2

    def rhs(t, x, e_a, tau):
        th1, w1, th2, w2, i = x
        return [
            w1,
            p["Km"] * i / (j * p["i_m"]) - p["K"] * (th1 - th2) / jim2 - p["C1"] * w1 / jim2,
            w2,
            (p["K"] * (th1 - th2) - p["C2"] * w2 + tau(t)) / p["J2"],
            (e_a - p["R"] * i - p["Ke"] * p["i_m"] * w1) / p["L"],
        ]
    return rhs


def run_fmu(path, start_values, steps, h=0.005, inputs=None):
    """Run one instance for ``steps`` steps; ``inputs(k)`` gives the inputs of step k."""
    with ExtractedFmu(path) as fmu:
        plant = fmu.instantiate("plant")
        plant.initialize(start_values=start_values)
        rows = []
        for k in range(steps):
            if inputs:
                plant.set(inputs(k))
            plant.do_step(h)
            rows.append(plant.get(STATES))
        plant.free()
    return np.array(rows)


def test_linear_response_matches_radau_solution(plant_fmu):
    """22 V, tau_d2 = -1 mN.m from 2 s, f1 = f2 = 0: within 1e-6 rad/s of Radau at rtol 1e-10."""
    h, steps = 0.005, 2000
    result = run_fmu(plant_fmu, {"f1": 0.0, "f2": 0.0, "e_a": 22.0}, steps,
                     inputs=lambda k: {"tau_d2": -1e-3 if k * h >= 2.0 - 1e-12 else 0.0})
    p = {**P, "f1": 0.0, "f2": 0.0}
    rhs = independent_eq10(p)
    times = np.arange(1, steps + 1) * h
    first = solve_ivp(rhs, (0.0, 2.0), np.zeros(5), method="Radau", rtol=1e-10, atol=1e-12,
                      t_eval=times[times <= 2.0 + 1e-12], args=(22.0, lambda t: 0.0))
    second = solve_ivp(rhs, (2.0, 10.0), first.y[:, -1], method="Radau", rtol=1e-10,
                       atol=1e-12, t_eval=times[times > 2.0 + 1e-12],
                       args=(22.0, lambda t: -1e-3))
    reference = np.hstack([first.y, second.y]).T
    assert np.max(np.abs(result[:, 1] - reference[:, 1])) < 1e-6
    assert np.max(np.abs(result[:, 3] - reference[:, 3])) < 1e-6


def test_runs_alone_in_fmpy_simulate(plant_fmu):
    result = fmpy.simulate_fmu(str(plant_fmu), start_values={"e_a": 22.0}, output=SPEEDS,
                               output_interval=0.005)
    assert result["time"][-1] == pytest.approx(10.0)
    ours = run_fmu(plant_fmu, {"e_a": 22.0}, 2000)
    assert np.max(np.abs(result["omega2"][1:] - ours[:, 3])) < 1e-9
    assert 40.0 < result["omega1"][-1] < 50.0


def test_two_instances_with_different_parameters_do_not_interfere(plant_fmu):
    alone_a = run_fmu(plant_fmu, {"e_a": 22.0}, 300)
    alone_b = run_fmu(plant_fmu, {"e_a": 22.0, "K": 0.004, "J2": 3e-5}, 300)
    with ExtractedFmu(plant_fmu) as fmu:
        a, b = fmu.instantiate("a"), fmu.instantiate("b")
        a.initialize(start_values={"e_a": 22.0})
        b.initialize(start_values={"e_a": 22.0, "K": 0.004, "J2": 3e-5})
        rows_a, rows_b = [], []
        for _ in range(300):
            a.do_step(0.005)
            b.do_step(0.005)
            rows_a.append(a.get(STATES))
            rows_b.append(b.get(STATES))
        a.free()
        b.free()
    assert np.array_equal(np.array(rows_a), alone_a)
    assert np.array_equal(np.array(rows_b), alone_b)
    assert not np.allclose(alone_a, alone_b)


def test_runs_in_libcosim_with_the_same_trajectory(plant_fmu):
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    md = fmpy.read_model_description(str(plant_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    execution = CosimExecution.from_step_size(step_size=5_000_000)  # nanoseconds
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(plant_fmu),
                                                      instance_name="plant"))
    execution.real_initial_value(index, vr["e_a"], 22.0)
    observer = CosimObserver.create_time_series()
    execution.add_observer(observer)
    observer.start_time_series(index, vr["omega2"], CosimVariableType.REAL)
    assert execution.step(400)
    _, steps, values = observer.time_series_real_samples(index, vr["omega2"], 1, 400)
    ours = run_fmu(plant_fmu, {"e_a": 22.0}, 400)[:, 3]
    values = np.array(values)
    assert len(values) >= 399
    assert np.max(np.abs(values - ours[np.array(steps) - 1])) < 1e-12


@pytest.mark.parametrize(("name", "value"), [
    ("J0", 0.0), ("Jr", -1e-7), ("J1", 0.0), ("J2", -2e-5), ("L", 0.0), ("R", -1.0),
    ("i_m", 0.0), ("Ke", 0.0), ("Km", -0.02), ("K", -1e-3), ("C1", -1e-4), ("C2", -1e-6),
    ("f1", -0.1), ("f2", -1e-3), ("K", math.nan),
])
def test_impossible_parameter_is_refused_with_a_logged_reason(plant_fmu, name, value):
    with ExtractedFmu(plant_fmu) as fmu:
        plant = fmu.instantiate("plant")
        plant.initialize(start_values={name: value, "e_a": 22.0})
        assert any(name in e and "impossible parameters" in e for e in plant.errors())
        with pytest.raises(FMICallException) as refused:
            plant.do_step(0.005)
        assert refused.value.status == 2  # fmi2Discard (pythonfmu offers no safe fmi2Error)
        plant.free()


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_input_is_refused_and_the_host_goes_on(plant_fmu, value):
    with ExtractedFmu(plant_fmu) as fmu:
        plant = fmu.instantiate("plant")
        plant.initialize()
        plant.set({"e_a": value})
        with pytest.raises(FMICallException) as refused:
            plant.do_step(0.005)
        assert refused.value.status == 2
        assert any("non-finite input e_a" in e for e in plant.errors())
        plant.set({"e_a": 22.0})
        plant.do_step(0.005)  # a good input afterwards is accepted again
        assert plant.get(["omega1"])[0] >= 0.0
        plant.free()


def test_params_file_is_baked_into_the_start_values(tmp_path):
    params = tmp_path / "identified.toml"
    params.write_text("[FlexibleJointPlant]\nK = 0.0021\nf2 = 0.002\n")
    assert main(["build", "--only", "FlexibleJointPlant", "-o", str(tmp_path),
                 "--params", str(params)]) == 0
    path = tmp_path / "FlexibleJointPlant.fmu"
    starts = {v.name: v.start for v in fmpy.read_model_description(str(path)).modelVariables}
    assert float(starts["K"]) == 0.0021
    assert float(starts["f2"]) == 0.002
    assert float(starts["J2"]) == P["J2"]
    with ExtractedFmu(path) as fmu:
        plant = fmu.instantiate("plant")
        assert plant.get(["K"]) == [0.0021]
        plant.free()


@pytest.mark.parametrize(("text", "expected"), [
    ("[FlexibleJointPlant]\nKx = 1.0\n", "[FlexibleJointPlant].Kx: unknown parameter"),
    ("[FlexibleJointPlant]\nJ2 = -1.0\n", "[FlexibleJointPlant].J2"),
    ("[FlexibleJointPlant]\nK = 'stiff'\n", "[FlexibleJointPlant].K: 'stiff' is not a number"),
    ("[Plant]\nK = 1.0\n", "[Plant]: no FMU of that name"),
    ("[FlexibleJointPlant\nK = 1.0\n", "not valid TOML"),
])
def test_bad_params_file_exits_2_naming_the_key(tmp_path, capsys, text, expected):
    params = tmp_path / "bad.toml"
    params.write_text(text)
    assert main(["build", "-o", str(tmp_path / "out"), "--params", str(params)]) == 2
    err = capsys.readouterr().err
    assert expected in err and str(params) in err
    assert not (tmp_path / "out" / "FlexibleJointPlant.fmu").exists()


def test_fmu_code_lives_under_a_unique_package(plant_fmu, tmp_path):
    """Two builds with different start values carry different package names (no collisions)."""
    other = build_fmu(specs()["FlexibleJointPlant"], tmp_path, {"K": 0.002})
    names = []
    for path in (plant_fmu, other):
        with zipfile.ZipFile(path) as archive:
            names.append(archive.read("resources/slavemodule.txt").decode().strip())
            root = ET.fromstring(archive.read("modelDescription.xml"))
            assert root.find("ModelStructure/InitialUnknowns") is not None
    assert names[0] != names[1]
    assert all(n.startswith("FlexibleJointPlant_") for n in names)


def test_run_keeps_an_fmu_built_with_a_parameter_file(tmp_path):
    """ensure_built (used by flexjoint run) must not rebuild a --params build over its values."""
    from flexjoint.build import ensure_built, is_current

    params = tmp_path / "p.toml"
    params.write_text("[FlexibleJointPlant]\nK = 0.002\n")
    assert main(["build", "--only", "FlexibleJointPlant", "-o", str(tmp_path),
                 "--params", str(params)]) == 0
    path = tmp_path / "FlexibleJointPlant.fmu"
    assert is_current(specs()["FlexibleJointPlant"], path)
    before = path.stat().st_mtime_ns
    ensure_built(tmp_path, ["FlexibleJointPlant"])
    assert path.stat().st_mtime_ns == before
    starts = {v.name: v.start for v in fmpy.read_model_description(str(path)).modelVariables}
    assert float(starts["K"]) == 0.002


def test_every_problem_of_a_params_file_is_reported_at_once(tmp_path, capsys):
    params = tmp_path / "bad.toml"
    params.write_text("[FlexibleJointPlant]\nKx = 1.0\nK = 'stiff'\n")
    assert main(["build", "-o", str(tmp_path / "out"), "--params", str(params)]) == 2
    err = capsys.readouterr().err
    assert "[FlexibleJointPlant].Kx: unknown parameter" in err
    assert "[FlexibleJointPlant].K: 'stiff' is not a number" in err
    assert len(err.strip().splitlines()) == 1
