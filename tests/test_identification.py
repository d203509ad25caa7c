"""The identification's goals on plants drawn at random within +-50 % of the defaults.

Each record comes from ``flexjoint experiment`` on the plant FMU (the rig), each estimate from
``flexjoint identify`` or the library function behind it.  Fixed seeds; the bounds are the
goals of docs/identification.md.  ``slow``: about ten identifications of 10 s records.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
from flexjoint.fmu.plant.parameters import DEFAULTS

from flexjoint.cli.main import main
from flexjoint.identification.encoders import moving_average, speeds_from_angles
from flexjoint.identification.fit import identify
from flexjoint.identification.model import UNKNOWN
from flexjoint.identification.records import read_record
from flexjoint.identification.report import identifiability
from flexjoint.identification.rig_test import run_plant_fmu
from flexjoint.params import format_toml

pytestmark = pytest.mark.slow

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
    assert ident.fit.converged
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
        model = moving_average(speeds_from_angles(angles, record.step), 4)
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
    assert ident.fit.rms[0] == pytest.approx(0.05 / 2, rel=0.1)  # white noise through MA(4)
