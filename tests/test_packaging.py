"""What pip installs: one top-level package, ``flexjoint``, that works as a wheel too."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(out),
                    str(ROOT)], check=True, capture_output=True, timeout=600)
    [built] = out.glob("flexjoint-*.whl")
    return built


@pytest.mark.slow
def test_the_wheel_holds_one_top_level_package_with_the_fmu_sources(wheel: Path) -> None:
    with zipfile.ZipFile(wheel) as archive:
        names = archive.namelist()
    top = {name.split("/")[0] for name in names if ".dist-info/" not in name}
    assert top == {"flexjoint"}, top
    for needed in ("flexjoint/fmu/plant/core.py", "flexjoint/fmu/controller/table1.txt",
                   "flexjoint/fmu/loop/closed_loop.py", "flexjoint/fmu/shell.py"):
        assert needed in names, needed


@pytest.mark.slow
def test_the_installed_wheel_imports_its_cores_and_builds_an_fmu(wheel: Path,
                                                                 tmp_path: Path) -> None:
    """Installed from the wheel alone (no checkout on the path): the cores are
    ``flexjoint.fmu.*``, ``plant_src`` is not importable, and the build bundles from there."""
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--quiet", "--target",
                    str(target), str(wheel)], check=True, capture_output=True, timeout=600)
    code = (
        "import importlib.util, flexjoint.fmu.plant.core as core\n"
        "from flexjoint.build import build_fmu, specs\n"
        "print(core.__file__)\n"
        "print(importlib.util.find_spec('plant_src'), importlib.util.find_spec('controller_src'))\n"
        "print(build_fmu(specs()['PID'], 'fmus'))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(target)}
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    core_file, missing, fmu = done.stdout.splitlines()
    assert Path(core_file).is_relative_to(target)
    assert missing == "None None"
    import fmpy

    result = fmpy.simulate_fmu(str(tmp_path / fmu), stop_time=0.05, output_interval=0.005)
    assert len(result) == 11


def test_a_checkout_maps_the_source_folders_into_the_package(tmp_path: Path) -> None:
    """Run from a checkout with nothing installed: the same names resolve to the folders."""
    code = ("import flexjoint.fmu.plant.core as p, flexjoint.fmu.controller.fuzzy as c\n"
            "print(p.__file__); print(c.__file__)")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    without_site = f"import sys; sys.path[:0] = [{str(ROOT)!r}] + {sys.path[1:]!r}; exec({code!r})"
    done = subprocess.run([sys.executable, "-S", "-c", without_site], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    plant, controller = done.stdout.splitlines()
    assert Path(plant) == ROOT / "plant_src" / "core.py"
    assert Path(controller) == ROOT / "controller_src" / "fuzzy.py"
