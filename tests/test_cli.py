"""The ``flexjoint`` command as a user meets it: help, version, what it writes and builds."""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from flexjoint import __version__
from flexjoint.cli.main import build_parser, main

ROOT = Path(__file__).resolve().parents[1]


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    [action] = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(action.choices)


def _arguments() -> list[tuple[str, argparse.Action]]:
    return [(command, action) for command, parser in _subparsers().items()
            for action in parser._actions if not isinstance(action, argparse._HelpAction)]


@pytest.mark.parametrize("command, action", _arguments(),
                         ids=lambda x: x if isinstance(x, str) else (x.option_strings or
                                                                     [x.dest])[0])
def test_every_argument_has_a_help_that_states_its_default(command: str,
                                                          action: argparse.Action) -> None:
    assert action.help, f"flexjoint {command} {action.dest}: no help"
    has_default = action.default not in (None, False, [], argparse.SUPPRESS)
    if has_default and not isinstance(action, argparse._StoreTrueAction):
        assert "default" in action.help, f"flexjoint {command} {action.dest}: no default"


def test_every_subcommand_has_a_description_and_a_help_line() -> None:
    parser = build_parser()
    [action] = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    helps = {choice.dest: choice.help for choice in action._choices_actions}
    assert set(helps) == set(_subparsers())
    assert all(helps.values()), helps


def test_version(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip() == f"flexjoint {__version__}"


def test_export_ssp_and_plot_rules_say_what_they_wrote(fmu_dir: Path, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture) -> None:
    target = tmp_path / "loop.ssp"
    assert main(["export-ssp", str(ROOT / "scenarios" / "fig8_step.toml"), "--run", "pid",
                 "-o", str(target), "--fmu-dir", str(fmu_dir)]) == 0
    assert capsys.readouterr().out.strip() == f"written: {target}"
    assert main(["plot-rules", "-o", str(tmp_path / "rules")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines and all(line.startswith(f"written: {tmp_path / 'rules'}") for line in lines)
    assert all(Path(line.removeprefix("written: ")).is_file() for line in lines)


def test_a_command_run_elsewhere_says_where_it_builds_the_fmus(tmp_path: Path) -> None:
    """From a folder of the user's, the plant FMU is built into ./fmus: stderr says so."""
    scenario = tmp_path / "step.toml"
    shutil.copy(ROOT / "scenarios" / "id_step_22V.toml", scenario)
    text = scenario.read_text().replace("stop_time = 10.0", "stop_time = 0.05")
    scenario.write_text(text)
    command = [sys.executable, "-m", "flexjoint", "run", "step.toml", "-o", "out"]
    done = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300,
                          check=False)
    assert done.returncode == 0, done.stderr
    note = f"flexjoint run: building FlexibleJointPlant.fmu into {tmp_path / 'fmus'}/"
    assert note in done.stderr
    assert (tmp_path / "fmus" / "FlexibleJointPlant.fmu").is_file()
    again = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300,
                           check=False)
    assert again.returncode == 0 and "building" not in again.stderr
