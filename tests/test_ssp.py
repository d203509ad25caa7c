"""SSP export: the archive validates against SSP 1.0 and libcosim runs it like our Jacobi master."""

from __future__ import annotations

import dataclasses
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest

from flexjoint.cli.main import main
from flexjoint.cosim.master import Master
from flexjoint.interop.ssp import NAMESPACES, SSD_NAME
from flexjoint.scenarios.runner import experiment_for, prepare

SCHEMA = Path(fmpy.__file__).parent / "ssp" / "schema" / "SystemStructureDescription.xsd"
STEPS = 400
SCENARIO = """
name = "ssp_loop"
stop_time = 2.0
step_size = 0.005
[fmus]
controller = "FuzzyPID"
plant = "FlexibleJointPlant"
[connections]
plant.e_a = "controller.e_a"
controller.omega2 = "plant.omega2"
controller.omega1 = "plant.omega1"
[parameters]
plant.K = 0.0021
controller.Kp0 = 0.8
[inputs]
plant.tau_d2 = -2.0e-4
[setpoint]
input = "controller.omega_ref"
value = 1500.0
unit = "deg/s"
"""
NOISE = """
[[events]]
type = "noise"
input = "controller.omega2"
start = 1.0
psd = 0.4
unit = "(deg/s)^2/Hz"
seed = 1
"""


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A closed loop with parameter overrides and held inputs, 2 s."""
    path = tmp_path_factory.mktemp("ssp") / "ssp_loop.toml"
    path.write_text(SCENARIO)
    return path


@pytest.fixture(scope="module")
def archive(scenario_file: Path, fmu_dir: Path) -> Path:
    """``flexjoint export-ssp`` of the scenario."""
    target = scenario_file.with_name("system.ssp")
    assert main(["export-ssp", str(scenario_file), "-o", str(target),
                 "--fmu-dir", str(fmu_dir)]) == 0
    return target


def master_run(scenario_file: Path, fmu_dir: Path, ordering: str) -> np.ndarray:
    """Joint II speed after each step, from our master."""
    scenario, infos = prepare([scenario_file], fmu_dir)[0]
    run = scenario.runs[0]
    experiment = experiment_for(scenario, run, infos[run.name], ordering=ordering)
    with Master() as master:
        rows = master.simulate(dataclasses.replace(experiment, record=["plant.omega2"]))
    return rows["plant.omega2"][1:]


def test_the_ssd_validates_against_the_ssp_1_0_schema_that_fmpy_ships(archive):
    from lxml import etree

    with zipfile.ZipFile(archive) as zf:
        names = set(zf.namelist())
        ssd = etree.fromstring(zf.read(SSD_NAME))
    assert names == {SSD_NAME, "resources/FuzzyPID.fmu", "resources/FlexibleJointPlant.fmu"}
    schema = etree.XMLSchema(file=str(SCHEMA))
    assert schema.validate(ssd), schema.error_log
    ns = NAMESPACES
    step = ssd.find("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation/osp:Algorithm/"
                    "osp:FixedStepAlgorithm", ns)
    assert step.get("baseStepSize") == "0.005"
    bound = {p.get("name"): float(p[0].get("value")) for p in ssd.iterfind(".//ssv:Parameter", ns)}
    assert bound["K"] == 0.0021 and bound["Kp0"] == 0.8 and bound["tau_d2"] == -2.0e-4
    assert len(ssd.findall(".//ssd:Connection", ns)) == 3


def test_libcosim_runs_the_archive_as_our_master_in_jacobi_order(archive, scenario_file, fmu_dir):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(str(archive))
    plant = execution.slave_index_from_instance_name("plant")
    ref = {v.name.decode(): v.reference for v in execution.slave_variables(plant)}["omega2"]
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    theirs = []
    for _ in range(STEPS):
        assert execution.step()
        theirs.append(observer.last_real_values(plant, [ref])[0])
    jacobi = master_run(scenario_file, fmu_dir, "jacobi")
    assert np.max(np.abs(np.array(theirs) - jacobi)) < 1e-9
    assert np.ptp(jacobi) > 20.0
    gauss_seidel = master_run(scenario_file, fmu_dir, "gauss-seidel")
    assert np.max(np.abs(np.array(theirs) - gauss_seidel)) > 1e-3  # the ordering shows


def test_a_scenario_with_noise_cannot_be_exported(scenario_file, fmu_dir, capsys):
    noisy = scenario_file.with_name("noisy.toml")
    noisy.write_text(SCENARIO + NOISE)
    target = noisy.with_name("noisy.ssp")
    assert main(["export-ssp", str(noisy), "-o", str(target), "--fmu-dir", str(fmu_dir)]) == 2
    err = capsys.readouterr().err
    assert "noisy.toml" in err and "noise on controller.omega2" in err and "SSP" in err
    assert not target.exists()
    assert not list(noisy.parent.glob(".*partial"))


def test_a_scenario_of_several_runs_needs_run(fmu_dir, tmp_path, capsys):
    target = tmp_path / "x.ssp"
    assert main(["export-ssp", "scenarios/fig8_step.toml", "-o", str(target),
                 "--fmu-dir", str(fmu_dir)]) == 2
    assert "several runs (fuzzy_pid, pid, open_loop); name the one to export" in \
        capsys.readouterr().err
    assert main(["export-ssp", "scenarios/fig8_step.toml", "--run", "nope", "-o", str(target),
                 "--fmu-dir", str(fmu_dir)]) == 2
    assert "no run 'nope'" in capsys.readouterr().err
    assert not target.exists()


def test_fmpy_ssp_cannot_run_a_system_with_an_unconnected_input(archive):
    """fmpy 0.3's simulate_ssp needs every input connected (docs/interop.md says why it fails)."""
    from fmpy.ssp.simulation import simulate_ssp

    with pytest.raises(UnboundLocalError):
        simulate_ssp(str(archive), stop_time=0.01, step_size=0.005)


def test_a_broken_fmu_is_named_and_nothing_is_written(tmp_path, fmu_dir, capsys):
    (tmp_path / "broken.fmu").write_text("not a zip archive")
    scenario = tmp_path / "broken.toml"
    scenario.write_text(SCENARIO.replace('plant = "FlexibleJointPlant"', 'plant = "broken.fmu"'))
    target = tmp_path / "broken.ssp"
    assert main(["export-ssp", str(scenario), "-o", str(target), "--fmu-dir", str(fmu_dir)]) == 2
    err = capsys.readouterr().err
    assert "broken.toml" in err and "broken.fmu" in err
    assert not target.exists()
