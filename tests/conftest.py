"""Shared fixtures: the FMUs built once per test session into a temporary folder."""

from __future__ import annotations

from pathlib import Path

import pytest

from flexjoint.build import build_fmu, specs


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
