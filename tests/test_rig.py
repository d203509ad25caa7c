"""The simulated rig of Fig. 10: the loop with encoder sensing, run by our master and by libcosim.

scenarios/fig10_rig.toml puts two EncoderSpeed FMUs between the plant and the controller;
fig10_rig_disturbance.toml adds Fig. 9a's load step.  The controller sees the estimate from
the counts up to the start of each step (no further delay), both scenarios meet their
requirements, and libcosim runs each run's SSP export (its load step from the libcosim
scenario file beside the archive) as our master does in Jacobi order.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from flexjoint.cli.main import main
from flexjoint.cosim.master import Master
from flexjoint.fmu.encoder.core import speed_estimates
from flexjoint.interop.ssp import events_path
from flexjoint.scenarios.runner import experiment_for, prepare

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "scenarios" / "fig10_rig.toml"
DISTURBANCE = ROOT / "scenarios" / "fig10_rig_disturbance.toml"


def experiment(path: Path, fmu_dir: Path, run_name: str, **changes: object):
    """The master's experiment of one run of a scenario file."""
    scenario, infos = prepare([path], fmu_dir)[0]
    run = next(r for r in scenario.runs if r.name == run_name)
    return dataclasses.replace(experiment_for(scenario, run, infos[run.name]), **changes)


@pytest.mark.parametrize("run", ["fuzzy_pid", "pid"])
def test_the_controller_sees_the_encoders_estimate_from_the_counts_up_to_each_step(
        fmu_dir, run):
    """Over [t_k, t_k+1) the controller's inputs are the core's estimates from the angles
    up to t_k, bit for bit: the encoders step before it and add no delay of their own."""
    e = experiment(RIG, fmu_dir, run, stop_time=1.0, record=[
        "plant.theta1", "plant.theta2", "controller.omega1", "controller.omega2", "enc2.omega",
        "plant.omega2"])
    with Master() as master:
        rows = master.simulate(e)
    offsets = e.parameters["enc1.offset"], e.parameters["enc2.offset"]
    for joint, gear, offset in (("1", 19.0, offsets[0]), ("2", 1.0, offsets[1])):
        estimate = speed_estimates(rows[f"plant.theta{joint}"], 4000, gear, 4, offset, e.step_size)
        assert rows[f"controller.omega{joint}"][1:].tolist() == estimate[:-1].tolist()
    assert rows["enc2.omega"].tolist() == rows["controller.omega2"].tolist()
    late = rows["time"] > 0.6  # at speed, the estimate is within a count per step of the truth
    assert np.max(np.abs(rows["enc2.omega"] - rows["plant.omega2"])[late]) < 0.5


def test_both_rig_scenarios_meet_their_requirements(fmu_dir, tmp_path, capsys):
    """flexjoint test: both controllers settle within the paper's 0.5 s on the rig and
    recover from the load step within Fig. 9a's times; the voltage stays within 24 V; the
    runs' CSVs hold the true and the measured speeds, and the metrics the spring's twist and
    the effort, which the quantised speeds make busy (over 1 V; 0.33 V on the true speeds)."""
    status = main(["test", str(RIG), str(DISTURBANCE), "-o", str(tmp_path), "--fmu-dir",
                   str(fmu_dir)])
    out = capsys.readouterr().out
    assert status == 0, out
    assert "10 checks: 10 passed, 0 failed" in out
    metrics = json.loads((tmp_path / "fig10_rig" / "metrics.json").read_text())["runs"]
    assert metrics["fuzzy_pid"]["paper"] == {"settling_time_s": 0.5}
    for run in ("fuzzy_pid", "pid"):
        header = (tmp_path / "fig10_rig" / f"{run}.csv").read_text().splitlines()[0]
        for column in ("plant.omega1", "plant.omega2", "enc1.omega", "enc2.omega"):
            assert f'"{column}"' in header
        assert 3000.0 < metrics[run]["twist_peak_mrad"] < 5000.0
        assert 1.0 < metrics[run]["effort_rms_v"] < 2.0


@pytest.mark.parametrize("path", [RIG, DISTURBANCE], ids=lambda path: path.stem)
@pytest.mark.parametrize("run", ["fuzzy_pid", "pid"])
def test_libcosim_runs_the_rig_export_as_our_master_in_jacobi_order(
        fmu_dir, tmp_path, capsys, path, run):
    """export-ssp of the four-FMU rig; libcosim steps it (with the load step from the
    scenario file beside the archive) and gives our Jacobi master's speeds to 1e-9 rad/s."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver

    archive = tmp_path / f"{path.stem}_{run}.ssp"
    assert main(["export-ssp", str(path), "--run", run, "-o", str(archive), "--fmu-dir",
                 str(fmu_dir)]) == 0
    written = capsys.readouterr().out
    has_events = path == DISTURBANCE
    assert events_path(archive).exists() == has_events
    assert ("events.json" in written) == has_events
    e = experiment(path, fmu_dir, run, ordering="jacobi")
    steps = e.step_count()
    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(str(archive))
    if has_events:
        manager = CosimManipulator.create_scenario_manager()
        execution.add_manipulator(manager)
        assert execution.load_scenario(manager, str(events_path(archive)))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    names = [("plant", "omega2"), ("enc2", "omega"), ("enc1", "omega")]
    slaves = {i: execution.slave_index_from_instance_name(i) for i, _ in names}
    refs = {(i, v): {s.name.decode(): s.reference for s in execution.slave_variables(slaves[i])}[v]
            for i, v in names}
    theirs = np.zeros((steps, len(names)))
    for k in range(steps):
        assert execution.step()
        theirs[k] = [observer.last_real_values(slaves[i], [refs[(i, v)]])[0] for i, v in names]
    with Master() as master:
        rows = master.simulate(dataclasses.replace(e, record=[f"{i}.{v}" for i, v in names]))
    ours = np.column_stack([rows[f"{i}.{v}"][1:] for i, v in names])
    assert np.max(np.abs(theirs - ours)) < 1e-9
    assert np.ptp(ours[:, 0]) > 30.0
    if has_events:  # the load step shows: joint II slows after 2 s
        after = slice(round(2.0 / e.step_size), round(2.3 / e.step_size))
        assert np.min(ours[after, 0]) < np.radians(2000.0) * 0.97
