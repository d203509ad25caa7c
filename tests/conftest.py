"""Shared fixtures: the FMUs built once per test session into a temporary folder."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from flexjoint.build import build_fmu, specs
from flexjoint.process_exit import exit_at_interpreter_exit


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with every FMU freshly built from the working tree's sources."""
    out = tmp_path_factory.mktemp("fmus")
    for spec in specs().values():
        build_fmu(spec, out)
    return out


@pytest.fixture(scope="session")
def plant_fmu(fmu_dir: Path) -> Path:
    """The plant FMU with its default parameters."""
    return fmu_dir / "FlexibleJointPlant.fmu"



_STATUS: list[int] = []


def pytest_configure(config: pytest.Config) -> None:
    """When this process is the ``pytest`` command, end it without pythonfmu's faulty native
    teardown (:mod:`flexjoint.process_exit`): it hosted the FMUs, and its C exit handlers
    could abort it after every test passed.  Not when pytest runs inside another program."""
    if _is_the_pytest_command():
        exit_at_interpreter_exit(lambda: _STATUS[-1] if _STATUS else None)


def pytest_sessionfinish(session: pytest.Session) -> None:
    """Keep the session's exit status for the end of the process."""
    _STATUS.append(int(session.exitstatus))


def _is_the_pytest_command() -> bool:
    program = Path(sys.argv[0])
    return program.name in ("pytest", "py.test") or (
        program.name == "__main__.py" and program.parent.name == "pytest")
