"""The paper's closed-loop scenarios (Figs. 8, 9a, 9b) through ``flexjoint run``.

Two kinds of test: the wiring (the master's fuzzy-PID run equals the plant and controller
cores coupled by hand in the same Gauss-Seidel order: an independent loop), and the goals
of the paper's comparison with the shipped controller defaults (bounds, not snapshots; ``slow``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from flexjoint.fmu.controller.fuzzy_pid import FuzzyPidLaw
from flexjoint.fmu.controller.pid import PidState
from flexjoint.fmu.controller.variables import FUZZY_DEFAULTS
from flexjoint.fmu.plant.core import PlantIntegrator, build_model
from fmpy.util import read_csv

from flexjoint.cli.main import main
from flexjoint.cosim.master import Master
from flexjoint.scenarios.runner import experiment_for, prepare, run_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
OMEGA_REF = math.radians(2000.0)


def hand_coupled_fuzzy_loop(steps: int, h: float) -> tuple[np.ndarray, np.ndarray]:
    """omega2 and e_a of the cores coupled by hand: controller at t_k, then plant over h."""
    plant = PlantIntegrator(build_model())
    state = PidState()
    law = FuzzyPidLaw.from_parameters(FUZZY_DEFAULTS)
    omega2, voltage = [0.0], [0.0]
    for _ in range(steps):
        x = plant.x
        u, _, _, _, state = law.step(state, OMEGA_REF, x[3], x[1], h)
        plant.step(u, 0.0, h)
        omega2.append(plant.x[3])
        voltage.append(u)
    return np.array(omega2), np.array(voltage)


def test_master_loop_equals_the_cores_coupled_by_hand(fmu_dir) -> None:
    [(scenario, infos)] = prepare([SCENARIOS / "fig8_step.toml"], fmu_dir)
    run = next(r for r in scenario.runs if r.name == "fuzzy_pid")
    experiment = experiment_for(scenario, run, infos[run.name])
    experiment = type(experiment)(**{**experiment.__dict__, "stop_time": 1.0})
    with Master() as master:
        rows = master.simulate(experiment)
    omega2, voltage = hand_coupled_fuzzy_loop(200, scenario.step_size)
    np.testing.assert_allclose(rows["plant.omega2"], omega2, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(rows["plant.e_a"][1:], voltage[1:], rtol=1e-9, atol=1e-9)


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> Path:
    """The three closed-loop scenarios run once through the command line."""
    out = tmp_path_factory.mktemp("results")
    files = [SCENARIOS / f"{name}.toml" for name in
             ("fig8_step", "fig9a_step_disturbance", "fig9b_white_noise")]
    assert main(["run", *map(str, files), "-o", str(out), "--fmu-dir", str(fmu_dir)]) == 0
    return out


def metrics(results: Path, scenario: str) -> dict:
    """The runs of one scenario's ``metrics.json``."""
    document = json.loads((results / scenario / "metrics.json").read_text())
    assert document["scenario"] == scenario
    return document["runs"]


@pytest.mark.slow
def test_fig8_fuzzy_pid_settles_fast_without_overshoot(results) -> None:
    runs = metrics(results, "fig8_step")
    assert [runs[r]["controller"] for r in ("fuzzy_pid", "pid", "open_loop")] == \
        ["FuzzyPID", "PID", None]
    fuzzy = runs["fuzzy_pid"]
    assert fuzzy["overshoot_pct"] <= 1.0
    assert fuzzy["settling_time_s"] is not None and fuzzy["settling_time_s"] <= 0.3


@pytest.mark.slow
def test_fig8_open_loop_rings_around_the_setpoint(results) -> None:
    rows = read_csv(results / "fig8_step" / "open_loop.csv")
    late = rows["time"] > 8.0
    assert abs(np.mean(rows["plant.omega2"][late]) / OMEGA_REF - 1.0) < 0.02
    assert metrics(results, "fig8_step")["open_loop"]["overshoot_pct"] > 20.0


@pytest.mark.slow
def test_fig9a_fuzzy_pid_recovers_within_0_3_s(results) -> None:
    fuzzy = metrics(results, "fig9a_step_disturbance")["fuzzy_pid"]
    assert fuzzy["recovery_time_s"] is not None and fuzzy["recovery_time_s"] <= 0.3


@pytest.mark.slow
def test_fig9b_noise_keeps_the_speed_in_band(results) -> None:
    runs = metrics(results, "fig9b_white_noise")
    for name in ("fuzzy_pid", "pid"):
        assert runs[name]["max_deviation_pct"] <= 2.0, name


@pytest.mark.slow
def test_fig9b_fuzzy_rms_deviation_no_worse_than_pid(results) -> None:
    runs = metrics(results, "fig9b_white_noise")
    assert runs["fuzzy_pid"]["rms_deviation_pct"] <= runs["pid"]["rms_deviation_pct"]


@pytest.mark.slow
def test_fig9b_noise_reaches_the_controller_only(results) -> None:
    rows = read_csv(results / "fig9b_white_noise" / "fuzzy_pid.csv")
    seen = rows["controller.omega2"][1:] - rows["plant.omega2"][:-1]
    before = rows["time"][1:] <= 2.0 + 1e-9
    np.testing.assert_array_equal(seen[before], 0.0)
    sigma = math.sqrt(0.4 * (math.pi / 180) ** 2 / 0.005)
    assert np.std(seen[~before]) == pytest.approx(sigma, rel=5 * math.sqrt(2 / (~before).sum()))


@pytest.mark.parametrize("ordering", ["gauss-seidel", "jacobi"])
def test_ordering_flag_sets_when_the_command_acts(tmp_path, fmu_dir, ordering) -> None:
    text = (SCENARIOS / "fig8_step.toml").read_text().replace("stop_time = 10.0",
                                                               "stop_time = 0.5")
    path = tmp_path / "short.toml"
    path.write_text(text.replace('name = "fig8_step"', 'name = "short"'))
    assert main(["run", str(path), "-o", str(tmp_path), "--fmu-dir", str(fmu_dir),
                 "--ordering", ordering]) == 0
    rows = read_csv(tmp_path / "short" / "pid.csv")
    command, applied = rows["controller.e_a"], rows["plant.e_a"]
    if ordering == "gauss-seidel":  # the command computed at t_k acts on [t_k, t_k+1)
        np.testing.assert_array_equal(applied[1:], command[1:])
    else:  # one step later: the plant steps on the command of the last point
        np.testing.assert_array_equal(applied[2:], command[1:-1])
    assert np.any(command[1:] != 0.0)


def test_tuner_overrides_reach_every_run_that_has_the_variable(tmp_path, fmu_dir) -> None:
    text = (SCENARIOS / "fig8_step.toml").read_text().replace("stop_time = 10.0",
                                                               "stop_time = 0.5")
    path = tmp_path / "short.toml"
    path.write_text(text)
    [(scenario, infos)] = prepare([path], fmu_dir)
    with Master() as master:
        plain = {r.run.name: r for r in run_scenario(scenario, infos, master)}
        limited = {r.run.name: r for r in run_scenario(
            scenario, infos, master, parameters={"controller.u_max": 5.0, "controller.q_e": 0.0})}
    for name in ("fuzzy_pid", "pid"):
        assert np.max(np.abs(limited[name].rows["plant.e_a"])) <= 5.0
        assert np.max(np.abs(plain[name].rows["plant.e_a"])) > 5.0
    np.testing.assert_array_equal(limited["open_loop"].rows, plain["open_loop"].rows)
