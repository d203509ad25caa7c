"""The pytest plugin (``pytest11`` entry point): ``pytest FOLDER`` on scenario files.

Each case runs the real ``pytest`` command in a child process on a folder of scenario files,
as a user's CI would, and reads its report: the items collected (one per run x requirement,
and per baseline signal with ``--flexjoint-baseline``), the outcome counts, the failure
report (measured against bound), the exit status.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from test_scenario_tests import LOOP, ONE_FAILS

from flexjoint.cli.main import main

ROOT = Path(__file__).resolve().parents[1]


def pytest_on(folder: Path, fmu_dir: Path, *options: str) -> subprocess.CompletedProcess:
    """``python -m pytest FOLDER`` in the folder, with its own rootdir and no cache."""
    return subprocess.run(
        [sys.executable, "-m", "pytest", str(folder), f"--rootdir={folder}",
         "-p", "no:cacheprovider", f"--flexjoint-fmu-dir={fmu_dir}", *options],
        cwd=folder, capture_output=True, text=True, timeout=300, check=False)


def test_one_failing_and_two_holding_requirements(tmp_path, fmu_dir) -> None:
    (tmp_path / "checked.toml").write_text(ONE_FAILS)
    (tmp_path / "no_checks.toml").write_text(LOOP.replace('"checked"', '"no_checks"'))
    (tmp_path / "settings.toml").write_text('[tool]\nrequirements = ["not a scenario"]\n')
    listed = pytest_on(tmp_path, fmu_dir, "--collect-only", "-q")
    assert listed.returncode == 0, listed.stdout + listed.stderr
    assert [line for line in listed.stdout.splitlines() if "::" in line] == [
        "checked.toml::fuzzy_pid::settling_time_s<=0.3",
        "checked.toml::pid::little overshoot",
        "checked.toml::pid::plant.e_a<=20 V"]
    done = pytest_on(tmp_path, fmu_dir)
    assert done.returncode == 1, done.stdout + done.stderr
    assert done.stdout.splitlines()[-1].strip("= ").startswith("1 failed, 2 passed in ")
    assert "FAILED checked.toml::pid::plant.e_a<=20 V - measured max 24 V against <= 20 V" \
        in done.stdout
    report = done.stdout[done.stdout.index("= FAILURES ="):]
    assert "plant.e_a outside <= 20 V in " in report and "first at 0.005 s (24 V)" in report
    assert f"({tmp_path / 'checked.toml'}: requirements[3], run pid)" in report
    assert "Traceback" not in done.stdout + done.stderr


@pytest.mark.slow
def test_baseline_items_with_the_option(tmp_path, fmu_dir, capsys) -> None:
    path = tmp_path / "checked.toml"
    path.write_text(ONE_FAILS)
    base = tmp_path.parent / f"{tmp_path.name}-baselines"
    assert main(["test", str(path), "-o", str(tmp_path.parent / f"{tmp_path.name}-out"),
                 "--fmu-dir", str(fmu_dir), "--save-baseline", str(base)]) == 1
    capsys.readouterr()
    done = pytest_on(tmp_path, fmu_dir, f"--flexjoint-baseline={base}", "-v")
    assert done.returncode == 1, done.stdout + done.stderr
    assert "checked.toml::fuzzy_pid::baseline plant.omega2 PASSED" in done.stdout
    assert "checked.toml::pid::baseline plant.omega2 PASSED" in done.stdout
    assert done.stdout.splitlines()[-1].strip("= ").startswith("1 failed, 4 passed in ")
    path.write_text(ONE_FAILS.replace("[runs.fuzzy_pid]",
                                      "[parameters]\nplant.K = 0.0018849\n\n[runs.fuzzy_pid]"))
    stiffer = pytest_on(tmp_path, fmu_dir, f"--flexjoint-baseline={base}")
    assert stiffer.returncode == 1
    assert stiffer.stdout.splitlines()[-1].strip("= ").startswith("3 failed, 2 passed in ")
    failures = stiffer.stdout.split("short test summary info")[0]  # its lines follow the width
    assert failures.count("plant.omega2 outside the tube in") == 2


@pytest.mark.slow
def test_a_bad_scenario_is_a_collection_error_naming_file_and_key(tmp_path, fmu_dir) -> None:
    (tmp_path / "bad.toml").write_text(ONE_FAILS.replace('metric = "overshoot_pct"',
                                                         'metric = "overshoot"'))
    done = pytest_on(tmp_path, fmu_dir)
    assert done.returncode == 2, done.stdout + done.stderr
    assert (f"{tmp_path / 'bad.toml'}: requirements[2].metric: unknown metric 'overshoot'"
            in done.stdout)
    assert "Traceback" not in done.stdout


@pytest.mark.slow
def test_the_shipped_scenarios_hold(fmu_dir) -> None:
    done = subprocess.run([sys.executable, "-m", "pytest", "scenarios/", "-p",
                           "no:cacheprovider", f"--flexjoint-fmu-dir={fmu_dir}", "-q"],
                          cwd=ROOT, capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stdout + done.stderr
    listed = subprocess.run([sys.executable, "-m", "pytest", "scenarios/", "-p",
                             "no:cacheprovider", f"--flexjoint-fmu-dir={fmu_dir}", "-q",
                             "--collect-only"], cwd=ROOT, capture_output=True, text=True,
                            timeout=300, check=False)
    items = [line for line in listed.stdout.splitlines() if "::" in line]
    scenarios = {Path(item.split("::")[0]).name for item in items}
    assert {"fig8_step.toml", "fig9a_step_disturbance.toml", "fig9b_white_noise.toml",
            "fig10_rig.toml"} <= scenarios, scenarios
    assert done.stdout.splitlines()[-1].startswith(f"{len(items)} passed in ")  # every one
