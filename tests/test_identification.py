"""The identification's goals on plants drawn at random within +-50 % of the defaults.

Each record comes from ``flexjoint experiment`` on the plant FMU (the rig), each estimate from
``flexjoint identify`` or the library function behind it.  Fixed seeds; the bounds are the
goals of docs/identification.md.  Every estimate is held to what ``flexjoint build`` accepts
(:func:`assert_buildable`).  ``slow``: about ten identifications of 10 s records.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from flexjoint.fmu.plant.parameters import DEFAULTS, validate

from flexjoint.cli.main import main
from flexjoint.fmu.encoder.core import difference_speeds, estimates
from flexjoint.identification.fit import identify
from flexjoint.identification.model import UNKNOWN, load_known_parameters
from flexjoint.identification.records import read_record
from flexjoint.identification.report import identifiability
from flexjoint.identification.rig_test import run_plant_fmu
from flexjoint.params import format_toml

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
KNOWN = ("J0", "Jr", "J1", "J2", "i_m", "R", "L", "Ke", "Km")
MULTI = ("--levels", "8", "15", "22")


def draw(seed: int, names=UNKNOWN) -> dict[str, float]:
    """Parameters drawn uniformly within +-50 % of the defaults."""
    rng = np.random.default_rng(seed)
    return {name: DEFAULTS[name].value * rng.uniform(0.5, 1.5) for name in names}


def parameter_file(path: Path, params: dict[str, float]) -> Path:
    """A ``[FlexibleJointPlant]`` parameter file."""
    path.write_text(format_toml({"FlexibleJointPlant": params}))
    return path


def experiment(folder: Path, fmu_dir: Path, truth: dict[str, float], seed: int,
               *options: str) -> Path:
    """``flexjoint experiment`` on the plant FMU with the true parameters; the CSV."""
    csv = folder / f"data_{seed}.csv"
    status = main(["experiment", "-o", str(csv), "--fmu-dir", str(fmu_dir), "--seed", str(seed),
                   "--params", str(parameter_file(folder / f"truth_{seed}.toml", truth)),
                   *options])
    assert status == 0
    return csv


def assert_buildable(estimates: dict[str, float], known: dict[str, float] | None = None) -> None:
    """The estimates are what ``flexjoint build`` accepts: K > 0, the others >= 0, and the
    build's own check finds nothing."""
    assert estimates["K"] > 0, estimates
    assert all(estimates[name] >= 0 for name in UNKNOWN), estimates
    assert validate({**(known or {}), **estimates}) == [], estimates


def relative_errors(estimates: dict[str, float], truth: dict[str, float]) -> dict[str, float]:
    """|estimate / truth - 1| per unknown."""
    return {name: abs(estimates[name] / truth[name] - 1.0) for name in UNKNOWN}


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("identification")


@pytest.fixture(scope="module")
def single_level(folder: Path, fmu_dir: Path) -> dict[int, tuple]:
    """Quantized, smoothed 22 V records and their identification, per seed."""
    results = {}
    for seed in (101, 102, 103):
        truth = draw(seed)
        csv = experiment(folder, fmu_dir, truth, seed)
        results[seed] = (truth, csv, identify(read_record(csv)))
    return results


@pytest.mark.parametrize("seed", [201, 202])
def test_noise_free_record_gives_all_five_within_one_percent(folder, fmu_dir, capsys, seed):
    """Ideal encoders, no smoothing, through the CLI.  The second plant has its known
    parameters drawn too, given to both commands by --params."""
    truth = draw(seed)
    known = draw(seed + 1000, KNOWN) if seed == 202 else {}
    csv = experiment(folder, fmu_dir, {**known, **truth}, seed, "--no-quantize", "--smooth", "1")
    options = ["--params", str(parameter_file(folder / f"known_{seed}.toml", known))] if known \
        else []
    out = folder / f"identified_{seed}.toml"
    assert main(["identify", str(csv), "--smooth", "1", "-o", str(out), *options]) == 0
    table = tomllib.loads(out.read_text())["FlexibleJointPlant"]
    errors = relative_errors(table, truth)
    assert max(errors.values()) < 0.01, errors
    assert_buildable(table)
    assert {k: table[k] for k in known} == pytest.approx(known, rel=1e-12)
    captured = capsys.readouterr()
    assert "written:" in captured.out
    simulations = int(re.search(r"simulations \((\d+) with the sensitivity", captured.out)[1])
    last = captured.err.strip().splitlines()[-1]
    assert last == f"identify: {simulations}/{simulations} {simulations} simulations", last


@pytest.mark.parametrize("seed", [101, 102, 103])
def test_quantized_single_level(single_level, seed):
    """22 V, encoders and smoothing: K 1 %, C2 5 %, f1 5 %, f2 25 %; C1 within two of its
    reported standard errors, and the report says C1 and f1 are hardly separable."""
    truth, _, ident = single_level[seed]
    errors = relative_errors(ident.fit.estimates, truth)
    assert ident.fit.converged and ident.verdict.reproduces
    assert_buildable(ident.fit.estimates)
    assert errors["K"] < 0.01 and errors["C2"] < 0.05, errors
    assert errors["f1"] < 0.05 and errors["f2"] < 0.25, errors
    assert abs(ident.fit.estimates["C1"] - truth["C1"]) <= 2.0 * ident.fit.std_errors["C1"]
    assert any("C1 and f1 are hardly separable" in line for line in identifiability(ident))


@pytest.mark.parametrize("seed", [101, 102])
def test_multilevel_test_separates_c1_from_f1(folder, fmu_dir, single_level, seed):
    """Three levels, encoders and smoothing: K, f1 1 %, C1 20 %; C1's standard error at
    least ten times below the single-level one of the same plant."""
    truth, _, single = single_level[seed]
    csv = experiment(folder, fmu_dir, truth, seed + 50, *MULTI)
    ident = identify(read_record(csv))
    errors = relative_errors(ident.fit.estimates, truth)
    assert errors["K"] < 0.01 and errors["f1"] < 0.01 and errors["C1"] < 0.2, errors
    assert ident.verdict.reproduces
    assert_buildable(ident.fit.estimates)
    assert ident.fit.std_errors["C1"] < 0.1 * single.fit.std_errors["C1"]
    assert not any("C1 and f1" in line for line in identifiability(ident))


def test_the_loop_closes(folder, fmu_dir, single_level, capsys):
    """identify -> TOML -> flexjoint build --params -> the rebuilt FMU reproduces the data
    within the RMS errors the report gave; the FMU with the paper's values does not."""
    _, csv, _ = single_level[101]
    out = folder / "closed.toml"
    assert main(["identify", str(csv), "-o", str(out), "--plot", str(folder / "plots")]) == 0
    text = out.read_text()
    reported = [float(v) for v in re.search(
        r"RMS tracking error: omega1 (\S+) rad/s, omega2 (\S+) rad/s", text).groups()]
    assert main(["build", "--params", str(out), "--only", "FlexibleJointPlant",
                 "-o", str(folder / "fmus")]) == 0
    record = read_record(csv)
    for fmu, bound in ((folder / "fmus" / "FlexibleJointPlant.fmu", 1.0 + 1e-5),
                       (fmu_dir / "FlexibleJointPlant.fmu", None)):
        states = run_plant_fmu(fmu, record.e_a, record.step)
        angles = np.column_stack([states["theta1"], states["theta2"]])
        model = estimates(difference_speeds(angles, record.step), 4)
        rms = np.sqrt(np.mean((model - record.speeds)[1:] ** 2, axis=0))
        if bound is not None:
            assert np.all(rms <= np.array(reported) * bound + 1e-12), (rms, reported)
        else:
            assert np.all(rms > 10 * np.array(reported))
    assert (folder / "plots" / "fig4_joint1.png").stat().st_size > 10_000
    assert (folder / "plots" / "fig5_joint2.png").stat().st_size > 10_000
    capsys.readouterr()


def test_a_fit_that_does_not_converge_says_so_and_writes_nothing(folder, single_level, capsys):
    _, csv, _ = single_level[102]
    out = folder / "never.toml"
    assert main(["identify", str(csv), "-o", str(out), "--max-evaluations", "1"]) == 1
    captured = capsys.readouterr()
    assert "DID NOT CONVERGE" in captured.out and "RMS tracking error" in captured.out
    assert "did not converge" in captured.err and "no parameter file" in captured.err
    assert not out.exists()


def test_white_noise_record_standard_errors_cover(folder, fmu_dir):
    """Ideal encoders with 0.05 rad/s white noise on each speed: every estimate within three
    of its standard errors of the truth (a single level: C1 may sit at its bound 0)."""
    truth = draw(301)
    csv = experiment(folder, fmu_dir, truth, 301, "--no-quantize", "--noise", "0.05")
    ident = identify(read_record(csv))
    for name in UNKNOWN:
        error = abs(ident.fit.estimates[name] - truth[name])
        assert error <= 3.0 * ident.fit.std_errors[name], (name, error)
    assert_buildable(ident.fit.estimates)
    for rms in ident.fit.rms[0]:
        assert rms == pytest.approx(0.05 / 2, rel=0.1)  # white noise through MA(4)
    # the noise level the verdict reads off the residuals is that of the noise put in
    assert ident.verdict.reproduces
    for speed in ident.verdict.speeds:
        assert speed.noise == pytest.approx(0.05 / 2, rel=0.1)


# --- speeds of either convention, records of any layout, several records -------------------

PLANT = {"K": 0.00215, "C1": 1.6e-4, "C2": 7.5e-6, "f1": 0.121, "f2": 0.00185}
"""A plant away from the defaults (and from the paper's priors)."""


def fmpy_simulate(folder: Path, fmu: Path, truth: dict[str, float]) -> Path:
    """``fmpy simulate`` of the plant FMU, 22 V for 10 s, recording e_a with the speeds."""
    csv = folder / "fmpy.csv"
    starts = [str(v) for name, value in {"e_a": 22.0, **truth}.items() for v in (name, value)]
    subprocess.run([sys.executable, "-m", "fmpy.cli", "simulate", str(fmu), "--stop-time", "10",
                    "--step-size", "0.005", "--output-interval", "0.005", "--start-values",
                    *starts, "--output-variables", "e_a", "omega1", "omega2", "--output-file",
                    str(csv)], check=True, capture_output=True)
    assert csv.read_text().splitlines()[0] == '"time","e_a","omega1","omega2"'
    return csv


def test_instantaneous_speeds_read_as_such_give_all_five_and_read_as_differences_fail(
        folder, plant_fmu, capsys):
    """The plant FMU's own speeds (fmpy simulate's CSV): with --speeds instantaneous all five
    within 1 % and the verdict says the model reproduces the data; with the default
    (angle differences) the fit ends with exit 1, the verdict and the speed convention named
    first among the causes, and no parameter file; --accept-poor-fit writes one that the
    build's check accepts, and still exits 1."""
    csv = fmpy_simulate(folder, plant_fmu, PLANT)
    out = folder / "fmpy_params.toml"
    assert main(["identify", str(csv), "--speeds", "instantaneous", "--smooth", "1",
                 "-o", str(out)]) == 0
    table = tomllib.loads(out.read_text())["FlexibleJointPlant"]
    assert max(relative_errors(table, PLANT).values()) < 0.01, table
    assert_buildable(table)
    report = capsys.readouterr().out
    assert "verdict: the model reproduces the data" in report
    assert re.search(r"RMS tracking error: omega1 \S+ rad/s, omega2 \S+ rad/s", report)

    wrong = folder / "fmpy_as_differences.toml"
    assert main(["identify", str(csv), "--smooth", "1", "-o", str(wrong)]) == 1
    captured = capsys.readouterr()
    assert not wrong.exists()
    assert "verdict: the model does NOT reproduce the data" in captured.out
    causes = captured.out.split("likely causes, the likeliest first:\n")[1].splitlines()
    assert causes[0].startswith("- the speed convention: the speeds were read as difference")
    assert "does not reproduce the data" in captured.err and "--speeds" in captured.err
    assert "no parameter file written" in captured.err

    ident = identify(read_record(csv), smooth=1)  # the same fit through the library
    assert not ident.verdict.reproduces
    assert_buildable(ident.fit.estimates)
    worst = max(ident.verdict.speeds, key=lambda s: s.ratio)
    assert worst.speed == "omega1" and worst.ratio > 100 and worst.start_share > 0.9
    for name in ident.fit.at_bound:  # an estimate on its bound is 0 and says so
        assert ident.fit.estimates[name] == 0.0
        assert any(line.startswith(f"{name} = 0 ") and "on its bound" in line
                   for line in identifiability(ident))

    assert main(["identify", str(csv), "--smooth", "1", "-o", str(wrong),
                 "--accept-poor-fit"]) == 1
    assert "written anyway" in capsys.readouterr().err
    assert load_known_parameters(wrong).keys() >= set(UNKNOWN)  # the build's own check


def test_the_csv_of_flexjoint_run_is_identified_as_it_stands(folder, fmu_dir, capsys):
    """``flexjoint run scenarios/id_step_22V.toml`` with [parameters] set to the plant: its
    CSV (columns plant.e_a, plant.omega1, ...) is read without renaming, and the plant's
    instantaneous speeds give all five within 1 %."""
    text = (ROOT / "scenarios" / "id_step_22V.toml").read_text()
    lines = "\n".join(f"plant.{name} = {value!r}" for name, value in PLANT.items())
    scenario = folder / "id_step_22V.toml"
    scenario.write_text(text.replace("[inputs]", f"[parameters]\n{lines}\n\n[inputs]"))
    runs = folder / "runs"
    assert main(["run", str(scenario), "-o", str(runs), "--fmu-dir", str(fmu_dir)]) == 0
    csv = runs / "id_step_22V" / "open_loop.csv"
    assert csv.read_text().splitlines()[0].startswith('"time","plant.e_a"')
    out = folder / "run_params.toml"
    assert main(["identify", str(csv), "--speeds", "instantaneous", "--smooth", "1",
                 "-o", str(out)]) == 0
    table = tomllib.loads(out.read_text())["FlexibleJointPlant"]
    assert max(relative_errors(table, PLANT).values()) < 0.01, table
    assert_buildable(table)
    report = capsys.readouterr().out
    assert "columns: time, plant.e_a, plant.omega1, plant.omega2" in report


def test_two_records_at_8_and_22_volts_separate_c1_from_f1(folder, fmu_dir, capsys):
    """Encoder records (counts, smoothing 4) at 8 V and at 22 V, each from rest, fitted
    together: C1 and f1 within 1 % (one 22 V record alone leaves C1 tens of percent off, as
    test_quantized_single_level shows); the report gives each record's RMS errors and says
    what the combination determines."""
    records = [experiment(folder, fmu_dir, PLANT, seed, "--voltage", volts)
               for seed, volts in ((401, "8"), (402, "22"))]
    out = folder / "two_params.toml"
    assert main(["identify", *map(str, records), "-o", str(out)]) == 0
    table = tomllib.loads(out.read_text())["FlexibleJointPlant"]
    errors = relative_errors(table, PLANT)
    assert errors["C1"] < 0.01 and errors["f1"] < 0.01, errors
    assert errors["K"] < 0.01 and errors["C2"] < 0.05, errors
    assert_buildable(table)
    report = capsys.readouterr().out
    for csv in records:
        assert re.search(rf"RMS tracking error {re.escape(str(csv))}: omega1 \S+ rad/s", report)
    fold = re.search(r"C1: the records together cut its standard error (\S+)-fold", report)
    assert fold and float(fold[1]) > 10, report
    assert "verdict: the model reproduces the data" in report
