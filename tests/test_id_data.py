"""Bad identification records: exit status 2, a message naming file, line or column, no output."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flexjoint.cli.main import main
from flexjoint.identification.records import read_record

N = 150
H = 0.005


def good_columns() -> dict[str, np.ndarray]:
    """A plausible record: a joint at rest speeding up under 22 V."""
    t = np.arange(N) * H
    speed = 47.0 * (1 - np.exp(-t / 0.01))
    return {"time": t, "e_a": np.full(N, 22.0), "omega1": speed, "omega2": speed.copy()}


def write(tmp_path: Path, columns: dict[str, np.ndarray], name: str = "data.csv",
          edit=None) -> Path:
    """Write columns as CSV text; ``edit`` may alter the lines before writing."""
    names = list(columns)
    lines = [",".join(names)] + [",".join(repr(float(columns[c][k])) for c in names)
                                 for k in range(len(columns[names[0]]))]
    if edit is not None:
        lines = edit(lines)
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def identify_fails(tmp_path: Path, path: Path, capsys, *needles: str) -> None:
    """``flexjoint identify PATH`` exits 2 naming the file and each needle; writes nothing."""
    status = main(["identify", str(path), "-o", str(tmp_path / "out.toml")])
    err = capsys.readouterr().err
    assert status == 2
    assert str(path) in err and "Traceback" not in err
    for needle in needles:
        assert needle in err, err
    assert not (tmp_path / "out.toml").exists()


def test_a_good_record_reads(tmp_path):
    record = read_record(write(tmp_path, good_columns()))
    assert record.step == pytest.approx(H) and len(record.time) == N


def test_missing_file(tmp_path, capsys):
    identify_fails(tmp_path, tmp_path / "nothing.csv", capsys, "no such file")


def test_missing_column(tmp_path, capsys):
    columns = good_columns()
    del columns["omega2"]
    identify_fails(tmp_path, write(tmp_path, columns), capsys, "line 1", "omega2")


def test_nan_names_line_and_column(tmp_path, capsys):
    columns = good_columns()
    columns["omega1"][40] = np.nan
    identify_fails(tmp_path, write(tmp_path, columns), capsys, "line 42", "column omega1",
                   "not finite")


def test_text_in_a_number_field(tmp_path, capsys):
    def edit(lines):
        lines[10] = lines[10].replace("22.0", "twenty", 1)
        return lines
    identify_fails(tmp_path, write(tmp_path, good_columns(), edit=edit), capsys, "line 11",
                   "column e_a", "not a number")


def test_non_increasing_time(tmp_path, capsys):
    columns = good_columns()
    columns["time"][60] = columns["time"][59]
    identify_fails(tmp_path, write(tmp_path, columns), capsys, "line 62", "column time",
                   "does not increase")


def test_uneven_time(tmp_path, capsys):
    columns = good_columns()
    columns["time"][80:] += 0.002
    identify_fails(tmp_path, write(tmp_path, columns), capsys, "line 82", "uneven")


def test_too_few_samples(tmp_path, capsys):
    columns = {k: v[:99] for k, v in good_columns().items()}
    identify_fails(tmp_path, write(tmp_path, columns), capsys, "99 samples", "at least 100")


def test_zero_voltage(tmp_path, capsys):
    columns = good_columns()
    columns["e_a"][:] = 0.0
    identify_fails(tmp_path, write(tmp_path, columns), capsys, "column e_a", "no excitation")


def test_record_not_at_rest(tmp_path, capsys):
    columns = good_columns()
    columns["omega2"] += 20.0
    identify_fails(tmp_path, write(tmp_path, columns), capsys, "line 2", "column omega2",
                   "at rest")


def test_bad_known_parameter_file(tmp_path, capsys):
    params = tmp_path / "known.toml"
    params.write_text("[FlexibleJointPlant]\nJ2 = -1.0\n")
    status = main(["identify", str(write(tmp_path, good_columns())), "--params", str(params)])
    err = capsys.readouterr().err
    assert status == 2 and str(params) in err and "J2" in err


def test_bad_options(tmp_path, capsys):
    path = write(tmp_path, good_columns())
    assert main(["identify", str(path), "--smooth", "0"]) == 2
    assert "--smooth" in capsys.readouterr().err
    assert main(["experiment", "-o", str(tmp_path / "x.csv"), "--duration", "0.1"]) == 2
    assert "duration 0.1 s at step 0.005 s gives fewer than 100" in capsys.readouterr().err
    assert not (tmp_path / "x.csv").exists()
