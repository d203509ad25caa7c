"""Output folders keep what the user put there: every writing command, a user file, ``-o .``.

Each command that writes a folder goes through :func:`flexjoint.atomic.write_folder_atomically`:
into a new folder or its own (marked) one; a folder holding anything else is refused with exit
2 naming it and what is in it, nothing written, no staging folder left; ``--overwrite`` writes
beside the user's files and never over them.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import pytest

from flexjoint.atomic import MARKER
from flexjoint.cli.main import main
from flexjoint.interop.cross_check import model_folder

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = """
name = "small"
stop_time = 0.2
step_size = 0.005

[fmus]
plant = "FlexibleJointPlant"
controller = "PID"

[connections]
"plant.e_a" = "controller.e_a"
"controller.omega2" = "plant.omega2"
"controller.omega1" = "plant.omega1"

[inputs]
plant.tau_d2 = 0.0

[setpoint]
input = "controller.omega_ref"
value = 2000.0
unit = "deg/s"

[metrics]
output = "plant.omega2"

[runs.pid]
"""


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> Path:
    """A scenario and a rig record that every command below can work on."""
    folder = tmp_path_factory.mktemp("inputs")
    (folder / "small.toml").write_text(SCENARIO)
    assert main(["experiment", "-o", str(folder / "record.csv"), "--duration", "2",
                 "--fmu-dir", str(fmu_dir)]) == 0
    return folder


# command -> (argv given the output place and the inputs, the folder it writes there)
Command = Callable[[str, Path, Path], list[str]]
COMMANDS: dict[str, tuple[Command, Callable[[Path], Path]]] = {
    "run": (lambda out, inputs, fmus: ["run", str(inputs / "small.toml"), "-o", out,
                                       "--fmu-dir", str(fmus)],
            lambda out: out / "small"),
    "test": (lambda out, inputs, fmus: ["test", str(inputs / "small.toml"), "-o", out,
                                        "--fmu-dir", str(fmus)],
             lambda out: out / "small"),
    "test-save-baseline": (lambda out, inputs, fmus: [
        "test", str(inputs / "small.toml"), "-o", str(inputs / "results"), "--fmu-dir",
        str(fmus), "--save-baseline", out], lambda out: out / "small"),
    "sweep": (lambda out, inputs, fmus: ["sweep", str(inputs / "small.toml"), "--vary",
                                         "plant.K=0.9:1.1", "--samples", "2", "--in-process",
                                         "-o", out, "--fmu-dir", str(fmus)],
              lambda out: out),
    "identify-plot": (lambda out, inputs, fmus: ["identify", str(inputs / "record.csv"), "-o",
                                                 str(inputs / "record_params.toml"), "--plot",
                                                 out],
                      lambda out: out),
    "build-cross-check": (lambda out, inputs, fmus: ["build", "--only", "PID", "-o",
                                                     str(inputs / "fmus"), "--cross-check", out],
                          lambda out: model_folder(out, "PID")),
}


def _status(command: str, out: str, work: Path, fmu_dir: Path, *extra: str) -> int:
    argv, _ = COMMANDS[command]
    return main([*argv(out, work, fmu_dir), *extra])


def _staging_left(*folders: Path) -> list[Path]:
    return [p for folder in folders if folder.is_dir() for p in folder.iterdir()
            if ".partial" in p.name or ".old-" in p.name]


@pytest.mark.parametrize("command", COMMANDS)
def test_a_users_file_in_the_output_folder_is_never_lost(command: str, work: Path,
                                                          fmu_dir: Path, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "out"
    target = COMMANDS[command][1](out)
    target.mkdir(parents=True)
    (target / "notes.md").write_text("my notes")
    assert _status(command, str(out), work, fmu_dir) == 2
    err = capsys.readouterr().err
    assert f"{target}: the folder holds files flexjoint did not write (notes.md)" in err
    assert "--overwrite" in err and "Traceback" not in err
    assert sorted(p.name for p in target.iterdir()) == ["notes.md"]
    assert not _staging_left(target, target.parent)

    assert _status(command, str(out), work, fmu_dir, "--overwrite") in (0, 1)
    assert (target / "notes.md").read_text() == "my notes"
    written = sorted(p.name for p in target.iterdir())
    assert MARKER in written and len(written) > 2, written
    assert not _staging_left(target, target.parent)
    # the folder is not the tool's alone, so a plain rerun is refused again, still harmless
    assert _status(command, str(out), work, fmu_dir) == 2
    assert (target / "notes.md").read_text() == "my notes"


@pytest.mark.parametrize("command", COMMANDS)
def test_output_into_the_current_folder(command: str, work: Path, fmu_dir: Path,
                                        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                        capsys: pytest.CaptureFixture) -> None:
    """``-o .``: commands that make a folder below it just do; those whose output folder is
    the current folder itself refuse it (exit 2), and write beside its files with
    ``--overwrite``; no staging folder is left either way."""
    here = tmp_path / "here"
    here.mkdir()
    (here / "mine.txt").write_text("mine")
    monkeypatch.chdir(here)
    target = COMMANDS[command][1](Path("."))
    status = _status(command, ".", work, fmu_dir)
    if target.resolve() == here:
        assert status == 2
        assert ".: the folder holds files flexjoint did not write (mine.txt)" in \
            capsys.readouterr().err
        assert sorted(os.listdir(here)) == ["mine.txt"]
        assert _status(command, ".", work, fmu_dir, "--overwrite") in (0, 1)
    else:
        assert status in (0, 1)
    assert (here / "mine.txt").read_text() == "mine"
    assert (target / MARKER).is_file()
    assert not _staging_left(here, here.parent, target)


def test_a_rerun_replaces_the_tools_own_outputs_whole(work: Path, fmu_dir: Path,
                                                      tmp_path: Path) -> None:
    """The tool's own folder is rewritten: an output the new run no longer makes is gone."""
    out = tmp_path / "out"
    two_runs = SCENARIO + '\n[runs.again]\nparameters = { "controller.Kp0" = 1.0 }\n'
    (tmp_path / "small.toml").write_text(two_runs)
    assert main(["run", str(tmp_path / "small.toml"), "-o", str(out), "--fmu-dir",
                 str(fmu_dir)]) == 0
    assert (out / "small" / "again.csv").is_file()
    assert main(["run", str(work / "small.toml"), "-o", str(out), "--fmu-dir",
                 str(fmu_dir)]) == 0
    assert not (out / "small" / "again.csv").exists()
    assert (out / "small" / "pid.csv").is_file()
