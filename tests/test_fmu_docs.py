"""What each FMU carries for other tools: documentation/index.html and requirements.txt."""

from __future__ import annotations

import zipfile
from html.parser import HTMLParser

import pytest

from flexjoint.build import SPEC_FACTORIES, specs
from flexjoint.interop.fmu_docs import module_docstring

MODELS = list(SPEC_FACTORIES)


class _Table(HTMLParser):
    """Collects the cells of the page's table rows and the text of its <pre> blocks."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[list[str]] = []
        self.pre: list[str] = []
        self._cell: list[str] | None = None
        self._in_pre = False

    def handle_starttag(self, tag: str, attrs: list) -> None:
        if tag == "tr":
            self.rows.append([])
        elif tag == "td":
            self._cell = []
        elif tag == "pre":
            self._in_pre = True
            self.pre.append("")

    def handle_endtag(self, tag: str) -> None:
        if tag == "td" and self._cell is not None:
            self.rows[-1].append("".join(self._cell))
            self._cell = None
        elif tag == "pre":
            self._in_pre = False

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)
        if self._in_pre:
            self.pre[-1] += data


@pytest.mark.parametrize("model", MODELS)
def test_documentation_lists_every_variable_with_its_unit_and_start(fmu_dir, model):
    with zipfile.ZipFile(fmu_dir / f"{model}.fmu") as archive:
        page = archive.read("documentation/index.html").decode("utf-8")
    parser = _Table()
    parser.feed(page)
    rows = {cells[0]: cells for cells in parser.rows if cells}
    spec = specs()[model]
    assert set(rows) == {row.name for row in spec.variables}
    for name, causality, variability, unit, description in spec.variables:
        assert rows[name][1:4] == [causality, variability, unit]
        assert rows[name][5] == description
        if causality == "parameter":
            assert float(rows[name][4]) == spec.defaults[name]
    assert parser.pre == [module_docstring(path) for path in spec.equation_files()]


@pytest.mark.parametrize("model", MODELS)
def test_requirements_are_where_pythonfmu_deploy_reads_them(fmu_dir, model):
    with zipfile.ZipFile(fmu_dir / f"{model}.fmu") as archive:
        assert archive.read("resources/requirements.txt").decode().split() == ["numpy"]
