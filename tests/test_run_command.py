"""``flexjoint run``: the identification scenario, reproducibility, bad scenarios, atomic output."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from flexjoint.fmu.plant.core import steady_state_voltage
from fmpy.util import read_csv
from scipy.optimize import brentq

from flexjoint.cli.main import main
from flexjoint.cli.run import scenario_files
from flexjoint.scenarios import outputs
from flexjoint.scenarios.metrics import OPEN_LOOP_METRICS, VIBRATION_METRICS, vibration_metrics
from flexjoint.scenarios.runner import prepare
from flexjoint.scenarios.schema import load_scenario

ROOT = Path(__file__).resolve().parents[1]

SMALL = """
name = "small"
stop_time = 0.5
step_size = 0.005

[fmus]
plant = "FlexibleJointPlant"

[inputs]
plant.e_a = 5.0

[[events]]
type = "step"
input = "plant.tau_d2"
time = 0.25
value = -1.0e-3

[[events]]
type = "noise"
input = "plant.e_a"
start = 0.1
psd = 0.02
unit = "V^2/Hz"
seed = 42
"""


def run_cli(*args: object) -> int:
    """``flexjoint run ARGS``, with every argument as text."""
    return main(["run", *map(str, args)])


def write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    """A scenario file in ``tmp_path``."""
    path = tmp_path / name
    path.write_text(text)
    return path


def test_id_step_22V_reaches_the_plant_steady_state(tmp_path, fmu_dir, capsys) -> None:
    status = run_cli(ROOT / "scenarios" / "id_step_22V.toml", "-o", tmp_path,
                     "--fmu-dir", fmu_dir)
    assert status == 0
    rows = read_csv(tmp_path / "id_step_22V" / "open_loop.csv")
    omega = brentq(lambda w: steady_state_voltage(None, w) - 22.0, 1.0, 200.0)
    assert rows["plant.omega1"][-1] == pytest.approx(omega, rel=1e-3)
    assert rows["time"][-1] == pytest.approx(10.0) and len(rows) == 2001
    np.testing.assert_array_equal(rows["plant.e_a"], 22.0)
    metrics = json.loads((tmp_path / "id_step_22V" / "metrics.json").read_text())
    assert metrics["scenario"] == "id_step_22V"
    assert metrics["runs"]["open_loop"]["controller"] is None
    assert set(metrics["runs"]["open_loop"]) - {"controller"} == set(OPEN_LOOP_METRICS)
    assert metrics["units"]["ring_frequency_hz"] == "Hz"
    assert "open_loop" in capsys.readouterr().out


def test_vibration_and_effort_of_a_run_are_those_of_its_csv(tmp_path, fmu_dir) -> None:
    text = (ROOT / "scenarios" / "fig9a_step_disturbance.toml").read_text()
    path = write(tmp_path, text.replace("stop_time = 5.0", "stop_time = 2.5"), "fig9a.toml")
    assert run_cli(path, "-o", tmp_path, "--fmu-dir", fmu_dir) == 0
    metrics = json.loads((tmp_path / "fig9a_step_disturbance" / "metrics.json").read_text())
    assert [metrics["units"][m] for m in VIBRATION_METRICS] == ["mrad", "mrad", "V"]
    for run in ("fuzzy_pid", "pid"):
        rows = read_csv(tmp_path / "fig9a_step_disturbance" / f"{run}.csv")
        expected = vibration_metrics(rows["time"], rows["plant.theta1"] - rows["plant.theta2"],
                                     rows["plant.e_a"], 2.0)
        assert {m: metrics["runs"][run][m] for m in VIBRATION_METRICS} == pytest.approx(
            expected, rel=1e-9)
        assert metrics["runs"][run]["twist_peak_mrad"] > 10.0  # the load step rings the spring


def test_same_seed_gives_byte_identical_csv(tmp_path, fmu_dir) -> None:
    path = write(tmp_path, SMALL)
    for out in ("a", "b"):
        assert run_cli(path, "-o", tmp_path / out, "--fmu-dir", fmu_dir) == 0
    first = (tmp_path / "a" / "small" / "run.csv").read_bytes()
    assert first == (tmp_path / "b" / "small" / "run.csv").read_bytes()
    other = write(tmp_path, SMALL.replace("seed = 42", "seed = 43"), "other.toml")
    assert run_cli(other, "-o", tmp_path / "c", "--fmu-dir", fmu_dir) == 0
    a = read_csv(tmp_path / "a" / "small" / "run.csv")
    c = read_csv(tmp_path / "c" / "small" / "run.csv")
    noisy = a["time"] > 0.1 + 1e-9
    np.testing.assert_array_equal(a["plant.e_a"][~noisy], c["plant.e_a"][~noisy])
    assert np.all(a["plant.e_a"][noisy] != c["plant.e_a"][noisy])


def test_events_and_units_reach_the_fmu(tmp_path, fmu_dir) -> None:
    path = write(tmp_path, SMALL.replace('plant.e_a = 5.0', 'plant.e_a = {value = 5000.0, '
                                         'unit = "mV"}'))
    assert run_cli(path, "-o", tmp_path, "--fmu-dir", fmu_dir) == 0
    rows = read_csv(tmp_path / "small" / "run.csv")
    held = rows["time"] <= 0.1 + 1e-9
    np.testing.assert_array_equal(rows["plant.e_a"][held], 5.0)
    np.testing.assert_array_equal(rows["plant.tau_d2"][rows["time"] <= 0.25 + 1e-9], 0.0)
    np.testing.assert_array_equal(rows["plant.tau_d2"][rows["time"] > 0.25 + 1e-9], -1e-3)


BAD_CASES = {
    "unknown key": ("stop_time = 0.5", "stop_time = 0.5\nstpo_time = 1.0", "stpo_time"),
    "wrong type": ("stop_time = 0.5", 'stop_time = "half a second"', "stop_time"),
    "unknown FMU": ('plant = "FlexibleJointPlant"', 'plant = "NoSuchModel"', "fmus.plant"),
    "unknown variable": ("plant.e_a = 5.0", "plant.e_x = 5.0", "inputs.plant.e_x"),
    "unknown instance": ("plant.e_a = 5.0", "motor.e_a = 5.0", "inputs.motor.e_a"),
    "two outputs": ("[inputs]", '[connections]\nplant.omega1 = "plant.omega2"\n[inputs]',
                    "connections.plant.omega1"),
    "step zero": ("step_size = 0.005", "step_size = 0.0", "step_size"),
    "step negative": ("step_size = 0.005", "step_size = -0.005", "step_size"),
    "stop before start": ("stop_time = 0.5", "start_time = 1.0\nstop_time = 0.5", "stop_time"),
    "event after stop": ("time = 0.25", "time = 0.75", "events[1].time"),
    "event before start": ("start = 0.1", "start = -0.1", "events[2].start"),
    "NaN value": ("value = -1.0e-3", "value = nan", "events[1].value"),
    "NaN input": ("plant.e_a = 5.0", "plant.e_a = nan", "inputs.plant.e_a"),
    "impossible parameter": ("[inputs]", "[parameters]\nplant.J2 = -1.0\n[inputs]",
                             "parameters.plant.J2"),
    "unknown unit": ('unit = "V^2/Hz"', 'unit = "furlong^2/Hz"', "events[2].unit"),
    "unit of another quantity": ('unit = "V^2/Hz"', 'unit = "(deg/s)^2/Hz"', "events[2].input"),
    "negative seed": ("seed = 42", "seed = -1", "events[2].seed"),
    "not TOML": ("[fmus]", "[fmus", "not valid TOML"),
    "step on a connection": ("[inputs]",
                             '[connections]\nplant.tau_d2 = "plant.omega2"\n[inputs]',
                             "events[1].input"),
    "name with a path": ('name = "small"', 'name = "../elsewhere"', "name"),
    "run of unknown key": ("[inputs]", "[runs.a]\nlabl = 'x'\n[inputs]", "runs.a.labl"),
}


@pytest.mark.parametrize("case", list(BAD_CASES))
def test_bad_scenario_exits_2_with_one_line(tmp_path, fmu_dir, capsys, case) -> None:
    old, new, key = BAD_CASES[case]
    assert old in SMALL
    path = write(tmp_path, SMALL.replace(old, new, 1))
    out = tmp_path / "results"
    assert run_cli(path, "-o", out, "--fmu-dir", fmu_dir) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "Traceback" not in error
    assert str(path) in error and key in error, error
    assert not out.exists()


def test_every_problem_is_reported_at_once(tmp_path) -> None:
    path = write(tmp_path, SMALL.replace("step_size = 0.005", "step_size = -1.0")
                 .replace("value = -1.0e-3", "value = nan"))
    with pytest.raises(Exception, match=r"step_size.*events\[1\]\.value"):
        load_scenario(path)


def test_a_failed_write_leaves_nothing(tmp_path, fmu_dir, monkeypatch) -> None:
    path = write(tmp_path, SMALL)

    def broken_plots(*args: object) -> list[str]:
        raise OSError("disk full")  # after the CSV and metrics.json are written

    monkeypatch.setattr(outputs, "_plots", broken_plots)
    with pytest.raises(OSError, match="disk full"):
        run_cli(path, "-o", tmp_path / "out", "--fmu-dir", fmu_dir)
    assert list((tmp_path / "out").iterdir()) == []


def test_a_rerun_replaces_the_files(tmp_path, fmu_dir) -> None:
    path = write(tmp_path, SMALL)
    assert run_cli(path, "-o", tmp_path, "--fmu-dir", fmu_dir) == 0
    assert run_cli(write(tmp_path, SMALL.replace("plant.e_a = 5.0", "plant.e_a = 6.0")),
                   "-o", tmp_path, "--fmu-dir", fmu_dir) == 0
    rows = read_csv(tmp_path / "small" / "run.csv")
    assert rows["plant.e_a"][0] == 6.0
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_no_scenario_named_is_a_user_error(capsys) -> None:
    assert run_cli() == 2
    assert "--all" in capsys.readouterr().err


def test_the_docs_schema_example_is_a_valid_scenario(tmp_path) -> None:
    text = (ROOT / "docs" / "scenarios.md").read_text()
    section = text[text.index("## The schema"):]
    start = section.index("```toml") + len("```toml")
    example = section[start:section.index("```", start)]
    scenario = load_scenario(write(tmp_path, example, "readme.toml"))
    assert [r.name for r in scenario.runs] == ["fuzzy_pid", "open_loop"]
    assert scenario.runs[0].parameters == {"plant.K": 0.00183, "controller.Kp0": 0.5}
    assert scenario.runs[1].fmus == {"plant": "FlexibleJointPlant"}
    assert scenario.runs[1].connections == {}


def test_the_shipped_scenarios_check_against_the_fmus(fmu_dir) -> None:
    files = scenario_files([], every=True)
    assert {f.name for f in files} >= {"fig8_step.toml", "fig9a_step_disturbance.toml",
                                       "fig9b_white_noise.toml", "id_step_22V.toml"}
    prepared = {s.name: (s, infos) for s, infos in prepare(files, fmu_dir)}
    fig9b = prepared["fig9b_white_noise"][0]
    [noise] = fig9b.runs[0].noises
    assert noise.variable == "controller.omega2" and noise.start == 2.0
    assert noise.psd == pytest.approx(0.4 * (math.pi / 180) ** 2, rel=1e-15)
    fig8, infos = prepared["fig8_step"]
    assert fig8.setpoint.value == pytest.approx(math.radians(2000.0), rel=1e-15)
    assert [r.name for r in fig8.runs] == ["fuzzy_pid", "pid", "open_loop"]
    assert list(infos["open_loop"]) == ["plant"]
    assert list(infos["pid"]) == ["controller", "plant"]  # the stepping order
    [step] = prepared["fig9a_step_disturbance"][0].runs[0].steps
    assert (step.variable, step.time, step.value) == ("plant.tau_d2", 2.0, -1e-3)


def test_the_identification_test_shows_the_final_speeds_and_the_ring_of_joint_ii(
        tmp_path, fmu_dir, capsys) -> None:
    """The open-loop run's table: joint II rings at the frequency and damping of the plant's
    oscillating eigenvalue pair (eq. 10 at the default parameters)."""
    from flexjoint.fmu.plant.core import build_model

    assert run_cli(ROOT / "scenarios" / "id_step_22V.toml", "-o", tmp_path,
                   "--fmu-dir", fmu_dir) == 0
    table = capsys.readouterr().out
    assert "ring Hz" in table and "damping" in table
    metrics = json.loads((tmp_path / "id_step_22V" / "metrics.json").read_text())
    found = metrics["runs"]["open_loop"]
    [pole] = [p for p in np.linalg.eigvals(build_model().a) if p.imag > 0]
    assert found["ring_frequency_hz"] == pytest.approx(pole.imag / (2 * math.pi), rel=2e-3)
    assert found["damping_ratio"] == pytest.approx(-pole.real / abs(pole), rel=0.02)
    steady = brentq(lambda w: steady_state_voltage(None, w) - 22.0, 0.1, 1000.0)
    for joint in ("omega1", "omega2"):  # both slide at the steady speed of 22 V
        assert found[f"final_{joint}_rad_s"] == pytest.approx(steady, rel=0.01)


def test_a_disturbance_that_never_leaves_the_band_reads_so(tmp_path, fmu_dir, capsys) -> None:
    path = ROOT / "scenarios" / "fig9b_white_noise.toml"
    text = path.read_text().replace("stop_time = 10.0", "stop_time = 3.0")
    assert run_cli(write(tmp_path, text, "fig9b.toml"), "-o", tmp_path / "out",
                   "--fmu-dir", fmu_dir) == 0
    assert "never left +-2% (0.6)" in capsys.readouterr().out
