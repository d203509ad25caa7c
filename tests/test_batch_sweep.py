"""flexjoint sweep --engine batch: the FMU engine's tables from the model cores, in chunks.

The reference is the FMU engine (the FMUs through the master) on the same samples.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest

from flexjoint.cli.main import main
from flexjoint.cli.ranges import parse_vary
from flexjoint.scenarios.runner import prepare
from flexjoint.studies.batch_runs import exact_start_values
from flexjoint.studies.executors import LocalPool, run_in_process
from flexjoint.studies.sweep import make_plan, nominal_value, sample_table

ROOT = Path(__file__).resolve().parents[1]


def _short(folder: Path, source: str, stop: float) -> Path:
    """A shipped scenario cut to ``stop`` seconds (same runs, wiring and events)."""
    text = (ROOT / "scenarios" / source).read_text()
    for old in ("stop_time = 10.0", "stop_time = 5.0"):
        text = text.replace(old, f"stop_time = {stop}")
    path = folder / source
    path.write_text(text)
    return path


def _sweep(scenario: Path, out: Path, fmu_dir: Path, *options: str) -> dict:
    code = main(["sweep", str(scenario), "--vary", "plant.K=0.7:1.3", "--vary",
                 "plant.J2=0.7:1.3", "--in-process", "--fmu-dir", str(fmu_dir), "-o",
                 str(out), *options])
    assert code == 0
    with (out / "samples.csv").open() as stream:
        rows = list(csv.DictReader(stream))
    return {"rows": rows, "summary": json.loads((out / "summary.json").read_text())}


def _assert_same_metrics(batch: dict, fmu: dict) -> None:
    """Every metric of every sample equal to 1e-9 relative (an empty cell in both)."""
    assert batch["rows"][0].keys() == fmu["rows"][0].keys()
    for ours, theirs in zip(batch["rows"], fmu["rows"], strict=True):
        for column, value in theirs.items():
            if value in ("", ours[column]):
                assert ours[column] == value, column
                continue
            assert math.isclose(float(ours[column]), float(value), rel_tol=1e-9), column
    assert batch["summary"]["runs"].keys() == fmu["summary"]["runs"].keys()


@pytest.mark.slow
def test_the_batch_engine_equals_the_fmu_engine_on_fig9a(fmu_dir: Path, tmp_path: Path) -> None:
    """The issue's command: 24 samples of Fig. 9a over +-30 % of K and J2."""
    scenario = ROOT / "scenarios" / "fig9a_step_disturbance.toml"
    batch = _sweep(scenario, tmp_path / "batch", fmu_dir, "--samples", "24", "--engine", "batch")
    fmu = _sweep(scenario, tmp_path / "fmu", fmu_dir, "--samples", "24")
    _assert_same_metrics(batch, fmu)
    assert batch["summary"] == fmu["summary"]


@pytest.mark.parametrize("source, stop", [
    pytest.param("fig8_step.toml", 1.0, marks=pytest.mark.slow),
    pytest.param("fig9b_white_noise.toml", 2.6, marks=pytest.mark.slow),
    ("fig9a_step_disturbance.toml", 2.4)])
def test_the_batch_engine_equals_the_fmu_engine(fmu_dir: Path, tmp_path: Path, source: str,
                                                stop: float) -> None:
    """Fig. 8's three runs (the uncontrolled joint's steady-state voltage from each lane's
    plant), Fig. 9b's noise (new for every sample) and Fig. 9a's load step, cut short."""
    scenario = _short(tmp_path, source, stop)
    batch = _sweep(scenario, tmp_path / "batch", fmu_dir, "--samples", "5", "--engine", "batch")
    fmu = _sweep(scenario, tmp_path / "fmu", fmu_dir, "--samples", "5")
    _assert_same_metrics(batch, fmu)


def test_batch_results_do_not_depend_on_the_chunks_or_the_executor(fmu_dir: Path,
                                                                   tmp_path: Path) -> None:
    scenario = _short(tmp_path, "fig9b_white_noise.toml", 2.5)
    [(loaded, infos)] = prepare([scenario], fmu_dir)
    variations = [parse_vary("plant.K=0.7:1.3"), parse_vary("plant.f2=0.5:1.5")]
    nominals = [nominal_value(loaded, infos, v.name) for v in variations]
    values = sample_table(variations, nominals, 7, seed=2)
    exact = exact_start_values(infos)
    names = [v.name for v in variations]

    def results(chunk: int, pool: bool = False) -> list:
        plan = make_plan(loaded, exact, names, values, engine="batch", chunk=chunk)
        done = LocalPool(2).run(plan) if pool else run_in_process(plan)
        return [(r.index, r.metrics, r.error) for r in done]

    one_batch = results(7)
    assert results(1) == one_batch
    assert results(3) == one_batch
    assert results(2, pool=True) == one_batch
