"""Shared fixtures: the FMUs built once per test session into a temporary folder."""

from __future__ import annotations

from pathlib import Path

import pytest

from flexjoint.build import build_fmu, specs
from flexjoint.process_exit import exit_now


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


_SESSION: list[pytest.Session] = []


def pytest_sessionfinish(session: pytest.Session) -> None:
    """Keep the session, whose exit status :func:`pytest_unconfigure` ends the process with."""
    _SESSION.append(session)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config: pytest.Config) -> None:
    """End the test process without pythonfmu's faulty native teardown (process_exit).

    This process hosted the FMUs; its C exit handlers could abort it after every test passed.
    The last hook: the reports are written by now.
    """
    if _SESSION and not hasattr(config, "workerinput"):
        exit_now(int(_SESSION[-1].exitstatus))
