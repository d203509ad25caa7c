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
from flexjoint.studies.batch_runs import exact_start_values, unsupported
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


PLANT_VARY = ("--vary", "plant.K=0.7:1.3", "--vary", "plant.J2=0.7:1.3")
RIG_VARY = ("--vary", "enc2.counts_per_rev=abs:1000,2000,4000,8000,16000", "--vary",
            "enc2.smoothing=abs:1,2,3,4,6,8", "--vary", "enc1.offset=abs:0:0.999")


def _sweep(scenario: Path, out: Path, fmu_dir: Path, *options: str,
           vary: tuple[str, ...] = PLANT_VARY) -> dict:
    code = main(["sweep", str(scenario), *vary, "--in-process", "--fmu-dir", str(fmu_dir),
                 "-o", str(out), *options])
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
    _assert_close(batch["summary"], fmu["summary"], "summary")


def _assert_close(ours: object, theirs: object, where: str) -> None:
    """Two summaries alike: numbers to 1e-9 relative (the fuzzy PID's lanes may differ from
    the FMUs in the last bits, numpy's exp), everything else equal."""
    if isinstance(theirs, dict):
        assert isinstance(ours, dict) and ours.keys() == theirs.keys(), where
        for key, value in theirs.items():
            _assert_close(ours[key], value, f"{where}.{key}")
    elif isinstance(theirs, list):
        assert isinstance(ours, list) and len(ours) == len(theirs), where
        for k, (a, b) in enumerate(zip(ours, theirs)):
            _assert_close(a, b, f"{where}[{k}]")
    elif isinstance(theirs, float) and not isinstance(ours, bool):
        assert isinstance(ours, (int, float)), where
        assert math.isclose(ours, theirs, rel_tol=1e-9), (where, ours, theirs)
    else:
        assert ours == theirs, where


@pytest.mark.slow
def test_the_batch_engine_equals_the_fmu_engine_on_fig9a(fmu_dir: Path, tmp_path: Path) -> None:
    """The issue's command: 24 samples of Fig. 9a over +-30 % of K and J2."""
    scenario = ROOT / "scenarios" / "fig9a_step_disturbance.toml"
    batch = _sweep(scenario, tmp_path / "batch", fmu_dir, "--samples", "24", "--engine", "batch")
    fmu = _sweep(scenario, tmp_path / "fmu", fmu_dir, "--samples", "24")
    _assert_same_metrics(batch, fmu)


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


@pytest.mark.parametrize("source, stop", [
    ("fig10_rig.toml", 1.5), ("fig10_rig_disturbance.toml", 2.6)])
def test_the_batch_engine_equals_the_fmu_engine_on_the_rig(fmu_dir: Path, tmp_path: Path,
                                                           source: str, stop: float) -> None:
    """The rig's sensing sweep: encoder II's counts per revolution and smoothing (lists of
    whole numbers), encoder I's offset and the plant's K, both controllers: the same
    samples.csv and summary.json on both engines."""
    scenario = _short(tmp_path, source, stop)
    vary = (*RIG_VARY, "--vary", "plant.K=0.7:1.3")
    batch = _sweep(scenario, tmp_path / "batch", fmu_dir, "--samples", "6", "--engine",
                   "batch", "--chunk", "4", vary=vary)
    fmu = _sweep(scenario, tmp_path / "fmu", fmu_dir, "--samples", "6", vary=vary)
    _assert_same_metrics(batch, fmu)
    assert len({row["enc2.smoothing"] for row in batch["rows"]}) == 6


def test_a_sample_the_encoder_refuses_fails_alike_on_both_engines(fmu_dir: Path,
                                                                   tmp_path: Path) -> None:
    """Encoder I at 1e15 counts per revolution passes 2**53 counts: the sample fails with
    the encoder FMU's words on both engines, the other sample runs."""
    scenario = _short(tmp_path, "fig10_rig.toml", 1.0)
    vary = ("--vary", "enc1.counts_per_rev=abs:4000,1e15")
    batch = _sweep(scenario, tmp_path / "batch", fmu_dir, "--samples", "2", "--engine",
                   "batch", vary=vary)
    fmu = _sweep(scenario, tmp_path / "fmu", fmu_dir, "--samples", "2", vary=vary)
    _assert_same_metrics(batch, fmu)
    ran, refused = sorted(row["error"] for row in batch["rows"])
    assert ran == "" and "instance 'enc1' refused fmi2DoStep at t = " in refused
    assert "EncoderSpeed 'enc1': doStep refused: theta = " in refused


@pytest.mark.parametrize("engine", ["fmu", "batch"])
def test_a_smoothing_that_is_not_whole_is_refused_up_front_on_both_engines(
        fmu_dir: Path, tmp_path: Path, capsys, engine: str) -> None:
    """A range of smoothing draws fractions, which the encoder refuses: both engines refuse
    the sweep before any sample runs, with the encoder's words."""
    scenario = _short(tmp_path, "fig10_rig.toml", 0.5)
    code = main(["sweep", str(scenario), "--vary", "enc2.smoothing=abs:1:8", "--samples", "3",
                 "--in-process", "--fmu-dir", str(fmu_dir), "-o", str(tmp_path / "out"),
                 "--engine", engine])
    assert code == 2
    assert ("3 of 3 samples are refused (give the values as a list, e.g. abs:1,2,4,8); "
            "sample 0 (enc2.smoothing = "
            in capsys.readouterr().err)
    assert not (tmp_path / "out").exists()


RIG_EDITS = {
    "an encoder after the controller": (
        ('enc2 = "EncoderSpeed"\ncontroller = "FuzzyPID"',
         'controller = "FuzzyPID"\nenc2 = "EncoderSpeed"'),
        ("fmus: the stepping order enc1, controller, enc2, plant (the batch engine steps the "
         "encoders, the controller, then the plant)")),
    "an encoder of the other joint": (
        ('enc2.theta = "plant.theta2"', 'enc2.theta = "plant.theta1"'),
        "connections: enc1.theta = plant.theta1, enc2.theta = plant.theta1, "),
    "an encoder feeding nothing": (
        ('controller.omega1 = "enc1.omega"', 'controller.omega1 = "plant.omega1"'),
        "fmus.enc1 = 'EncoderSpeed': an instance the batch engine does not model"),
}


def _edited_rig(tmp_path: Path, old: str, new: str, stop: float | None = None) -> Path:
    text = (ROOT / "scenarios" / "fig10_rig.toml").read_text()
    assert old in text
    text = text.replace(old, new, 1)
    if stop is not None:
        text = text.replace("stop_time = 10.0", f"stop_time = {stop}")
    path = tmp_path / "edited.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("case", list(RIG_EDITS))
def test_what_the_batch_engine_does_not_run_of_the_rig_is_named(fmu_dir: Path, tmp_path: Path,
                                                                case: str) -> None:
    """An encoder stepped after the controller, sampling the other joint or feeding no
    controller input: a scenario the FMUs run (its checks pass), the batch engine names it."""
    (old, new), expected = RIG_EDITS[case]
    [(loaded, infos)] = prepare([_edited_rig(tmp_path, old, new)], fmu_dir)
    problems = unsupported(loaded, infos)
    assert any(expected in problem for problem in problems), problems
    [(rig, rig_infos)] = prepare([ROOT / "scenarios" / "fig10_rig.toml"], fmu_dir)
    assert unsupported(rig, rig_infos) == []


def test_noise_on_the_rig_is_the_masters_on_both_engines(fmu_dir: Path, tmp_path: Path) -> None:
    """Noise on encoder II's angle and on the speed of joint I the controller sees (both
    connected inputs), a new realisation per sample: the same tables on both engines."""
    noise = ('[[events]]\ntype = "noise"\ninput = "enc2.theta"\nstart = 0.5\npsd = 1e-8\n'
             'seed = 3\n\n[[events]]\ntype = "noise"\ninput = "controller.omega1"\n'
             'start = 0.8\npsd = 1e-4\nseed = 4\n\n[[requirements]]')
    scenario = _edited_rig(tmp_path, "[[requirements]]", noise, stop=1.5)
    vary = ("--vary", "enc2.smoothing=abs:1,4", "--vary", "plant.K=0.7:1.3")
    batch = _sweep(scenario, tmp_path / "batch", fmu_dir, "--samples", "4", "--engine",
                   "batch", vary=vary)
    fmu = _sweep(scenario, tmp_path / "fmu", fmu_dir, "--samples", "4", vary=vary)
    _assert_same_metrics(batch, fmu)
    rms = {row["fuzzy_pid.rms_deviation_pct"] for row in batch["rows"]}
    assert len(rms) == 4 and "" not in rms  # measured under noise, a new one per sample
