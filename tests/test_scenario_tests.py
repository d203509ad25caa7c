"""``flexjoint test``: requirements, baselines with tolerance tubes, JUnit XML and verdicts.

The runs are real (short closed loops through the FMUs); every verdict is held against the
run's own CSV and ``metrics.json`` (an independent read of what the run gave), and the tube
against a brute-force search over the shifts it allows.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv
from junitparser import JUnitXml
from lxml import etree

from flexjoint.atomic import MARKER
from flexjoint.cli.main import main
from flexjoint.scenarios.baselines import BaselineSpec, tube
from flexjoint.scenarios.schema import load_scenario

ROOT = Path(__file__).resolve().parents[1]
XSD = Path(__file__).with_name("junit.xsd")

LOOP = """\
name = "checked"
stop_time = 0.5
step_size = 0.005

[fmus]
controller = "FuzzyPID"
plant = "FlexibleJointPlant"

[connections]
plant.e_a = "controller.e_a"
controller.omega2 = "plant.omega2"
controller.omega1 = "plant.omega1"

[setpoint]
input = "controller.omega_ref"
value = 2000.0
unit = "deg/s"

[metrics]
output = "plant.omega2"

[runs.fuzzy_pid]
fmus.controller = "FuzzyPID"

[runs.pid]
fmus.controller = "PID"
"""

ONE_FAILS = LOOP + """
[[requirements]]
runs = ["fuzzy_pid"]
metric = "settling_time_s"
max = 0.3

[[requirements]]
name = "little overshoot"
runs = ["pid"]
metric = "overshoot_pct"
max = 1.0
unit = "%"

[[requirements]]
runs = ["pid"]
signal = "plant.e_a"
max = 20.0
unit = "V"
"""


def write(folder: Path, text: str, name: str = "checked.toml") -> Path:
    """A scenario file in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(text)
    return path


def flexjoint_test(capsys, *args: object) -> tuple[int, str]:
    """``flexjoint test ARGS``: its exit status and what it printed."""
    status = main(["test", *map(str, args)])
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    return status, captured.out


def test_one_failing_requirement_exits_1_with_three_junit_cases(tmp_path, fmu_dir,
                                                                 capsys) -> None:
    path = write(tmp_path / "scenarios", ONE_FAILS)
    report = tmp_path / "report.xml"
    status, out = flexjoint_test(capsys, path, "-o", tmp_path / "out", "--fmu-dir", fmu_dir,
                                 "--junit", report)
    assert status == 1
    rows = read_csv(tmp_path / "out" / "checked" / "pid.csv")
    metrics = json.loads((tmp_path / "out" / "checked" / "metrics.json").read_text())["runs"]

    xml = JUnitXml.fromfile(str(report))
    [suite] = list(xml)
    cases = list(suite)
    assert (suite.name, suite.tests, suite.failures, suite.errors) == ("checked", 3, 1, 0)
    assert [(c.classname, c.name) for c in cases] == [
        ("checked.fuzzy_pid", "settling_time_s<=0.3"), ("checked.pid", "little overshoot"),
        ("checked.pid", "plant.e_a<=20 V")]
    assert [c.is_passed for c in cases] == [True, True, False]
    [failure] = cases[2].result
    peak = float(np.max(rows["plant.e_a"]))
    assert peak == 24.0  # the saturated command of the first steps
    assert failure.message == f"measured max {peak:.4g} V against <= 20 V"
    first = float(rows["time"][np.argmax(rows["plant.e_a"] > 20.0)])
    assert f"first at {first:.6g} s (24 V)" in failure.text
    settling = metrics["fuzzy_pid"]["settling_time_s"]
    assert 0.1 < settling < 0.3
    [row] = [line.split() for line in out.splitlines() if "settling_time_s<=0.3" in line]
    assert row == ["checked", "fuzzy_pid", "settling_time_s<=0.3", f"{settling:.4g}", "s", "<=",
                   "0.3", "s", "pass"]
    assert "3 checks: 2 passed, 1 failed" in out


def test_junit_report_validates_against_the_schema(tmp_path, fmu_dir, capsys) -> None:
    path = write(tmp_path, ONE_FAILS)
    report = tmp_path / "deep" / "report.xml"
    flexjoint_test(capsys, path, "-o", tmp_path / "out", "--fmu-dir", fmu_dir,
                   "--junit", report)
    schema = etree.XMLSchema(etree.parse(str(XSD)))
    document = etree.parse(str(report))
    assert schema.validate(document), schema.error_log
    broken = etree.parse(str(report))
    for case in broken.iter("testcase"):
        del case.attrib["name"]  # the schema does check: a testcase needs its name
    assert not schema.validate(broken)


def test_all_holding_exits_0_and_writes_what_run_writes(tmp_path, fmu_dir, capsys) -> None:
    path = write(tmp_path, ONE_FAILS.replace("max = 20.0", "max = 24.0"))
    status, out = flexjoint_test(capsys, path, "-o", tmp_path / "out", "--fmu-dir", fmu_dir)
    assert status == 0
    assert "3 checks: 3 passed, 0 failed" in out
    assert main(["run", str(path), "-o", str(tmp_path / "run"), "--fmu-dir",
                 str(fmu_dir)]) == 0
    for name in ("fuzzy_pid.csv", "pid.csv", "metrics.json"):
        assert (tmp_path / "out" / "checked" / name).read_bytes() == \
            (tmp_path / "run" / "checked" / name).read_bytes()


def test_null_metric_fails_a_max_and_meets_a_min(tmp_path, fmu_dir, capsys) -> None:
    text = LOOP.replace('[runs.pid]\nfmus.controller = "PID"\n',
                        '[runs.open_loop]\nfmus.controller = "none"\n'
                        'steady_state_input = "plant.e_a"\n')
    text += ('\n[[requirements]]\nruns = ["open_loop"]\nmetric = "settling_time_s"\nmax = 5.0\n'
             '\n[[requirements]]\nruns = ["open_loop"]\nmetric = "settling_time_s"\nmin = 0.1\n')
    path = write(tmp_path, text)
    report = tmp_path / "report.xml"
    status, out = flexjoint_test(capsys, path, "-o", tmp_path / "out", "--fmu-dir", fmu_dir,
                                 "--junit", report)
    metrics = json.loads((tmp_path / "out" / "checked" / "metrics.json").read_text())
    assert metrics["runs"]["open_loop"]["settling_time_s"] is None  # the joint rings
    assert status == 1
    cases = list(next(iter(JUnitXml.fromfile(str(report)))))
    assert [c.is_passed for c in cases] == [False, True]
    assert cases[0].result[0].message == "measured never against <= 5 s"
    assert "settling_time_s is null (never): it fails a max" in out


def test_units_and_windows_of_requirements(tmp_path, fmu_dir, capsys) -> None:
    text = LOOP + """
[[requirements]]
runs = ["pid"]
metric = "settling_time_s"
max = 150.0
unit = "ms"

[[requirements]]
name = "in band after 0.3 s"
signal = "plant.omega2"
min = 1960.0
unit = "deg/s"
from = 0.3

[[requirements]]
name = "in band from the start"
runs = ["pid"]
signal = "plant.omega2"
min = 1960.0
unit = "deg/s"
"""
    path = write(tmp_path, text)
    report = tmp_path / "report.xml"
    assert flexjoint_test(capsys, path, "-o", tmp_path / "out", "--fmu-dir", fmu_dir,
                          "--junit", report)[0] == 1
    rows = read_csv(tmp_path / "out" / "checked" / "pid.csv")
    settling = json.loads((tmp_path / "out" / "checked" / "metrics.json").read_text()
                          )["runs"]["pid"]["settling_time_s"]
    cases = {(c.classname, c.name): c for c in next(iter(JUnitXml.fromfile(str(report))))}
    in_ms = cases[("checked.pid", "settling_time_s<=150 ms")]
    assert in_ms.result[0].message == f"measured {1000 * settling:.4g} ms against <= 150 ms"
    late = rows["time"] >= 0.3
    lowest = math.degrees(float(np.min(rows["plant.omega2"][late])))
    assert lowest > 1960.0
    assert cases[("checked.pid", "in band after 0.3 s")].is_passed
    assert cases[("checked.fuzzy_pid", "in band after 0.3 s")].is_passed
    start = cases[("checked.pid", "in band from the start")].result[0]
    assert start.message == "measured min 0 deg/s against >= 1960 deg/s"
    assert "first at 0 s (0 deg/s), worst at 0 s (0 deg/s)" in start.text


def test_metrics_json_gives_units_and_the_papers_figures(tmp_path, fmu_dir) -> None:
    source = (ROOT / "scenarios" / "fig8_step.toml").read_text()
    path = write(tmp_path, source.replace("stop_time = 10.0", "stop_time = 0.5"))
    assert main(["run", str(path), "-o", str(tmp_path), "--fmu-dir", str(fmu_dir)]) == 0
    document = json.loads((tmp_path / "fig8_step" / "metrics.json").read_text())
    assert document["units"] == {"overshoot_pct": "%", "rise_time_s": "s",
                                 "settling_time_s": "s", "steady_state_error_pct": "%",
                                 "iae": "rad", "twist_peak_mrad": "mrad",
                                 "twist_rms_mrad": "mrad", "effort_rms_v": "V"}
    assert document["runs"]["fuzzy_pid"]["paper"] == {"settling_time_s": 0.5,
                                                      "overshoot_pct": 0.0}
    assert "paper" not in document["runs"]["pid"]


def test_shipped_scenarios_carry_the_papers_claims() -> None:
    claims = {}
    for name in ("fig8_step", "fig9a_step_disturbance", "fig9b_white_noise"):
        scenario = load_scenario(ROOT / "scenarios" / f"{name}.toml")
        claims[name] = {(r.metric or r.signal, r.low, r.high, r.unit, r.start, r.runs)
                        for r in scenario.requirements}
        assert ("plant.e_a", -24.0, 24.0, "V", None, tuple(run.name for run in scenario.runs)
                ) in claims[name]
    assert ("overshoot_pct", None, 0.0, None, None, ("fuzzy_pid",)) in claims["fig8_step"]
    assert ("settling_time_s", None, 0.5, None, None, ("fuzzy_pid", "pid")) in \
        claims["fig8_step"]
    assert ("recovery_time_s", None, 0.6, None, None, ("fuzzy_pid",)) in \
        claims["fig9a_step_disturbance"]
    assert ("plant.omega2", 1960.0, 2040.0, "deg/s", 2.0, ("fuzzy_pid", "pid")) in \
        claims["fig9b_white_noise"]


@pytest.mark.slow
def test_shipped_scenarios_meet_their_requirements(tmp_path, fmu_dir, capsys) -> None:
    files = [ROOT / "scenarios" / f"{n}.toml"
             for n in ("fig8_step", "fig9a_step_disturbance", "fig9b_white_noise")]
    report = tmp_path / "report.xml"
    status, out = flexjoint_test(capsys, *files, "-o", tmp_path / "out", "--fmu-dir", fmu_dir,
                                 "--junit", report)
    assert status == 0, out
    xml = JUnitXml.fromfile(str(report))
    assert [(s.name, s.tests, s.failures) for s in xml] == [
        ("fig8_step", 6, 0), ("fig9a_step_disturbance", 4, 0), ("fig9b_white_noise", 4, 0)]


# --- baselines ----------------------------------------------------------------------------

def test_save_then_compare_passes_even_with_zero_tolerance(tmp_path, fmu_dir, capsys) -> None:
    path = write(tmp_path, LOOP + "\n[baseline]\nsignals = [\"plant.omega2\", \"plant.e_a\"]\n"
                 "abs_tol = 0.0\nrel_tol = 0.0\n")
    base = tmp_path / "baselines"
    assert flexjoint_test(capsys, path, "-o", tmp_path / "a", "--fmu-dir", fmu_dir,
                          "--save-baseline", base)[0] == 0
    assert sorted(p.name for p in (base / "checked").iterdir()) == [MARKER, "fuzzy_pid.csv",
                                                                    "pid.csv"]
    assert (base / "checked" / "pid.csv").read_bytes() == \
        (tmp_path / "a" / "checked" / "pid.csv").read_bytes()
    report = tmp_path / "report.xml"
    status, out = flexjoint_test(capsys, path, "-o", tmp_path / "b", "--fmu-dir", fmu_dir,
                                 "--baseline", base, "--junit", report)
    assert status == 0, out
    names = [(c.classname, c.name) for c in next(iter(JUnitXml.fromfile(str(report))))]
    assert names == [("checked.fuzzy_pid", "baseline plant.omega2"),
                     ("checked.fuzzy_pid", "baseline plant.e_a"),
                     ("checked.pid", "baseline plant.omega2"),
                     ("checked.pid", "baseline plant.e_a")]


def test_three_percent_stiffer_spring_fails_the_default_tube(tmp_path, fmu_dir, capsys) -> None:
    path = write(tmp_path, LOOP)
    base = tmp_path / "baselines"
    assert flexjoint_test(capsys, path, "-o", tmp_path / "a", "--fmu-dir", fmu_dir,
                          "--save-baseline", base)[0] == 0
    stiffer = write(tmp_path, LOOP.replace("[runs.fuzzy_pid]",
                                           f"[parameters]\nplant.K = {0.00183 * 1.03!r}\n\n"
                                           "[runs.fuzzy_pid]"))
    status, out = flexjoint_test(capsys, stiffer, "-o", tmp_path / "b", "--fmu-dir", fmu_dir,
                                 "--baseline", base)
    assert status == 1
    failures = [line for line in out.splitlines() if line.startswith("FAIL ")]
    assert len(failures) == 2 and all("baseline plant.omega2" in f for f in failures)
    assert all("plant.omega2 outside the tube in" in f and "worst at" in f for f in failures)
    # the worst sample is where the two runs differ most (read back from the CSVs)
    old = read_csv(base / "checked" / "pid.csv")
    new = read_csv(tmp_path / "b" / "checked" / "pid.csv")
    gap = np.abs(new["plant.omega2"] - old["plant.omega2"]) - \
        np.maximum(1e-6, 1e-3 * np.abs(old["plant.omega2"]))
    worst = float(new["time"][np.argmax(gap)])
    [pid] = [f for f in failures if f.startswith("FAIL checked/pid:")]
    assert f"worst by {np.max(gap):.3g} rad/s at {worst:.6g} s" in pid


@pytest.mark.slow
def test_fig8_baseline_with_stiffer_spring_names_omega2(tmp_path, fmu_dir, capsys) -> None:
    source = ROOT / "scenarios" / "fig8_step.toml"
    base = tmp_path / "baselines"
    assert flexjoint_test(capsys, source, "-o", tmp_path / "a", "--fmu-dir", fmu_dir,
                          "--save-baseline", base)[0] == 0
    assert flexjoint_test(capsys, source, "-o", tmp_path / "b", "--fmu-dir", fmu_dir,
                          "--baseline", base)[0] == 0
    text = source.read_text().replace("[inputs]", f"[parameters]\nplant.K = "
                                      f"{0.00183 * 1.03!r}\n\n[inputs]")
    status, out = flexjoint_test(capsys, write(tmp_path, text, "fig8_step.toml"), "-o",
                                 tmp_path / "c", "--fmu-dir", fmu_dir, "--baseline", base)
    assert status == 1
    failed = {line.split(":")[0] for line in out.splitlines() if line.startswith("FAIL ")}
    assert failed == {"FAIL fig8_step/fuzzy_pid", "FAIL fig8_step/pid",
                      "FAIL fig8_step/open_loop"}
    assert out.count("plant.omega2 outside the tube") == 3


def test_same_folder_is_compared_then_replaced(tmp_path, fmu_dir, capsys) -> None:
    path = write(tmp_path, LOOP)
    base = tmp_path / "baselines"
    flexjoint_test(capsys, path, "-o", tmp_path / "a", "--fmu-dir", fmu_dir,
                   "--save-baseline", base)
    stiffer = write(tmp_path, LOOP.replace("[runs.fuzzy_pid]", "[parameters]\nplant.K = "
                                           "0.0019\n\n[runs.fuzzy_pid]"))
    assert flexjoint_test(capsys, stiffer, "-o", tmp_path / "b", "--fmu-dir", fmu_dir,
                          "--baseline", base, "--save-baseline", base)[0] == 1
    assert sorted(p.name for p in (base / "checked").iterdir()) == [MARKER, "fuzzy_pid.csv",
                                                                    "pid.csv"]
    assert flexjoint_test(capsys, stiffer, "-o", tmp_path / "c", "--fmu-dir", fmu_dir,
                          "--baseline", base)[0] == 0  # the new result is the accepted one


def brute_force_outside(t, y, t_ref, y_ref, spec: BaselineSpec) -> np.ndarray:
    """Samples for which no shift in [-lag, lead] on a fine grid brings the reference close."""
    shifts = np.linspace(-spec.lag_tol, spec.lead_tol, 401)
    outside = []
    for k in range(len(t)):
        at = np.clip(t[k] + shifts, t_ref[0], t_ref[-1])
        ref = np.interp(at, t_ref, y_ref)
        tol = np.maximum(spec.abs_tol, spec.rel_tol * np.abs(ref))
        outside.append(not np.any(np.abs(y[k] - ref) <= tol + 1e-12))
    return np.flatnonzero(outside)


@pytest.mark.parametrize("lead, lag, delay", [(0.0, 0.0, 0.0), (0.0, 0.05, 0.05),
                                              (0.0, 0.04, 0.05), (0.05, 0.0, -0.05),
                                              (0.02, 0.02, 0.03)])
def test_tube_matches_a_search_over_the_allowed_shifts(lead, lag, delay) -> None:
    t_ref = np.arange(0.0, 2.0 + 1e-9, 0.01)
    y_ref = np.sin(2 * np.pi * t_ref)
    t = np.arange(0.0, 2.0 + 1e-9, 0.005)  # another grid than the reference's
    y = np.sin(2 * np.pi * (t - delay))
    spec = BaselineSpec(("x",), abs_tol=1e-3, rel_tol=1e-3, lead_tol=lead, lag_tol=lag)
    band = tube(t, y, t_ref, y_ref, spec)
    expected = brute_force_outside(t, y, t_ref, y_ref, spec)
    inner = (t >= 0.1) & (t <= 1.9)  # away from the ends, where the run has no reference
    assert set(band.outside[inner[band.outside]]) == set(expected[inner[expected]])
    shifted_within = (0 <= delay <= lag) or (0 <= -delay <= lead)
    assert (len(expected[inner[expected]]) == 0) == shifted_within


def test_tube_of_equal_signals_with_zero_tolerance_is_the_signal() -> None:
    t = np.linspace(0.0, 1.0, 201)
    y = np.exp(-t) * np.cos(9 * t)
    band = tube(t, y, t, y.copy(), BaselineSpec(("x",), abs_tol=0.0, rel_tol=0.0))
    assert len(band.outside) == 0
    np.testing.assert_array_equal(band.lower, y)
    np.testing.assert_array_equal(band.upper, y)
    moved = y.copy()
    moved[50] += 1e-12
    assert list(tube(t, moved, t, y, BaselineSpec(("x",), 0.0, 0.0)).outside) == [50]


def test_a_run_beyond_the_baselines_time_span_fails(tmp_path, fmu_dir, capsys) -> None:
    path = write(tmp_path, LOOP)
    base = tmp_path / "baselines"
    flexjoint_test(capsys, path, "-o", tmp_path / "a", "--fmu-dir", fmu_dir,
                   "--save-baseline", base)
    longer = write(tmp_path, LOOP.replace("stop_time = 0.5", "stop_time = 0.6"))
    status, out = flexjoint_test(capsys, longer, "-o", tmp_path / "b", "--fmu-dir", fmu_dir,
                                 "--baseline", base)
    assert status == 1
    assert "at 0.505 s the run is beyond the baseline's time span [0, 0.5] s" in out


def test_baseline_of_a_scenario_without_metrics_is_a_note(tmp_path, fmu_dir, capsys) -> None:
    source = ROOT / "scenarios" / "id_step_22V.toml"
    text = source.read_text().replace("stop_time = 10.0", "stop_time = 0.1")
    path = write(tmp_path, text, "id_step_22V.toml")
    base = tmp_path / "empty"
    base.mkdir()
    status, out = flexjoint_test(capsys, path, "-o", tmp_path / "a", "--fmu-dir", fmu_dir,
                                 "--baseline", base)
    assert status == 0
    assert "note: id_step_22V: no baseline signals" in out
    assert "0 checks: 0 passed, 0 failed" in out
    shutil.rmtree(base)


def test_the_docs_requirements_example_is_valid(tmp_path) -> None:
    text = (ROOT / "docs" / "scenarios.md").read_text()
    section = text[text.index("## Requirements and baselines"):]
    start = section.index("```toml") + len("```toml")
    example = section[start:section.index("```", start)]
    fig8 = (ROOT / "scenarios" / "fig8_step.toml").read_text()
    fig8 = fig8[:fig8.index("[[requirements]]")]  # the shipped file's own requirements off
    scenario = load_scenario(write(tmp_path, fig8 + example, "fig8_step.toml"))
    settles, voltage = scenario.requirements
    assert (settles.name, settles.runs, settles.metric, settles.high) == (
        "settles within 0.5 s", ("fuzzy_pid", "pid"), "settling_time_s", 0.5)
    assert (voltage.name, voltage.runs, voltage.low, voltage.high, voltage.start,
            voltage.stop) == ("-24<=plant.e_a<=24 V over [0, 10] s",
                              ("fuzzy_pid", "pid", "open_loop"), -24.0, 24.0, 0.0, 10.0)
    assert scenario.baseline == BaselineSpec(("plant.omega2", "plant.e_a"), 1e-6, 1e-3, 0.0,
                                             0.0, ("baseline.signals[1]", "baseline.signals[2]"))
