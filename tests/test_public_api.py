"""The public API: ``import flexjoint`` gives every user-facing name, each documented."""

from __future__ import annotations

import inspect
import subprocess
import sys

import pytest

import flexjoint

FUNCTIONS = [name for name in flexjoint.__all__
             if inspect.isfunction(getattr(flexjoint, name, None))]
CLASSES = [name for name in flexjoint.__all__ if inspect.isclass(getattr(flexjoint, name, None))]


def test_every_public_name_resolves_and_is_listed_by_dir() -> None:
    assert len(FUNCTIONS) >= 10 and len(CLASSES) >= 10
    assert set(flexjoint.__all__) <= set(dir(flexjoint))
    with pytest.raises(AttributeError, match="no attribute 'nothing_here'"):
        _ = flexjoint.nothing_here


def test_importing_the_package_loads_no_numerical_library() -> None:
    code = "import sys, flexjoint; print(sorted({'numpy', 'fmpy', 'scipy'} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


@pytest.mark.parametrize("name", FUNCTIONS)
def test_public_functions_have_numpydoc_sections_for_their_parameters(name: str) -> None:
    function = getattr(flexjoint, name)
    doc = inspect.getdoc(function) or ""
    parameters = [p for p in inspect.signature(function).parameters
                  if p not in ("self", "cls")]
    assert doc, f"{name} has no docstring"
    if parameters:
        assert "Parameters\n----------" in doc, f"{name}: no Parameters section"
        documented = {name.strip() for line in doc.splitlines() if " : " in line
                      for name in line.split(" : ")[0].split(",")}
        undocumented = [p for p in parameters if p not in documented]
        assert not undocumented, f"{name}: parameters not documented: {undocumented}"
    assert "Returns\n-------" in doc or "Raises\n------" in doc, f"{name}: no Returns section"


@pytest.mark.parametrize("name", CLASSES)
def test_public_classes_say_what_they_are(name: str) -> None:
    assert (inspect.getdoc(getattr(flexjoint, name)) or "").strip(), f"{name} has no docstring"


def test_the_version_is_the_installed_distributions() -> None:
    from importlib import metadata

    assert flexjoint.__version__ == metadata.version("flexjoint")
