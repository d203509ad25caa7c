"""flexjoint sweep: ranges, sampling, statistics, executors, worker death, outputs."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
from pathlib import Path

import numpy as np
import pytest

from flexjoint.cli.main import main
from flexjoint.cli.ranges import parse_spec, parse_vary
from flexjoint.cosim.master import Master
from flexjoint.errors import UserError
from flexjoint.scenarios.runner import prepare, run_scenario
from flexjoint.studies.executors import LocalPool, run_in_process, run_on_dask
from flexjoint.studies.sweep import (
    SampleResult,
    Spec,
    Variation,
    evaluate_sample,
    make_plan,
    nominal_value,
    sample_table,
    summarize,
)

ROOT = Path(__file__).resolve().parents[1]


def short_scenario(folder: Path, source: str = "fig8_step.toml", stop: float = 0.6) -> Path:
    """A shipped scenario cut to ``stop`` seconds (same runs, same wiring)."""
    text = (ROOT / "scenarios" / source).read_text()
    text = text.replace("stop_time = 10.0", f"stop_time = {stop}")
    path = folder / source
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def small_plan(fmu_dir: Path, tmp_path_factory: pytest.TempPathFactory):
    path = short_scenario(tmp_path_factory.mktemp("sweep"))
    [(scenario, infos)] = prepare([path], fmu_dir)
    variations = [parse_vary("plant.K=0.7:1.3"), parse_vary("plant.J2=0.7:1.3")]
    nominals = [nominal_value(scenario, infos, v.name) for v in variations]
    values = sample_table(variations, nominals, 6, seed=3)
    return make_plan(scenario, infos, [v.name for v in variations], values), variations, nominals


def test_vary_reads_factors_and_absolute_ranges() -> None:
    assert parse_vary("plant.K=0.7:1.3") == Variation("plant.K", 0.7, 1.3, True)
    assert parse_vary("plant.J2=abs:1e-5:3e-5") == Variation("plant.J2", 1e-5, 3e-5, False)


@pytest.mark.parametrize("text, words", [
    ("plant.K", "expected INSTANCE.VARIABLE=LOW:HIGH"),
    ("plant.K=1.3:0.7", "low end of the range of plant.K must not exceed the high end"),
    ("plant.K=0:1.3", "factors of the nominal plant.K must be positive"),
    ("K=0.7:1.3", "expected INSTANCE.VARIABLE"),
])
def test_bad_vary_is_refused_with_the_reason(text: str, words: str) -> None:
    with pytest.raises(UserError, match=words):
        parse_vary(text)


def test_a_range_made_in_python_is_checked_and_named_by_its_parameter() -> None:
    with pytest.raises(UserError, match="^plant.J2=abs:3:1: the low end of the range of plant.J2"):
        Variation("plant.J2", 3.0, 1.0, relative=False)
    with pytest.raises(UserError, match="bound of iae must be finite"):
        Spec("iae", "<=", math.inf)


def test_spec_reads_and_judges() -> None:
    spec = parse_spec("settling_time_s<=0.5")
    assert spec == Spec("settling_time_s", "<=", 0.5)
    assert spec.met(0.5) and not spec.met(0.51) and not spec.met(None)
    assert parse_spec("overshoot_pct < 1").met(0.99)
    for bad, words in (("settle<=1", "unknown metric"), ("iae=1", "expected METRIC"),
                       ("iae<=nan", "finite")):
        with pytest.raises(UserError, match=words):
            parse_spec(bad)


def test_latin_hypercube_puts_one_sample_in_every_stratum() -> None:
    variations = [Variation("a.x", 0.5, 1.5), Variation("a.y", -2.0, 2.0, relative=False)]
    table = sample_table(variations, [4.0, 99.0], 50, seed=7)
    assert table.shape == (50, 2)
    for column, (low, high) in enumerate([(2.0, 6.0), (-2.0, 2.0)]):
        strata = np.floor((table[:, column] - low) / (high - low) * 50).astype(int)
        assert sorted(strata) == list(range(50))
    assert np.array_equal(table, sample_table(variations, [4.0, 99.0], 50, seed=7))
    assert not np.array_equal(table, sample_table(variations, [4.0, 99.0], 50, seed=8))


def test_a_list_of_values_is_drawn_in_equal_shares() -> None:
    """``abs:V1,V2,...`` draws only those values (SI), a list of factors scales the nominal
    value; a Latin hypercube of as many samples as values draws each once."""
    smoothing = parse_vary("enc2.smoothing=abs:1, 2,4,8")
    assert smoothing == Variation.listed("enc2.smoothing", [1, 2, 4, 8], relative=False)
    assert (smoothing.low, smoothing.high, smoothing.text()) == (1.0, 8.0,
                                                                 "enc2.smoothing=abs:1,2,4,8")
    assert parse_vary("enc2.smoothing=abs:4").values == (4.0,)
    counts = parse_vary("enc2.counts_per_rev=0.25,1,4")  # factors of the nominal 4000
    table = sample_table([smoothing, counts], [4.0, 4000.0], 12, seed=5)
    assert sorted(table[:, 0].tolist()) == [1.0] * 3 + [2.0] * 3 + [4.0] * 3 + [8.0] * 3
    assert sorted(set(table[:, 1].tolist())) == [1000.0, 4000.0, 16000.0]
    once = sample_table([smoothing], [4.0], 4, seed=9, method="lhs")
    assert sorted(once[:, 0].tolist()) == [1.0, 2.0, 4.0, 8.0]
    mc = sample_table([smoothing], [4.0], 400, seed=9, method="mc")
    assert set(mc[:, 0].tolist()) == {1.0, 2.0, 4.0, 8.0}
    for text, words in (("plant.K=0,1", "factors of the nominal plant.K must be positive"),
                        ("plant.K=abs:1,", "expected INSTANCE.VARIABLE=LOW:HIGH")):
        with pytest.raises(UserError, match=words):
            parse_vary(text)


def test_a_sweep_varies_the_encoders_whole_numbers_as_lists(fmu_dir: Path, tmp_path: Path,
                                                            capsys: pytest.CaptureFixture) -> None:
    """The rig's smoothing and counts per revolution, Reals that must hold whole numbers,
    varied by lists: every sample runs and records the values drawn."""
    path = short_scenario(tmp_path, "fig10_rig.toml")
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--vary", "enc2.smoothing=abs:1,8", "--vary",
                 "enc2.counts_per_rev=abs:1000,16000", "--samples", "2", "--in-process",
                 "-o", str(out), "--fmu-dir", str(fmu_dir)]) == 0
    capsys.readouterr()
    with (out / "samples.csv").open() as stream:
        rows = list(csv.DictReader(stream))
    assert sorted(float(r["enc2.smoothing"]) for r in rows) == [1.0, 8.0]
    assert sorted(float(r["enc2.counts_per_rev"]) for r in rows) == [1000.0, 16000.0]
    assert all(r["fuzzy_pid.overshoot_pct"] for r in rows)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["vary"]["enc2.smoothing"]["values"] == [1.0, 8.0]
    assert summary["failed_samples"] == []


def test_monte_carlo_is_uniform_within_the_range() -> None:
    table = sample_table([Variation("a.x", 0.7, 1.3)], [2.0], 4000, seed=1, method="mc")
    assert table.min() >= 1.4 and table.max() <= 2.6
    assert abs(table.mean() - 2.0) < 3 * 0.6 / np.sqrt(12 * 4000) * 2


def test_unknown_parameter_is_refused(small_plan) -> None:
    plan, _, _ = small_plan
    with pytest.raises(UserError, match="no run of .* has the parameter 'Kx'"):
        nominal_value(plan.scenario, plan.infos, "plant.Kx")


def test_statistics_match_numpy_and_count_missing_times(small_plan) -> None:
    plan, variations, nominals = small_plan
    rng = np.random.default_rng(0)
    times = rng.uniform(0.1, 0.5, 6)
    results = [SampleResult(i, {"fuzzy_pid": {"settling_time_s": float(t), "iae": 1.0 + i}})
               for i, t in enumerate(times)]
    results[5].metrics["fuzzy_pid"]["settling_time_s"] = None
    summary = summarize(plan, results, [parse_spec("settling_time_s<=0.3")], variations,
                        nominals, 3, "lhs")
    iae = summary["runs"]["fuzzy_pid"]["metrics"]["iae"]
    assert iae["median"] == pytest.approx(np.median(np.arange(1.0, 7.0)))
    assert iae["p5"] == pytest.approx(np.percentile(np.arange(1.0, 7.0), 5))
    settling = summary["runs"]["fuzzy_pid"]["metrics"]["settling_time_s"]
    assert settling["never"] == 1 and settling["p95"] is None
    assert settling["median"] == pytest.approx(np.percentile(
        np.r_[times[:5], 1e300], 50))
    met = np.sum(times[:5] <= 0.3) / 6
    assert summary["runs"]["fuzzy_pid"]["specs"]["settling_time_s<=0.3"] == pytest.approx(met)


def test_a_sample_equals_a_plain_run_of_that_plant(small_plan, fmu_dir: Path) -> None:
    plan, _, _ = small_plan
    index = 4
    swept = evaluate_sample(plan, index)
    values = dict(zip(plan.names, plan.values[index].tolist()))
    with Master() as master:
        plain = run_scenario(plan.scenario, plan.infos, master, parameters=values)
    assert swept.error is None
    for result in plain:
        assert swept.metrics[result.run.name] == result.metrics
    nominal = evaluate_sample(plan, 0).metrics["pid"]["iae"]
    assert nominal != swept.metrics["pid"]["iae"]  # the parameters reached the plant


def test_noise_is_new_for_every_sample_and_the_same_for_its_runs(fmu_dir: Path,
                                                                 tmp_path: Path) -> None:
    path = short_scenario(tmp_path, "fig9b_white_noise.toml", stop=2.5)
    [(scenario, infos)] = prepare([path], fmu_dir)
    nominal = nominal_value(scenario, infos, "plant.K")
    plan = make_plan(scenario, infos, ["plant.K"], np.full((3, 1), nominal))
    first, second, again = (evaluate_sample(plan, i) for i in (0, 1, 0))
    assert first.metrics == again.metrics
    rms = [r.metrics["fuzzy_pid"]["rms_deviation_pct"] for r in (first, second)]
    assert rms[0] != rms[1]


@pytest.mark.slow
def test_in_process_and_local_pool_give_identical_results(small_plan) -> None:
    plan, _, _ = small_plan
    alone = run_in_process(plan)
    pooled = LocalPool(2).run(plan)
    assert [r.metrics for r in alone] == [r.metrics for r in pooled]
    assert [r.index for r in pooled] == list(range(plan.count))


@pytest.mark.slow
def test_three_executors_give_identical_tables(small_plan) -> None:
    distributed = pytest.importorskip("distributed")
    plan, _, _ = small_plan
    alone = run_in_process(plan)
    pooled = LocalPool(2).run(plan)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        on_dask = run_on_dask(plan, cluster.scheduler_address)
    assert [r.metrics for r in alone] == [r.metrics for r in pooled] == [
        r.metrics for r in on_dask]


@pytest.mark.slow
def test_a_killed_worker_has_its_samples_run_elsewhere(small_plan) -> None:
    plan, _, _ = small_plan
    pids: list[list[int]] = []
    done: list[int] = []

    def kill_one_after_the_first(result: SampleResult) -> None:
        done.append(result.index)
        if len(done) == 1:
            os.kill(pids[-1][0], signal.SIGKILL)

    results = LocalPool(2, on_started=pids.append).run(plan, kill_one_after_the_first)
    assert len(pids) >= 2, "no replacement worker was started"
    assert set(pids[0]) != set(pids[-1])
    assert [r.index for r in results] == list(range(plan.count))
    assert [r.metrics for r in results] == [r.metrics for r in run_in_process(plan)]


def test_sweep_command_writes_table_samples_and_plots(fmu_dir: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture) -> None:
    path = short_scenario(tmp_path)
    out = tmp_path / "out"
    status = main(["sweep", str(path), "--vary", "plant.K=0.7:1.3", "--vary",
                   "plant.J2=abs:1.6e-5:2.4e-5", "--samples", "4", "--in-process",
                   "--spec", "overshoot_pct<=1", "-o", str(out), "--fmu-dir", str(fmu_dir)])
    assert status == 0
    printed = capsys.readouterr().out
    assert "meets overshoot_pct<=1" in printed and "fuzzy_pid" in printed
    with (out / "samples.csv").open() as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 4 and [r["index"] for r in rows] == ["0", "1", "2", "3"]
    assert all(1.6e-5 <= float(r["plant.J2"]) <= 2.4e-5 for r in rows)
    assert "fuzzy_pid.overshoot_pct" in rows[0] and "pid.settling_time_s" in rows[0]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["samples"] == 4 and set(summary["runs"]) == {"fuzzy_pid", "pid",
                                                                 "open_loop"}
    fraction = summary["runs"]["pid"]["specs"]["overshoot_pct<=1"]
    assert fraction == sum(float(r["pid.overshoot_pct"]) <= 1 for r in rows) / 4
    for png in ("boxplots.png", "scatter.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_metric_no_sample_reaches_gets_an_empty_panel_not_a_traceback(
        fmu_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """A motor 1e4 times too weak never reaches the setpoint: no run of any sample has a
    rise or settling time, and the plots say so instead of failing."""
    path = short_scenario(tmp_path)
    out = tmp_path / "out"
    status = main(["sweep", str(path), "--vary", "plant.Km=abs:1e-6:2e-6", "--samples", "2",
                   "--in-process", "-o", str(out), "--fmu-dir", str(fmu_dir)])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    summary = json.loads((out / "summary.json").read_text())
    never = [run["metrics"]["settling_time_s"] for run in summary["runs"].values()]
    assert all(m["median"] is None and m["never"] == 2 for m in never)
    for png in ("boxplots.png", "scatter.png"):  # scatter.png: settling time, never reached
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "Traceback" not in captured.err


@pytest.mark.parametrize("arguments, words", [
    (["--vary", "plant.K=2:1"],
     "--vary plant.K=2:1: the low end of the range of plant.K must not exceed the high end"),
    (["--vary", "plant.nothing=0.9:1.1"], "has the parameter 'nothing'"),
    (["--vary", "plant.K=0.9:1.1", "--spec", "speed<=1"], "unknown metric 'speed'"),
    (["--vary", "plant.K=0.9:1.1", "--samples", "0"], "number of samples and of workers must"),
    (["--vary", "plant.K=0.9:1.1", "--scatter-metric", "speed"],
     "scatter metric speed: unknown metric"),
    (["--vary", "plant.K=0.9:1.1", "--vary", "plant.K=0.8:1.2"], "twice"),
])
def test_bad_sweep_arguments_exit_2_and_write_nothing(arguments: list[str], words: str,
                                                      fmu_dir: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture) -> None:
    path = short_scenario(tmp_path)
    out = tmp_path / "out"
    status = main(["sweep", str(path), *arguments, "-o", str(out), "--in-process",
                   "--fmu-dir", str(fmu_dir)])
    assert status == 2
    error = capsys.readouterr().err
    assert words in error and "Traceback" not in error
    assert not out.exists()


@pytest.mark.slow
def test_ctrl_c_stops_the_sweep_cleanly_and_writes_nothing(fmu_dir: Path,
                                                          tmp_path: Path) -> None:
    import subprocess
    import sys
    import time
    import uuid

    path = short_scenario(tmp_path)
    out = tmp_path / "out"
    mark = f"FLEXJOINT_TEST_MARK={uuid.uuid4().hex}"  # inherited by every worker process
    # a shell's background job ignores SIGINT and its children inherit that: undo it first
    main_with_sigint = ("import runpy, signal, sys; signal.signal(signal.SIGINT, "
                        "signal.default_int_handler); sys.argv[0] = 'flexjoint'; "
                        "runpy.run_module('flexjoint', run_name='__main__')")
    process = subprocess.Popen(
        [sys.executable, "-c", main_with_sigint, "sweep", str(path), "--vary",
         "plant.K=0.7:1.3", "--samples", "40", "--workers", "2", "-o", str(out),
         "--fmu-dir", str(fmu_dir)], stderr=subprocess.PIPE, text=True, cwd=ROOT,
        env={**os.environ, mark.split("=")[0]: mark.split("=")[1]})
    for line in process.stderr:
        if line.startswith("sweep: 2/40"):
            break
    assert _marked_processes(mark), "the workers do not carry the mark"
    process.send_signal(signal.SIGINT)
    _, rest = process.communicate(timeout=60)
    assert process.returncode == 130, rest
    assert "interrupted" in rest and "Traceback" not in rest
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".out")] == []
    deadline = time.monotonic() + 10
    while _marked_processes(mark) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert _marked_processes(mark) == []


def _marked_processes(mark: str) -> list[int]:
    """PIDs of the processes whose environment holds ``mark``."""
    found = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and mark.encode() in (entry / "environ").read_bytes():
                found.append(int(entry.name))
        except OSError:
            continue
    return found


UNGUARDED_SCRIPT = """
import sys
from flexjoint.errors import UserError
from flexjoint.scenarios.runner import prepare
from flexjoint.cli.ranges import parse_vary
from flexjoint.studies.sweep import make_plan, nominal_value, sample_table
from flexjoint.studies.executors import LocalPool
# no `if __name__ == "__main__"`: each spawned worker re-runs this file and dies in
# its bootstrap (multiprocessing refuses to start processes there)
[(scenario, infos)] = prepare([sys.argv[1]], sys.argv[2])
variation = parse_vary("plant.K=0.7:1.3")
values = sample_table([variation], [nominal_value(scenario, infos, variation.name)], 2, seed=1)
plan = make_plan(scenario, infos, [variation.name], values)
try:
    LocalPool(1).run(plan)
except UserError as exc:
    print("refused:", exc)
"""


def test_workers_dying_at_start_up_stop_the_sweep_instead_of_hanging(fmu_dir: Path,
                                                                     tmp_path: Path) -> None:
    """A worker that dies before it has read the plan (megabytes: the FMUs) must not block
    the parent: two such deaths stop the sweep with a message naming the cause."""
    import subprocess
    import sys

    script = tmp_path / "unguarded.py"
    script.write_text(UNGUARDED_SCRIPT)
    scenario = short_scenario(tmp_path)
    done = subprocess.run([sys.executable, str(script), str(scenario), str(fmu_dir)],
                          capture_output=True, text=True, timeout=120, check=False,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert "refused: 2 worker processes died while starting" in done.stdout, done.stderr[-2000:]
