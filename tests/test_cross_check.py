"""FMI cross-check files: the layout passes fmpy's vendor-repository check; fmpy reproduces them."""

from __future__ import annotations

from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.cross_check import validate_result
from fmpy.cross_check.validate_vendor_repo import validate_test_fmu
from fmpy.util import read_csv, read_ref_opt_file

from flexjoint.atomic import MARKER
from flexjoint.build import SPEC_FACTORIES
from flexjoint.cli.main import main
from flexjoint.interop.cross_check import CASES, model_folder, write_cross_check

MODELS = list(SPEC_FACTORIES)


@pytest.fixture(scope="module")
def cross_check_root(fmu_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The cross-check tree of every FMU of the session."""
    root = tmp_path_factory.mktemp("cross_check")
    write_cross_check(root, {m: fmu_dir / f"{m}.fmu" for m in MODELS}, version="0.1.0")
    return root


def test_every_model_has_a_case():
    assert set(CASES) == set(MODELS)


@pytest.mark.parametrize("model", MODELS)
def test_the_folder_passes_fmpys_vendor_repository_check(cross_check_root, model):
    folder = model_folder(cross_check_root, model, "0.1.0")
    assert folder.relative_to(cross_check_root).parts == (
        "fmus", "2.0", "cs", "linux64", "flexjoint", "0.1.0", model)
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        [f"{model}.fmu", f"{model}_in.csv", f"{model}_ref.csv", f"{model}_ref.opt", "README.md",
         MARKER])
    assert validate_test_fmu(str(folder)) == []
    md = fmpy.read_model_description(str(folder / f"{model}.fmu"))
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    header = (folder / f"{model}_in.csv").read_text().splitlines()[0]
    assert header == ",".join(f'"{n}"' for n in ["time", *inputs])


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # fmpy.cross_check imports old scipy
@pytest.mark.parametrize("model", MODELS)
def test_fmpy_simulate_fmu_on_the_input_file_reproduces_the_reference(cross_check_root, model):
    folder = model_folder(cross_check_root, model, "0.1.0")
    opts = read_ref_opt_file(str(folder / f"{model}_ref.opt"))
    reference = read_csv(folder / f"{model}_ref.csv")
    outputs = list(reference.dtype.names[1:])
    result = fmpy.simulate_fmu(str(folder / f"{model}.fmu"), start_time=opts["StartTime"],
                               stop_time=opts["StopTime"], output_interval=opts["StepSize"],
                               input=read_csv(folder / f"{model}_in.csv"), output=outputs)
    assert validate_result(result, reference, opts["StartTime"], opts["StopTime"]) is None
    assert len(result) == len(reference) == round(opts["StopTime"] / opts["StepSize"]) + 1
    assert np.max(np.abs(result["time"] - reference["time"])) < 1e-9
    for name in outputs:
        scale = max(1.0, float(np.max(np.abs(reference[name]))))
        assert np.max(np.abs(result[name] - reference[name])) <= 1e-12 * scale, name
    assert any(np.ptp(reference[name]) > 0 for name in outputs)  # the inputs did something


def test_build_writes_the_cross_check_files(tmp_path):
    assert main(["build", "--only", "PID", "-o", str(tmp_path / "fmus"),
                 "--cross-check", str(tmp_path / "xc")]) == 0
    folders = list((tmp_path / "xc" / "fmus" / "2.0" / "cs" / "linux64" / "flexjoint").glob("*/*"))
    assert [f.name for f in folders] == ["PID"]
    assert validate_test_fmu(str(folders[0])) == []
    assert not list(folders[0].parent.glob(".*"))  # no staging folder left
