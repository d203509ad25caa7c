"""docs/verdict.py: its tables against the sweeps' samples.csv and the runs' metrics.json, its
figures, and the difference column's arithmetic."""

from __future__ import annotations

import csv
import importlib.util
import json
import struct
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = 8


def _load() -> ModuleType:
    spec = importlib.util.spec_from_file_location("docs_verdict", ROOT / "docs" / "verdict.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["docs_verdict"] = module  # dataclasses look their module up while they build
    spec.loader.exec_module(module)
    return module


verdict = _load()


NEVER = 1e300
"""An empty cell of samples.csv (no such time): greater than every time, as the summary
counts it."""


def _column(folder: Path, name: str) -> np.ndarray:
    """A column of samples.csv, an empty cell as :data:`NEVER`."""
    with (folder / "samples.csv").open(newline="") as stream:
        return np.array([float(row[name]) if row[name] else NEVER
                         for row in csv.DictReader(stream)])


def _number(value: float) -> str:
    return verdict.number(None if value >= NEVER * 1e-10 else float(value))


def _cells(table: str) -> dict[str, list[str]]:
    """The rows of a markdown table by their first cell."""
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in table.splitlines()[2:]]
    return {row[0]: row[1:] for row in rows}


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def test_the_difference_column() -> None:
    assert verdict.relative_difference(0.9, 1.0, "s") == "-10.0 % (-0.100 s)"
    assert verdict.relative_difference(3.88, 4.2, "%") == "-7.6 % (-0.320 pt)"
    assert verdict.relative_difference(0.35, 0.05, "%") == "+600 % (+0.300 pt)"
    assert verdict.relative_difference(0.3, 0.0, "%") == "+0.300 pt (PID 0)"
    assert verdict.relative_difference(0.0, 0.0, "%") == "0"
    assert verdict.relative_difference(None, 0.2, "s") == "n/a"
    assert [verdict.number(v) for v in (3578.7, 0.08555, 0.189, 8.564, 0, None, 6.24e-12)] == [
        "3579", "0.0856", "0.189", "8.56", "0", "never", "6.2e-12"]


@pytest.mark.slow
def test_the_tables_are_the_sweeps_and_the_nominal_runs(fmu_dir: Path, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture) -> None:
    """Every median, percentile and spec fraction printed is that of the samples in the
    sweep's samples.csv, every nominal value that of the run's metrics.json; one PNG per
    study."""
    nominal, studies, figures = verdict.verdict(SAMPLES, tmp_path / "out", tmp_path / "plots",
                                                in_process=True, fmu_dir=fmu_dir)
    printed = capsys.readouterr().out
    assert [f.name for f in figures] == ["verdict_KJ2.png", "verdict_friction.png"]
    for figure in figures:
        width, height = _png_size(figure)
        assert width >= 1000 and height >= 800
    for study in verdict.STUDIES:
        sweeps = studies[study.key]
        table = verdict.metrics_table(study, sweeps, nominal)
        assert table in printed
        rows = _cells(table)
        assert len(rows) == len(verdict.ROWS)
        for row in verdict.ROWS:
            folder = tmp_path / "out" / f"{study.key}_{row.case}"
            scenario = json.loads((tmp_path / "out" / "nominal" / _scenario(row.case)
                                   / "metrics.json").read_text())
            cells = rows[f"{row.label} [{row.unit}]"]
            for position, run in enumerate(verdict.RUNS):
                data = _column(folder, f"{run}.{row.metric}")
                assert len(data) == SAMPLES
                p5, median, p95 = np.percentile(data, [5, 50, 95])
                assert np.median(data) == median
                assert verdict.statistics(sweeps[row.case], run, row.metric)["median"] == (
                    None if median >= NEVER * 1e-10 else pytest.approx(median))
                assert cells[2 * position] == verdict.number(scenario["runs"][run][row.metric])
                assert cells[2 * position + 1].startswith(
                    f"{_number(median)} [{_number(p5)}, {_number(p95)}]")
        lines = verdict.specs_table(sweeps, nominal).splitlines()
        assert "\n".join(lines) in printed
        for case in verdict.CASES:
            folder = tmp_path / "out" / f"{study.key}_{case.key}"
            every = {run: np.ones(SAMPLES, dtype=bool) for run in verdict.RUNS}
            for spec in case.specs:
                counted = []
                for run in verdict.RUNS:
                    meets = _column(folder, f"{run}.{spec.metric}") <= spec.bound
                    every[run] &= meets
                    counted.append(verdict.percent(meets.sum() / SAMPLES))
                [line] = [line for line in lines if line.startswith(
                    f"| {case.title} | {spec.text()} | ")]
                assert line.split(" | ")[2:4] == counted
            if len(case.specs) > 1:
                [line] = [line for line in lines if line.startswith(f"| {case.title} | all ")]
                assert line.split(" | ")[2:4] == [verdict.percent(every[run].sum() / SAMPLES)
                                                  for run in verdict.RUNS]


def _scenario(case: str) -> str:
    [found] = [c for c in verdict.CASES if c.key == case]
    return found.path.stem
