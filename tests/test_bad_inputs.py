"""Every row of the table in ``docs/bad-inputs.md`` ("Bad input and what you get"), fed for real.

One parametrized case per row, under the row's id: a scenario, a parameter file, a CSV or
command-line arguments through ``flexjoint.cli.main`` (exit status, the one-line message
naming the file and key, nothing written), or an FMI call on a built FMU (the status and
the logged reason).  ``test_the_docs_table_lists_exactly_these_cases`` holds the table and
this file to the same ids.
"""

from __future__ import annotations

import itertools
import math
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from flexjoint.cli.main import main
from flexjoint.cosim.fmi_host import ExtractedFmu, FmuInstance

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "bad-inputs.md"
DISCARD = 2  # fmi2Discard, as fmpy's FMICallException.status

# --- scenarios: `flexjoint run FILE` -------------------------------------------------------

SCENARIO = """\
name = "bad"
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
unit = "N.m"
"""


def with_parameter(line: str) -> tuple[str, str]:
    """The edit that adds ``[parameters] line`` to :data:`SCENARIO`."""
    return "[inputs]", f"[parameters]\n{line}\n\n[inputs]"


# id -> (text replaced, its replacement (None: no file), what the message must hold)
SCENARIO_CASES: dict[str, tuple[str, str | None, tuple[str, ...]]] = {
    "scenario-unknown-key": ("stop_time = 0.5", "stop_time = 0.5\nstpo_time = 1.0",
                             ("stpo_time: unknown key (known: name,",)),
    "scenario-wrong-type": ("stop_time = 0.5", 'stop_time = "half a second"',
                            ("stop_time: 'half a second' is not a number",)),
    "scenario-unknown-fmu": ('plant = "FlexibleJointPlant"', 'plant = "NoSuchModel"',
                             ("fmus.plant: unknown FMU 'NoSuchModel'",)),
    "scenario-fmu-not-an-fmu": ('plant = "FlexibleJointPlant"', 'plant = "junk.fmu"',
                                ("fmus.plant: cannot read the FMU", "junk.fmu")),
    "scenario-unknown-instance": ("plant.e_a = 5.0", "motor.e_a = 5.0",
                                  ("inputs.motor.e_a: no instance 'motor' in [fmus]",)),
    "scenario-unknown-variable": ("plant.e_a = 5.0", "plant.e_x = 5.0",
                                  (("inputs.plant.e_x: 'plant.e_x': FlexibleJointPlant has no "
                                    "variable 'e_x'"),)),
    "scenario-connection-two-outputs": (
        "[inputs]", '[connections]\nplant.omega1 = "plant.omega2"\n\n[inputs]',
        ("connections.plant.omega1: 'plant.omega1' is an output, not an input",)),
    "scenario-step-size-not-positive": ("step_size = 0.005", "step_size = 0.0",
                                        ("step_size: 0.0 must be > 0",)),
    "scenario-stop-not-after-start": ("stop_time = 0.5", "start_time = 1.0\nstop_time = 0.5",
                                      ("stop_time: 0.5 must be greater than start_time (1.0)",)),
    "scenario-not-whole-steps": ("stop_time = 0.5", "stop_time = 0.5025",
                                 ("stop_time:", "is not a whole number of steps of 0.005 s")),
    "scenario-too-many-steps": ("stop_time = 0.5", "stop_time = 1.0e12",
                                (("stop_time: 200000000000000 steps of 0.005 s; at most "
                                  "10000000"),)),
    "scenario-event-outside-run": ("time = 0.25", "time = 0.75",
                                   ("events[1].time: 0.75 s is outside the run [0.0, 0.5) s",)),
    "scenario-nan-value": ("value = -1.0e-3", "value = nan",
                           ("events[1].value: nan is not finite",)),
    "scenario-unknown-unit": ('unit = "N.m"', 'unit = "furlong"',
                              ("events[1].unit: unknown unit 'furlong'",)),
    "scenario-unit-of-another-quantity": ('unit = "N.m"', 'unit = "V"',
                                          (("events[1].input: the unit given is in V, but "
                                            "'plant.tau_d2' is in N.m"),)),
    "scenario-missing-file": ("", None, ("no such scenario file",)),
    "scenario-not-toml": ("[fmus]", "[fmus", ("not valid TOML",)),
    "scenario-parameter-unknown": (*with_parameter("plant.Kx = 1.0"),
                                   (("parameters.plant.Kx: 'plant.Kx': FlexibleJointPlant has "
                                     "no variable 'Kx'"),)),
    "scenario-parameter-not-a-number": (*with_parameter('plant.K = "stiff"'),
                                        ("parameters.plant.K: 'stiff' is not a number",)),
    "scenario-parameter-impossible": (*with_parameter("plant.J2 = -1.0"),
                                      ("parameters.plant.J2: J2 = -1.0 must be > 0",)),
    "scenario-parameter-out-of-range": (*with_parameter("plant.L = 1.0e-250"),
                                        (("parameters.plant.L: L = 1e-250 must be at least "
                                          "2.32e-100 H with the other parameters as given: "
                                          "the fastest rate of eq. (10)"),)),
    "scenario-encoder-parameter-not-whole": (
        'plant = "FlexibleJointPlant"\n\n[inputs]',
        ('plant = "FlexibleJointPlant"\nenc = "EncoderSpeed"\n\n[parameters]\n'
         'enc.smoothing = 2.5\n\n[inputs]'),
        (("parameters.enc.smoothing: smoothing = 2.5 must be a whole number from 1 to 1000 (the "
          "number of speeds averaged)"),)),
    "scenario-parameter-nan": (*with_parameter("plant.K = nan"),
                               ("parameters.plant.K: nan is not finite",)),
    "scenario-parameter-not-a-parameter": (*with_parameter("plant.omega2 = 1.0"),
                                           (("parameters.plant.omega2: 'plant.omega2' is an "
                                             "output, not a parameter"),)),
}


def fails(argv: list[str], capsys, *needles: str, status: int = 2) -> str:
    """``flexjoint ARGV`` exits with ``status``, its stderr holding every needle."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == status, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, err
    return err


@pytest.mark.parametrize("case", list(SCENARIO_CASES))
def test_bad_scenario(tmp_path, fmu_dir, capsys, case) -> None:
    old, new, needles = SCENARIO_CASES[case]
    path = tmp_path / "bad.toml"
    if new is not None:
        assert old in SCENARIO
        path.write_text(SCENARIO.replace(old, new, 1))
        (tmp_path / "junk.fmu").write_text("not a zip archive")
    out = tmp_path / "results"
    err = fails(["run", str(path), "-o", str(out), "--fmu-dir", str(fmu_dir)], capsys,
                f"flexjoint run: error: {path}: ", *needles)
    assert err.count("\n") == 1 and err.count(f"{path}: ") == 1  # one problem, said once
    assert not out.exists()


# --- parameter files: `flexjoint build --params FILE`, `flexjoint identify --params FILE` -

# id -> (file text (None: no file), the command after its name, what the message must hold)
PARAMETER_CASES: dict[str, tuple[str | None, str, tuple[str, ...]]] = {
    "params-unknown-section": ("[Plant]\nK = 1.0\n", "build",
                               ("[Plant]: no FMU of that name (known: FlexibleJointPlant,",)),
    "params-unknown-key": ("[FlexibleJointPlant]\nKx = 1.0\n", "build",
                           ("[FlexibleJointPlant].Kx: unknown parameter (known:",)),
    "params-outside-any-table": ("K = 0.002\n\n[FlexibleJointPlant]\nf1 = 0.1\n", "build",
                                 ("K: 0.002 is outside any table",)),
    "params-not-a-number": ("[FlexibleJointPlant]\nK = 'stiff'\n", "build",
                            ("[FlexibleJointPlant].K: 'stiff' is not a number",)),
    "params-impossible": ("[FlexibleJointPlant]\nJ2 = -1.0\n", "build",
                          (("[FlexibleJointPlant].J2: J2 = -1.0 must be > 0 (Moment of inertia "
                            "of joint II)"),)),
    "params-out-of-range": ("[FlexibleJointPlant]\nK = 1.0e30\n", "build",
                            (("[FlexibleJointPlant].K: K = 1e+30 must be at most 1.92e+05 "
                              "N.m/rad with the other parameters as given: the spring's natural "
                              "frequency"),)),
    "params-identify-out-of-range": ("[FlexibleJointPlant]\nJ2 = 1.0e-20\n", "identify",
                                     (("[FlexibleJointPlant].J2: J2 = 1e-20 must be at least "
                                       "1.83e-13 kg.m2"),)),
    "params-controller-impossible": ("[FuzzyPID]\nu_max = -1.0\n", "build",
                                     ("[FuzzyPID].u_max: u_max = -1.0: must be finite and > 0",)),
    "params-nan": ("[FlexibleJointPlant]\nK = nan\n", "build",
                   ("[FlexibleJointPlant].K: nan is not finite",)),
    "params-missing-file": (None, "build", ("no such parameter file",)),
    "params-not-toml": ("[FlexibleJointPlant\nK = 1.0\n", "build", ("not valid TOML",)),
    "params-identify-no-plant-table": ("[PID]\nKp0 = 1.0\n", "identify",
                                       ("no [FlexibleJointPlant] table",)),
}


@pytest.mark.parametrize("case", list(PARAMETER_CASES))
def test_bad_parameter_file(tmp_path, capsys, case) -> None:
    text, command, needles = PARAMETER_CASES[case]
    params = tmp_path / "params.toml"
    if text is not None:
        params.write_text(text)
    out = tmp_path / "out"
    if command == "build":
        argv = ["build", "-o", str(out), "--params", str(params)]
    else:
        argv = ["identify", str(write_csv(tmp_path, good_columns())), "-o", str(out),
                "--params", str(params)]
    err = fails(argv, capsys, f"flexjoint {command}: error: {params}: ", *needles)
    assert err.count("\n") == 1 and err.count(f"{params}: ") == 1
    assert not out.exists()


# --- identification records: `flexjoint identify DATA.csv` ----------------------------------

N, H = 150, 0.005


def good_columns() -> dict[str, np.ndarray]:
    """A plausible record: the joints from rest under 22 V."""
    t = np.arange(N) * H
    speed = 47.0 * (1 - np.exp(-t / 0.01))
    return {"time": t, "e_a": np.full(N, 22.0), "omega1": speed, "omega2": speed.copy()}


def write_csv(tmp_path: Path, columns: dict[str, np.ndarray] | None,
              edit: Callable[[list[str]], list[str]] | None = None) -> Path:
    """The columns as CSV text (``edit`` may change the lines); None: no file."""
    path = tmp_path / "data.csv"
    if columns is None:
        return path
    names = list(columns)
    lines = [",".join(names)] + [",".join(repr(float(columns[c][k])) for c in names)
                                 for k in range(len(columns[names[0]]))]
    path.write_text("".join(f"{line}\n" for line in (edit(lines) if edit else lines)))
    return path


def _set(name: str, row: int, value: float) -> Callable[[dict], dict]:
    def change(columns: dict) -> dict:
        columns[name][row] = value
        return columns
    return change


def _line(number: int, old: str, new: str) -> Callable[[list[str]], list[str]]:
    def edit(lines: list[str]) -> list[str]:
        lines[number - 1] = lines[number - 1].replace(old, new, 1)
        return lines
    return edit


def _cut(number: int) -> Callable[[list[str]], list[str]]:
    def edit(lines: list[str]) -> list[str]:
        lines[number - 1] = lines[number - 1].rsplit(",", 1)[0]
        return lines
    return edit


def _drop(name: str) -> Callable[[dict], dict]:
    return lambda columns: {k: v for k, v in columns.items() if k != name}


# id -> (change to the good columns (None: no file), change to the lines, message needles)
CSV_CASES: dict[str, tuple[Callable | None, Callable | None, tuple[str, ...]]] = {
    "csv-missing-file": (None, None, ("no such file",)),
    "csv-empty": (lambda c: c, lambda lines: [], (("empty file (expected a header line "
                                                    "time,e_a,omega1,omega2)"),)),
    "csv-missing-column": (_drop("omega2"), None, ("line 1: missing column(s) omega2",)),
    "csv-not-a-number": (lambda c: c, _line(11, "22.0", "twenty"),
                         ("line 11: column e_a: 'twenty' is not a number",)),
    "csv-nan": (_set("omega1", 40, math.nan), None, (("line 42: column omega1: nan is not "
                                                       "finite"),)),
    "csv-missing-value": (lambda c: c, _cut(20),
                          ("line 20: column omega2: missing value (3 fields)",)),
    "csv-too-few-rows": (lambda c: {k: v[:99] for k, v in c.items()}, None,
                         ("99 samples; the identification needs at least 100",)),
    "csv-time-not-increasing": (_set("time", 60, 59 * H), None,
                                ("line 62: column time: 0.295 does not increase",)),
    "csv-time-uneven": (_set("time", 80, 80 * H + 0.002), None,
                        ("line 82: column time: uneven sampling",)),
    "csv-no-excitation": (lambda c: {**c, "e_a": np.zeros(N)}, None,
                          ("column e_a: the voltage is zero throughout",)),
    "csv-not-at-rest": (lambda c: {**c, "omega2": c["omega2"] + 20.0}, None,
                        ("line 2: column omega2: 20.0 rad/s; the record must start at rest",)),
    "csv-no-layout": (lambda c: {"time": c["time"], "theta1": c["time"], "omega1": c["omega1"],
                                 "omega2": c["omega2"]}, None,
                      (("line 1: missing column(s) e_a (the voltage the record was driven "
                        "with); columns found: time, theta1, omega1, omega2; needed: time, e_a"),
                       "(--columns time=T,e_a=U,omega1=W1,omega2=W2 reads other names)")),
    "csv-several-instances": (lambda c: {"time": c["time"], **{
        f"{x}.{q}": c[q] for x in ("a", "b") for q in ("e_a", "omega1", "omega2")}}, None,
        ("line 1: the columns of several instances fit (a, b): name the columns to read",)),
}


@pytest.mark.parametrize("case", list(CSV_CASES))
def test_bad_identification_record(tmp_path, capsys, case) -> None:
    change, edit, needles = CSV_CASES[case]
    path = write_csv(tmp_path, None if change is None else change(good_columns()), edit)
    out = tmp_path / "out.toml"
    err = fails(["identify", str(path), "-o", str(out)], capsys,
                f"flexjoint identify: error: {path}: ", *needles)
    assert err.count("\n") == 1
    assert not out.exists()


def _second_record(tmp: Path, period: float) -> Path:
    columns = good_columns()
    columns["time"] = np.arange(N) * period
    path = write_csv(tmp, columns)
    return path.rename(tmp / "other.csv")


# id -> (argv after "identify" from tmp_path, the file the message names, message needles)
RECORD_OPTION_CASES: dict[str, tuple[Callable[[Path], list[str]], str, tuple[str, ...]]] = {
    "csv-columns-missing": (lambda tmp: [str(write_csv(tmp, good_columns())), "--columns",
                                         "omega1=w1"], "data.csv",
                            (("line 1: no column 'w1' (given for omega1); columns found: "
                              "time, e_a, omega1, omega2"),)),
    "csv-columns-one-column-twice": (lambda tmp: [str(write_csv(tmp, good_columns())),
                                                  "--columns", "omega1=omega2"], "data.csv",
                                     (("line 1: column 'omega2' would be read for both "
                                       "omega1 and omega2"),)),
    "csv-sample-periods-differ": (lambda tmp: [str(_second_record(tmp, 0.01)),
                                               str(write_csv(tmp, good_columns()))],
                                  "data.csv", ("sample period 0.005 s, but",
                                               ("other.csv has 0.01 s: records fitted "
                                                "together must share"))),
}


@pytest.mark.parametrize("case", list(RECORD_OPTION_CASES))
def test_bad_identification_record_for_its_options(tmp_path, capsys, case) -> None:
    argv, name, needles = RECORD_OPTION_CASES[case]
    out = tmp_path / "out.toml"
    err = fails(["identify", *argv(tmp_path), "-o", str(out)], capsys,
                f"flexjoint identify: error: {tmp_path / name}: ", *needles)
    assert err.count("\n") == 1
    assert not out.exists()


# --- command-line arguments ---------------------------------------------------------------

def _tune(*options: str) -> Callable[[Path, Path], list[str]]:
    return lambda tmp, fmus: ["tune", str(ROOT / "scenarios" / "tune_nominal.toml"),
                              "--controller", "PID", "-o", str(tmp / "out.toml"), *options]


def _sweep(*options: str, scenario: str = "fig8_step.toml") -> Callable[[Path, Path], list[str]]:
    return lambda tmp, fmus: ["sweep", str(ROOT / "scenarios" / scenario), "--samples", "2",
                              "--in-process", "-o", str(tmp / "out.toml"), "--fmu-dir",
                              str(fmus), *options]


def _small_scenario(tmp: Path) -> Path:
    path = tmp / "small.toml"
    path.write_text(SCENARIO.replace("stop_time = 0.5", "stop_time = 0.05")
                    .replace("time = 0.25", "time = 0.025"))
    return path


def _output_folder_is_a_file(tmp: Path, fmus: Path) -> list[str]:
    (tmp / "out.toml").write_text("a file where the results folder should go")
    return ["run", str(_small_scenario(tmp)), "-o", str(tmp / "out.toml"), "--fmu-dir",
            str(fmus)]


def _output_folder_holds_a_users_file(tmp: Path, fmus: Path) -> list[str]:
    (tmp / "out" / "bad").mkdir(parents=True)
    (tmp / "out" / "bad" / "notes.md").write_text("the user's")
    return ["run", str(_small_scenario(tmp)), "-o", str(tmp / "out"), "--fmu-dir", str(fmus)]


def _sweep_fmu_by_path(tmp: Path, fmus: Path) -> list[str]:
    path = tmp / "by_path.toml"
    text = (ROOT / "scenarios" / "fig8_step.toml").read_text()
    path.write_text(text.replace('plant = "FlexibleJointPlant"',
                                 f'plant = "{fmus / "FlexibleJointPlant.fmu"}"'))
    return ["sweep", str(path), "--samples", "2", "--in-process", "-o", str(tmp / "out"),
            "--fmu-dir", str(fmus), "--vary", "plant.K=0.7:1.3", "--engine", "batch"]


def _sweep_recording_encoder(tmp: Path, fmus: Path) -> list[str]:
    """The rig with a third encoder on joint II whose estimate feeds no controller input."""
    path = tmp / "recording_encoder.toml"
    text = (ROOT / "scenarios" / "fig10_rig.toml").read_text()
    path.write_text(text.replace('enc2 = "EncoderSpeed"', 'enc2 = "EncoderSpeed"\nenc3 = '
                                 '"EncoderSpeed"').replace('enc2.theta = "plant.theta2"',
                                                           'enc2.theta = "plant.theta2"\n'
                                                           'enc3.theta = "plant.theta2"'))
    return ["sweep", str(path), "--samples", "2", "--in-process", "-o", str(tmp / "out"),
            "--fmu-dir", str(fmus), "--vary", "plant.K=0.7:1.3", "--engine", "batch"]


def _sweep_into_a_users_folder(tmp: Path, fmus: Path) -> list[str]:
    (tmp / "notes.md").write_text("the user's")
    return [*_sweep("--vary", "plant.K=0.9:1.1")(tmp, fmus), "-o", str(tmp)]


def _report_is_a_folder(tmp: Path, fmus: Path) -> list[str]:
    (tmp / "out.toml").mkdir()
    return ["test", str(_small_scenario(tmp)), "-o", str(tmp / "results"), "--junit",
            str(tmp / "out.toml"), "--fmu-dir", str(fmus)]


def _output_file_is_a_folder(tmp: Path, fmus: Path) -> list[str]:
    (tmp / "out.toml").mkdir()
    return ["experiment", "--duration", "0.5", "-o", str(tmp / "out.toml"), "--fmu-dir",
            str(fmus)]


# id -> (argv from (tmp_path, fmu_dir), exit status, message needles)
CLI_CASES: dict[str, tuple[Callable[[Path, Path], list[str]], int, tuple[str, ...]]] = {
    "cli-tune-population-1": (_tune("--population", "1"), 2,
                              ("flexjoint tune: error: population 1: must be >= 5 (--population)",)),
    "cli-tune-seed-negative": (_tune("--seed", "-1"), 2, ("seed -1: must be >= 0 (--seed)",)),
    "cli-tune-no-setpoint": (lambda tmp, fmus: [
        "tune", str(ROOT / "scenarios" / "id_step_22V.toml"), "--controller", "PID",
        "-o", str(tmp / "out.toml")], 2,
        ("id_step_22V.toml: setpoint: tuning needs a [setpoint]",)),
    "cli-not-an-integer": (_tune("--population", "many"), 2,
                           (("flexjoint tune: error: argument --population: invalid int value: "
                             "'many'"),)),
    "cli-invalid-choice": (lambda tmp, fmus: ["build", "-o", str(tmp / "out.toml"),
                                              "--only", "Plant"], 2,
                           (("flexjoint build: error: argument --only: invalid choice: "
                             "'Plant'"),)),
    "cli-run-no-scenario": (lambda tmp, fmus: ["run", "-o", str(tmp / "out.toml")], 2,
                            (("flexjoint run: error: name at least one scenario file, or give "
                              "--all"),)),
    "cli-test-no-scenario": (lambda tmp, fmus: ["test", "-o", str(tmp / "out.toml")], 2,
                             (("flexjoint test: error: name at least one scenario file, or "
                               "give --all"),)),
    "cli-test-report-is-a-folder": (_report_is_a_folder, 2, (
        "flexjoint test: error: --junit ", "out.toml: is a folder; name the file to write")),
    "cli-identify-smooth-0": (lambda tmp, fmus: [
        "identify", str(write_csv(tmp, good_columns())), "--smooth", "0",
        "-o", str(tmp / "out.toml")], 2, ("--smooth: 0 must be >= 1",)),
    "cli-identify-unknown-speeds": (lambda tmp, fmus: [
        "identify", str(write_csv(tmp, good_columns())), "--speeds", "tacho",
        "-o", str(tmp / "out.toml")], 2,
        (("flexjoint identify: error: argument --speeds: invalid choice: 'tacho' (choose from "
          "'difference', 'instantaneous')"),)),
    "cli-identify-columns-not-a-pair": (lambda tmp, fmus: [
        "identify", str(write_csv(tmp, good_columns())), "--columns", "omega1",
        "-o", str(tmp / "out.toml")], 2,
        ("flexjoint identify: error: --columns: 'omega1' is not QUANTITY=COLUMN",)),
    "cli-identify-columns-unknown-quantity": (lambda tmp, fmus: [
        "identify", str(write_csv(tmp, good_columns())), "--columns", "omega3=w",
        "-o", str(tmp / "out.toml")], 2,
        (("flexjoint identify: error: --columns: unknown quantity 'omega3' in the column "
          "mapping (known: time, e_a, omega1, omega2)"),)),
    "cli-identify-columns-quantity-twice": (lambda tmp, fmus: [
        "identify", str(write_csv(tmp, good_columns())), "--columns", "omega1=a,omega1=b",
        "-o", str(tmp / "out.toml")], 2,
        ("flexjoint identify: error: --columns: omega1 given twice",)),
    "cli-experiment-too-short": (lambda tmp, fmus: [
        "experiment", "--duration", "0.1", "-o", str(tmp / "out.toml")], 2,
        ("duration 0.1 s at step 0.005 s gives fewer than 100 samples",)),
    "cli-experiment-too-long": (lambda tmp, fmus: [
        "experiment", "--duration", "1e12", "-o", str(tmp / "out.toml")], 2,
        ("duration 1000000000000.0 s at step 0.005 s gives more than 10000000 samples",)),
    "cli-step-response-step-size-0": (lambda tmp, fmus: [
        "step-response", "--step-size", "0", "--fmu-dir", str(fmus)], 2,
        ("the step size and the stop time must be > 0",)),
    "cli-step-response-too-many-steps": (lambda tmp, fmus: [
        "step-response", "--stop-time", "1e9", "--step-size", "1e-9", "--fmu-dir", str(fmus)],
        2, ("is 1000000000000000000 steps; at most 10000000",)),
    "cli-sweep-range-reversed": (_sweep("--vary", "plant.K=1.3:0.7"), 2,
                                 ("--vary plant.K=1.3:0.7: the low end of the range",
                                  "of plant.K must not exceed the high end")),
    "cli-sweep-unknown-parameter": (_sweep("--vary", "plant.Kx=0.7:1.3"), 2,
                                    ("plant.Kx: no run of", "has the parameter 'Kx'")),
    "cli-sweep-no-metrics": (_sweep("--vary", "plant.K=0.7:1.3", scenario="id_step_22V.toml"),
                             2, (("id_step_22V.toml: metrics: a sweep needs [setpoint] and "
                                 "[metrics] output"),)),
    "cli-sweep-unknown-metric": (_sweep("--vary", "plant.K=0.7:1.3", "--spec", "speed<=1"), 2,
                                 ("--spec speed<=1: unknown metric 'speed'",)),
    "cli-sweep-out-of-range": (_sweep("--vary", "plant.K=abs:0.001:1e40"), 2, (
        "fig8_step.toml: 2 of 2 samples are refused (narrow the range); sample 0 (plant.K = ",
        "): runs.fuzzy_pid: plant.K: K = ", "must be at most 1.92e+05 N.m/rad")),
    "cli-tune-robust-out-of-range": (
        _tune("--robust", "--vary", "plant.K=abs:1e6:1e7"), 2,
        ("a sampled plant is impossible: K = ", "must be at most 1.92e+05 N.m/rad")),
    "cli-sweep-listed-factor-not-positive": (
        _sweep("--vary", "plant.K=0,1"), 2,
        ("--vary plant.K=0,1: factors of the nominal plant.K must be positive",)),
    "cli-tune-robust-not-a-plant-parameter": (
        _tune("--robust", "--vary", "controller.Kp0=0.5:2"), 2,
        ("controller.Kp0=0.5:2: tuning varies plant parameters",)),
    "cli-sweep-batch-fmu-by-path": (
        _sweep_fmu_by_path, 2,
        ("by_path.toml: runs.fuzzy_pid: fmus.plant = '", ("FlexibleJointPlant.fmu': an FMU given "
         "by path (the batch engine runs the model cores, not FMU files)"))),
    "cli-sweep-batch-instance-not-modelled": (
        _sweep_recording_encoder, 2,
        (("recording_encoder.toml: runs.fuzzy_pid: fmus.enc3 = 'EncoderSpeed': an instance the "
          "batch engine does not model (it models plant = FlexibleJointPlant, controller = "
          "FuzzyPID or PID and, stepped before the controller, EncoderSpeed instances that "
          "measure its omega1 or omega2)"),)),
    "cli-sweep-batch-jacobi": (
        _sweep("--vary", "plant.K=0.7:1.3", "--engine", "batch", "--ordering", "jacobi"), 2,
        (("--ordering jacobi: the jacobi ordering (the batch engine steps the loop in "
         "gauss-seidel order)"),)),
    "cli-sweep-batch-chunk-0": (
        _sweep("--vary", "plant.K=0.7:1.3", "--engine", "batch", "--chunk", "0"), 2,
        ("batch chunk 0: the samples of a batch must be >= 1",)),
    "cli-output-folder-is-a-file": (_output_folder_is_a_file, 2,
                                    ("flexjoint run: error: ", "out.toml: File exists")),
    "cli-output-folder-holds-a-users-file": (
        _output_folder_holds_a_users_file, 2,
        ("flexjoint run: error: ", ("bad: the folder holds files flexjoint did not write "
                                    "(notes.md); write to a new folder, or allow writing "
                                    "beside them (--overwrite)"))),
    "cli-sweep-into-a-users-folder": (
        _sweep_into_a_users_folder, 2,
        ("flexjoint sweep: error: ", ": the folder holds files flexjoint did not write (",
         "notes.md", "--overwrite")),
    "cli-output-file-is-a-folder": (_output_file_is_a_folder, 2,
                                    ("flexjoint experiment: error: ",
                                     "out.toml: Is a directory")),
}


def snapshot(path: Path) -> object:
    """What is at ``path``: nothing, a file's text or a folder's entries."""
    if not path.exists():
        return None
    return sorted(p.name for p in path.iterdir()) if path.is_dir() else path.read_text()


@pytest.mark.parametrize("case", list(CLI_CASES))
def test_bad_arguments(tmp_path, fmu_dir, capsys, case) -> None:
    make_argv, status, needles = CLI_CASES[case]
    argv = make_argv(tmp_path, fmu_dir)
    out = tmp_path / "out.toml"
    before = snapshot(out)
    fails(argv, capsys, *needles, status=status)
    assert snapshot(out) == before  # nothing written where the output would go
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging


# --- requirements and baselines: `flexjoint test FILE [--baseline DIR]` -------------------

CHECKED = """\
name = "checked"
stop_time = 0.3
step_size = 0.005

[fmus]
controller = "PID"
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

[runs.pid]
fmus.controller = "PID"

[runs.open_loop]
fmus.controller = "none"
steady_state_input = "plant.e_a"

[[requirements]]
runs = ["pid"]
metric = "settling_time_s"
max = 0.3

[baseline]
signals = ["plant.omega2"]
"""
METRIC = 'metric = "settling_time_s"'
REQUIREMENT = '[[requirements]]\nruns = ["pid"]\nmetric = "settling_time_s"\nmax = 0.3\n'


def signal(name: str, *lines: str) -> tuple[tuple[str, str], ...]:
    """The edit that makes the requirement judge the signal ``name`` (and adds ``lines``)."""
    return ((METRIC, "\n".join((f'signal = "{name}"', *lines))),)


# id -> (edits: (text replaced, its replacement), ...; what the message must hold)
CHECK_CASES: dict[str, tuple[tuple[tuple[str, str], ...], tuple[str, ...]]] = {
    "requirement-unknown-metric": (((METRIC, 'metric = "settling"'),), (
        "requirements[1].metric: unknown metric 'settling' (known: overshoot_pct,",)),
    "requirement-metric-not-measured": (((METRIC, 'metric = "recovery_time_s"'),), (
        ("requirements[1].metric: 'recovery_time_s' is measured only in a run with an event "
        "(a step or noise); run 'pid' has none"),)),
    "requirement-metric-without-metrics": (((('[metrics]\noutput = "plant.omega2"\n', ""),)), (
        "requirements[1].metric: metrics need a [setpoint] and a [metrics] output",)),
    "requirement-unknown-signal": (signal("plant.e_x"), (
        "requirements[1].signal: 'plant.e_x': FlexibleJointPlant has no variable 'e_x'",)),
    "requirement-unknown-instance": (signal("motor.e_a"), (
        "requirements[1].signal: no instance 'motor' in [fmus]",)),
    "requirement-signal-not-recorded": (signal("plant.K"), (
        ("requirements[1].signal: 'plant.K' is a Real parameter; a requirement judges a Real "
        "input or output"),)),
    "requirement-unknown-run": (((('runs = ["pid"]', 'runs = ["fuzzy"]'),)), (
        "requirements[1].runs: no run 'fuzzy' (runs: pid, open_loop)",)),
    "requirement-run-without-the-instance": (
        (('runs = ["pid"]', 'runs = ["open_loop"]'), *signal("controller.e_a")), (
            ("requirements[1].runs: run 'open_loop' has no instance 'controller' (for "
            "controller.e_a)"),)),
    "requirement-runs-not-a-list": (((('runs = ["pid"]', 'runs = "pid"'),)), (
        "requirements[1].runs: 'pid' is not a non-empty array of run names",)),
    "requirement-unknown-unit": (((("max = 0.3", 'max = 0.3\nunit = "fortnight"'),)), (
        "requirements[1].unit: unknown unit 'fortnight'",)),
    "requirement-unit-of-another-quantity": (((("max = 0.3", 'max = 0.3\nunit = "V"'),)), (
        "requirements[1].unit: 'V' is not a unit of settling_time_s (it is in s)",)),
    "requirement-signal-unit-of-another-quantity": (signal("plant.omega2", 'unit = "V"'), (
        "requirements[1].unit: the unit given is in V, but 'plant.omega2' is in rad/s",)),
    "requirement-no-bound": (((("max = 0.3\n", ""),)), (
        "requirements[1]: give min and/or max",)),
    "requirement-min-above-max": (((("max = 0.3", "min = 0.5\nmax = 0.3"),)), (
        "requirements[1].min: 0.5 is above max (0.3)",)),
    "requirement-bound-not-a-number": (((("max = 0.3", 'max = "fast"'),)), (
        "requirements[1].max: 'fast' is not a number",)),
    "requirement-metric-and-signal": (((METRIC, f'{METRIC}\nsignal = "plant.e_a"'),), (
        "requirements[1]: give a metric or a signal, not both",)),
    "requirement-neither-metric-nor-signal": (((f"{METRIC}\n", ""),), (
        "requirements[1]: give a metric (of metrics.json) or a signal (instance.variable)",)),
    "requirement-unknown-key": (((("max = 0.3", "maximum = 0.3\nmax = 0.3"),)), (
        "requirements[1].maximum: unknown key (known: name, runs, metric, signal,",)),
    "requirement-window-on-a-metric": (((("max = 0.3", "max = 0.3\nfrom = 0.01"),)), (
        "requirements[1].from: a window applies to a signal; a metric has its own time span",)),
    "requirement-window-outside-run": (signal("plant.e_a", "to = 1.0"), (
        "requirements[1].to: 1.0 s is outside the run [0.0, 0.3] s",)),
    "requirement-window-empty": (signal("plant.e_a", "from = 0.04", "to = 0.02"), (
        "requirements[1].to: 0.02 s must be after from (0.04 s)",)),
    "requirement-same-name-twice": (((REQUIREMENT, REQUIREMENT * 2),), (
        ("requirements[2].name: 'settling_time_s<=0.3' is the name of requirements[1] too (run "
        "pid); give one of them another name"),)),
    "requirements-not-an-array": (
        ((REQUIREMENT, ""), ("step_size = 0.005", 'step_size = 0.005\nrequirements = "fast"')),
        ("requirements: must be an array of tables ([[requirements]])",)),
    "baseline-unknown-key": ((('signals = ["plant.omega2"]',
                               'signals = ["plant.omega2"]\ntolerance = 0.1'),), (
        "baseline.tolerance: unknown key (known: signals, abs_tol, rel_tol, lead_tol, lag_tol)",
    )),
    "baseline-negative-tolerance": ((('signals = ["plant.omega2"]',
                                      'signals = ["plant.omega2"]\nlag_tol = -0.01'),), (
        "baseline.lag_tol: -0.01 must be >= 0",)),
    "baseline-unknown-signal": (((('"plant.omega2"]', '"plant.e_x"]'),)), (
        "baseline.signals[1]: 'plant.e_x': FlexibleJointPlant has no variable 'e_x'",)),
    "baseline-signal-not-recorded": (((('"plant.omega2"]', '"plant.K"]'),)), (
        ("baseline.signals[1]: 'plant.K' is a Real parameter; a baseline compares Real inputs "
        "and outputs"),)),
    "baseline-signals-not-a-list": (((('["plant.omega2"]', '"plant.omega2"'),)), (
        ("baseline.signals: 'plant.omega2' is not a non-empty array of \"instance.variable\" "
        "strings"),)),
    "baseline-no-signals": (
        (('[metrics]\noutput = "plant.omega2"\n', ""), (REQUIREMENT, ""),
         ('signals = ["plant.omega2"]', "abs_tol = 0.1")),
        ("baseline.signals: missing (there is no [metrics] output to compare by default)",)),
}


def edited(text: str, edits: tuple[tuple[str, str], ...]) -> str:
    """``text`` with each edit made once (its old text must be there)."""
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


@pytest.mark.parametrize("case", list(CHECK_CASES))
def test_bad_requirement_or_baseline(tmp_path, fmu_dir, capsys, case) -> None:
    edits, needles = CHECK_CASES[case]
    path = tmp_path / "checked.toml"
    path.write_text(edited(CHECKED, edits))
    out, report = tmp_path / "results", tmp_path / "report.xml"
    err = fails(["test", str(path), "-o", str(out), "--fmu-dir", str(fmu_dir), "--junit",
                 str(report)], capsys, f"flexjoint test: error: {path}: ", *needles)
    assert err.count("\n") == 1 and err.count(f"{path}: ") == 1
    assert not out.exists() and not report.exists()


@pytest.fixture(scope="module")
def baselines(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> Path:
    """Good baselines of :data:`CHECKED`, written by ``flexjoint test --save-baseline``."""
    folder = tmp_path_factory.mktemp("checked")
    (folder / "checked.toml").write_text(CHECKED)
    assert main(["test", str(folder / "checked.toml"), "-o", str(folder / "out"),
                 "--fmu-dir", str(fmu_dir), "--save-baseline", str(folder / "good")]) == 0
    return folder / "good"


def _csv_line(number: int, column: int, value: str) -> Callable[[list[str]], list[str]]:
    def edit(lines: list[str]) -> list[str]:
        cells = lines[number - 1].split(",")
        cells[column] = value
        lines[number - 1] = ",".join(cells)
        return lines
    return edit


# id -> (change to the lines of the pid run's baseline (None: no file), message needles)
BASELINE_FILE_CASES: dict[str, tuple[Callable | None, tuple[str, ...]]] = {
    "baseline-file-missing": (None, ("checked/pid.csv: no such baseline file",)),
    "baseline-file-empty": (lambda lines: [], ("checked/pid.csv: empty file",)),
    "baseline-file-missing-column": (
        lambda lines: [line.replace('"plant.omega2"', '"plant.omega_2"') for line in lines],
        ("checked/pid.csv: line 1: no column plant.omega2 (columns: time,",)),
    "baseline-file-not-a-number": (_csv_line(3, -2, "fast"), (
        "checked/pid.csv: line 3: column plant.omega2: 'fast' is not a number",)),
    "baseline-file-nan": (_csv_line(3, -2, "nan"), (
        "checked/pid.csv: line 3: column plant.omega2: nan is not finite",)),
    "baseline-file-time-not-increasing": (_csv_line(4, 0, "0.005"), (
        ("checked/pid.csv: line 4: column time: 0.005 does not increase (previous line: "
        "0.005)"),)),
}


@pytest.mark.parametrize("case", list(BASELINE_FILE_CASES))
def test_bad_baseline_file(tmp_path, fmu_dir, capsys, baselines, case) -> None:
    change, needles = BASELINE_FILE_CASES[case]
    folder = tmp_path / "baselines"
    shutil.copytree(baselines, folder)
    csv = folder / "checked" / "pid.csv"
    assert csv.read_text().splitlines()[0].split(",")[-2] == '"plant.omega2"'
    if change is None:
        csv.unlink()
    else:
        lines = csv.read_text().splitlines()
        csv.write_text("".join(f"{line}\n" for line in change(lines)))
    path = tmp_path / "checked.toml"
    path.write_text(CHECKED)
    out = tmp_path / "results"
    err = fails(["test", str(path), "-o", str(out), "--fmu-dir", str(fmu_dir), "--baseline",
                 str(folder)], capsys, f"flexjoint test: error: {csv}: ", *needles)
    assert err.count("\n") == 1
    assert not out.exists()


# --- FMU calls (fmpy, in this process) -----------------------------------------------------

@pytest.fixture(scope="module")
def extracted(fmu_dir):
    """The FMUs the FMU rows use, each extracted once for the module."""
    fmus = {m: ExtractedFmu(fmu_dir / f"{m}.fmu")
            for m in ("FlexibleJointPlant", "FuzzyPID", "PID", "FlexibleJointLoop", "EncoderSpeed")}
    yield fmus
    for fmu in fmus.values():
        fmu.close()


def _ok(i: FmuInstance, call: Callable[[], object]) -> object:
    """Run FMI calls that must each return fmi2OK (seen through fmpy's call logger)."""
    seen: list[str] = []
    i.slave.fmiCallLogger = seen.append
    try:
        result = call()
    finally:
        i.slave.fmiCallLogger = None
    assert seen and all(m.endswith(" -> OK") for m in seen), seen
    return result


def _discard(call: Callable[[], object]) -> None:
    """Run an FMI call that must return fmi2Discard."""
    with pytest.raises(FMICallException) as refused:
        call()
    assert refused.value.status == DISCARD


def fmu_impossible_parameter(i: FmuInstance, fmu: ExtractedFmu) -> None:
    s = i.slave
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    i.set({"J2": -1.0})
    _ok(i, s.exitInitializationMode)
    assert_logged(i, "impossible parameters: J2 = -1.0 must be > 0")
    _discard(lambda: s.doStep(0.0, 0.005))
    assert_logged(i, "doStep refused: impossible parameters: J2 = -1.0 must be > 0")


def fmu_non_finite_input(i: FmuInstance, fmu: ExtractedFmu) -> None:
    i.initialize()
    for value in (math.nan, math.inf, -math.inf):
        i.set({"e_a": value})
        _discard(lambda: i.slave.doStep(0.0, 0.005))
        assert_logged(i, f"doStep refused: non-finite input e_a = {value!r}")
    assert i.get(["omega1", "i_d"]) == [0.0, 0.0]  # the state is unchanged
    i.set({"e_a": 22.0})
    i.do_step(0.005)  # and a good input is accepted again
    assert i.get(["i_d"])[0] > 0.0


def fmu_unknown_value_reference(i: FmuInstance, fmu: ExtractedFmu) -> None:
    i.initialize()
    _ok(i, lambda: i.slave.setReal([9999], [1.0]))
    assert_logged(i, "setReal: unknown value reference 9999")
    assert math.isnan(_ok(i, lambda: i.slave.getReal([9999]))[0])
    assert_logged(i, "getReal: unknown value reference 9999")


def fmu_set_an_output(i: FmuInstance, fmu: ExtractedFmu) -> None:
    i.initialize()
    _ok(i, lambda: i.set({"omega1": 1.0}))
    assert_logged(i, "setReal: 'omega1' is an output and cannot be set")
    assert i.get(["omega1"]) == [0.0]


def fmu_fixed_parameter_after_init(i: FmuInstance, fmu: ExtractedFmu) -> None:
    i.initialize()
    before = i.get(["K"])
    _ok(i, lambda: i.set({"K": 1.0}))
    assert_logged(i, "setReal: fixed parameter 'K' cannot change after initialization")
    assert i.get(["K"]) == before


def fmu_tunable_impossible(i: FmuInstance, fmu: ExtractedFmu) -> None:
    i.initialize()
    i.do_step(0.005)
    _ok(i, lambda: i.set({"u_max": -1.0}))
    assert_logged(i, "setReal: u_max = -1.0 refused, it stays 24.0")
    assert i.get(["u_max"]) == [24.0]
    i.do_step(0.005)  # the instance goes on


def fmu_step_before_initialization(i: FmuInstance, fmu: ExtractedFmu) -> None:
    _discard(lambda: i.slave.doStep(0.0, 0.005))
    assert_logged(i, "doStep refused: doStep called in state 'instantiated' (initialize the "
                  "FMU first)")


def fmu_step_after_terminate(i: FmuInstance, fmu: ExtractedFmu) -> None:
    i.initialize()
    i.do_step(0.005)
    _ok(i, i.slave.terminate)
    _discard(lambda: i.slave.doStep(0.005, 0.005))
    assert_logged(i, "doStep called in state 'terminated'")


def fmu_step_size_not_positive(i: FmuInstance, fmu: ExtractedFmu) -> None:
    i.initialize()
    for h in (0.0, -0.005, math.nan, math.inf):
        _discard(lambda h=h: i.slave.doStep(0.0, h))
        assert_logged(i, f"doStep refused: step size {h!r} must be finite and > 0")


def fmu_time_mismatch(i: FmuInstance, fmu: ExtractedFmu) -> None:
    i.initialize()
    _discard(lambda: i.slave.doStep(1.0, 0.005))
    assert_logged(i, "doStep refused: current time 1.0 does not match the FMU's time 0.0")


def fmu_non_real_get(i: FmuInstance, fmu: ExtractedFmu) -> None:
    i.initialize()
    s = i.slave
    for name, call, nothing in (("getInteger", s.getInteger, 0), ("getBoolean", s.getBoolean,
                                0), ("getString", s.getString, b"")):
        assert list(_ok(i, lambda call=call: call([0]))) == [nothing], name
        assert_logged(i, f"{name}: no variable of this type, value references [0] ignored")


def fmu_non_real_set(i: FmuInstance, fmu: ExtractedFmu) -> None:
    i.initialize()
    s = i.slave
    for name, call, value in (("setInteger", s.setInteger, 1), ("setBoolean", s.setBoolean,
                              True), ("setString", s.setString, "x")):
        _ok(i, lambda call=call, value=value: call([0], [value]))
        assert_logged(i, f"{name}: no variable of this type, value references [0] ignored")


def fmu_lifecycle_out_of_order(i: FmuInstance, fmu: ExtractedFmu) -> None:
    i.initialize()
    i.do_step(0.005)
    _ok(i, i.slave.enterInitializationMode)
    assert_logged(i, "enterInitializationMode called in state 'stepping' (allowed in: "
                  "instantiated); the call is ignored")
    i.do_step(0.005)  # still stepping at the FMU's time: not restarted
    _ok(i, i.slave.exitInitializationMode)
    assert_logged(i, "exitInitializationMode called in state 'stepping'")


def fmu_start_time_not_finite(i: FmuInstance, fmu: ExtractedFmu) -> None:
    _ok(i, lambda: i.slave.setupExperiment(startTime=math.nan))
    assert_logged(i, "setupExperiment: start time nan is not finite; the FMU starts at 0")
    i.slave.enterInitializationMode()
    i.slave.exitInitializationMode()
    i.do_step(0.005)  # from 0


def fmu_loop_step_not_a_multiple(i: FmuInstance, fmu: ExtractedFmu) -> None:
    i.initialize()
    _discard(lambda: i.slave.doStep(0.0, 0.0037))
    assert_logged(i, "doStep refused: communication step 0.0037 s is not a whole multiple of "
                  "control_period = 0.005 s")
    i.do_step(0.005)


def fmu_loop_step_too_long(i: FmuInstance, fmu: ExtractedFmu) -> None:
    i.initialize()
    _discard(lambda: i.slave.doStep(0.0, 1e300))
    assert_logged(i, "more than 1000000 control periods of 0.005 s; split it into shorter steps")
    i.do_step(0.005)


def fmu_plant_step_too_long(i: FmuInstance, fmu: ExtractedFmu) -> None:
    i.initialize()
    i.set({"e_a": 22.0})
    _discard(lambda: i.slave.doStep(0.0, 1e300))
    assert_logged(i, "doStep refused: communication step 1e+300 s is longer than 100000 s, "
                  "the longest the plant takes with these parameters (range of validity); "
                  "split it into shorter steps")
    i.do_step(1e5)  # the longest step taken: the steady state of 22 V
    assert i.get(["omega2"])[0] == pytest.approx(47.3127, rel=1e-5)


def fmu_out_of_range(parameter: dict[str, float], text: str
                     ) -> Callable[[FmuInstance, ExtractedFmu], None]:
    """A plant parameter beyond the range of validity, set in initialization mode."""
    def calls(i: FmuInstance, fmu: ExtractedFmu) -> None:
        s = i.slave
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        i.set(parameter)
        _ok(i, s.exitInitializationMode)
        assert_logged(i, f"impossible parameters: {text}")
        for _ in range(2):
            _discard(lambda: s.doStep(0.0, 0.005))
            assert_logged(i, f"doStep refused: impossible parameters: {text}")
    return calls


def fmu_plant_step_not_finite(i: FmuInstance, fmu: ExtractedFmu) -> None:
    i.initialize()
    i.set({"e_a": 22.0})
    i.do_step(0.005)
    before = i.get(["theta1", "omega1", "theta2", "omega2", "i_d"])
    i.set({"e_a": 1e308})
    _discard(lambda: i.slave.doStep(0.005, 100.0))
    assert_logged(i, "doStep discarded: the state is not finite within a step of 100.0 s: "
                  "e_a = 1e+308 V and tau_d2 = 0.0 N.m held that long overflow float64; the "
                  "state is unchanged")
    assert i.get(["theta1", "omega1", "theta2", "omega2", "i_d"]) == before
    i.set({"e_a": 22.0})
    i.do_step(0.005)  # from where it was
    assert i.get(["omega1"])[0] > before[1]


def fmu_loop_step_not_finite(i: FmuInstance, fmu: ExtractedFmu) -> None:
    i.initialize(start_values={"omega_ref": 34.9})
    i.do_step(0.005)
    names = ["theta1", "omega1", "theta2", "omega2", "i_d", "e_a", "Kp"]
    before = i.get(names)
    i.set({"tau_d2": 1e308})
    _discard(lambda: i.slave.doStep(0.005, 0.05))
    assert_logged(i, "doStep discarded: the state is not finite within a step of 0.005 s: "
                  "e_a = ")
    assert i.get(names) == before  # plant and controller as they were
    i.set({"tau_d2": 0.0})
    i.do_step(0.005)


def fmu_controller_not_finite(i: FmuInstance, fmu: ExtractedFmu) -> None:
    i.initialize()
    i.do_step(0.005)
    before = i.get(["e_a", "Kp"])
    i.set({"omega_ref": 1e308, "omega2": -1e308})  # each finite, their difference is not
    _discard(lambda: i.slave.doStep(0.005, 0.005))
    assert_logged(i, "doStep discarded: the command or the PID state is not finite (e_a = ")
    assert i.get(["e_a", "Kp"]) == before
    i.set({"omega_ref": 1.0, "omega2": 0.0})
    i.do_step(0.005)


def fmu_encoder_parameter(values: dict[str, float], text: str
                          ) -> Callable[[FmuInstance, ExtractedFmu], None]:
    """An impossible EncoderSpeed parameter: logged at initialization, every step refused."""
    def calls(i: FmuInstance, fmu: ExtractedFmu) -> None:
        s = i.slave
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        i.set(values)
        _ok(i, s.exitInitializationMode)
        assert_logged(i, f"impossible parameters: {text}")
        _discard(lambda: s.doStep(0.0, 0.005))
        assert_logged(i, f"doStep refused: impossible parameters: {text}")
    return calls


def fmu_encoder_count_out_of_range(i: FmuInstance, fmu: ExtractedFmu) -> None:
    i.initialize(start_values={"gear_ratio": 19.0})
    i.do_step(0.005)
    i.set({"theta": 1e13})
    _discard(lambda: i.slave.doStep(0.005, 0.005))
    assert_logged(i, "doStep refused: theta = 10000000000000.0 rad is 1.20958e+17 counts from "
                  "the zero, beyond 2**53, where float64 counts stop being whole numbers")
    assert i.get(["omega"]) == [0.0]  # nothing changed ...
    i.set({"theta": 1.0})
    i.do_step(0.005)  # ... and a good angle is taken: one speed from the count at t = 0
    assert i.get(["omega"])[0] == pytest.approx(1.0 / 0.005, rel=1e-4)


def fmu_encoder_speed_not_finite(i: FmuInstance, fmu: ExtractedFmu) -> None:
    i.initialize()
    i.do_step(5e-324)  # a step the shell takes, which the next sample's speed divides by
    i.set({"theta": 1.0})
    _discard(lambda: i.slave.doStep(5e-324, 0.005))
    assert_logged(i, "doStep refused: the speed estimate is not finite (636 counts in 5e-324 s)")
    assert i.get(["omega"]) == [0.0]


def assert_logged(i: FmuInstance, text: str) -> None:
    """The instance logged ``text`` with status Error, naming model and instance; clear the log."""
    model = i.fmu.model_description.modelName
    errors = [e.message for e in i.log if e.status == 3]
    assert any(text in m and m.startswith(f"{model} '{i.name}': ") for m in errors), i.log
    i.log.clear()


# id -> (model, the calls and their checks)
FMU_CASES: dict[str, tuple[str, Callable[[FmuInstance, ExtractedFmu], None]]] = {
    "fmu-impossible-parameter": ("FlexibleJointPlant", fmu_impossible_parameter),
    "fmu-non-finite-input": ("FlexibleJointPlant", fmu_non_finite_input),
    "fmu-unknown-value-reference": ("FlexibleJointPlant", fmu_unknown_value_reference),
    "fmu-set-an-output": ("FlexibleJointPlant", fmu_set_an_output),
    "fmu-fixed-parameter-after-init": ("FlexibleJointPlant", fmu_fixed_parameter_after_init),
    "fmu-tunable-parameter-impossible": ("FuzzyPID", fmu_tunable_impossible),
    "fmu-step-before-initialization": ("FlexibleJointPlant", fmu_step_before_initialization),
    "fmu-step-after-terminate": ("FlexibleJointPlant", fmu_step_after_terminate),
    "fmu-step-size-not-positive": ("FlexibleJointPlant", fmu_step_size_not_positive),
    "fmu-time-mismatch": ("FlexibleJointPlant", fmu_time_mismatch),
    "fmu-non-real-get": ("FlexibleJointPlant", fmu_non_real_get),
    "fmu-non-real-set": ("FlexibleJointPlant", fmu_non_real_set),
    "fmu-lifecycle-out-of-order": ("FlexibleJointPlant", fmu_lifecycle_out_of_order),
    "fmu-start-time-not-finite": ("FlexibleJointPlant", fmu_start_time_not_finite),
    "fmu-loop-step-not-a-multiple": ("FlexibleJointLoop", fmu_loop_step_not_a_multiple),
    "fmu-loop-step-too-long": ("FlexibleJointLoop", fmu_loop_step_too_long),
    "fmu-plant-step-too-long": ("FlexibleJointPlant", fmu_plant_step_too_long),
    "fmu-encoder-counts-per-rev-not-whole": ("EncoderSpeed", fmu_encoder_parameter(
        {"counts_per_rev": 2.5}, "counts_per_rev = 2.5 must be a whole number >= 1 (counts per "
        "revolution of the encoder shaft)")),
    "fmu-encoder-gear-ratio-not-positive": ("EncoderSpeed", fmu_encoder_parameter(
        {"gear_ratio": -19.0}, "gear_ratio = -19.0 must be finite and > 0 (encoder shaft turns "
        "per joint turn)")),
    "fmu-encoder-smoothing-not-whole": ("EncoderSpeed", fmu_encoder_parameter(
        {"smoothing": 0.0}, "smoothing = 0.0 must be a whole number from 1 to 1000 (the number "
        "of speeds averaged)")),
    "fmu-encoder-offset-outside": ("EncoderSpeed", fmu_encoder_parameter(
        {"offset": 1.0}, "offset = 1.0 must be in [0, 1) (where the zero lies between two "
        "counts, in counts)")),
    "fmu-encoder-count-out-of-range": ("EncoderSpeed", fmu_encoder_count_out_of_range),
    "fmu-encoder-speed-not-finite": ("EncoderSpeed", fmu_encoder_speed_not_finite),
    "fmu-plant-out-of-range": ("FlexibleJointPlant", fmu_out_of_range(
        {"K": 1e30}, "K = 1e+30 must be at most 1.92e+05 N.m/rad with the other parameters "
        "as given: the spring's natural frequency")),
    "fmu-loop-out-of-range": ("FlexibleJointLoop", fmu_out_of_range(
        {"L": 1e-250}, "L = 1e-250 must be at least 2.32e-100 H with the other parameters "
        "as given: the fastest rate of eq. (10)")),
    "fmu-plant-step-not-finite": ("FlexibleJointPlant", fmu_plant_step_not_finite),
    "fmu-loop-step-not-finite": ("FlexibleJointLoop", fmu_loop_step_not_finite),
    "fmu-controller-not-finite": ("PID", fmu_controller_not_finite),
}


@pytest.mark.parametrize("case", list(FMU_CASES))
def test_bad_fmu_call(extracted, case) -> None:
    model, calls = FMU_CASES[case]
    fmu = extracted[model]
    instance = fmu.instantiate(case)
    try:
        calls(instance, fmu)
    finally:
        instance.slave.terminate()
        instance.slave.freeInstance()


# --- the table in docs/bad-inputs.md and this file ------------------------------------------

ALL_CASES = (SCENARIO_CASES, PARAMETER_CASES, CSV_CASES, RECORD_OPTION_CASES, CLI_CASES,
             CHECK_CASES, BASELINE_FILE_CASES, FMU_CASES)


def table_ids() -> list[str]:
    """The ids (first column) of the first table of :data:`PAGE`."""
    lines = PAGE.read_text(encoding="utf-8").splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    rows = list(itertools.takewhile(lambda line: line.startswith("|"), lines[start:]))
    assert rows[0].replace(" ", "").startswith("|id|input|commandorcall|whatyouget|"), rows[0]
    return [row.split("|")[1].strip().strip("`") for row in rows[2:]]


def test_the_docs_table_lists_exactly_these_cases() -> None:
    ids = table_ids()
    assert len(ids) == len(set(ids)), "an id appears twice in the table"
    here = [case for cases in ALL_CASES for case in cases]
    assert len(here) == len(set(here)), "an id is used twice in this file"
    assert set(ids) - set(here) == set(), "rows without a test"
    assert set(here) - set(ids) == set(), "tests without a row"
