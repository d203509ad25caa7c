"""Bad identification records: exit status 2, a message naming file, line or column, no output."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flexjoint.cli.main import main
from flexjoint.errors import UserError
from flexjoint.identification.fit import check_records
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


# --- layouts: the record's own, fmpy simulate's, flexjoint run's, and named columns ---------

def write_text(tmp_path: Path, header: list[str], columns: list[np.ndarray],
               name: str = "data.csv", quote: bool = False) -> Path:
    """A CSV with the given header (quoted as fmpy writes it when ``quote``)."""
    head = ",".join(f'"{n}"' if quote else n for n in header)
    rows = [",".join(repr(float(c[k])) for c in columns) for k in range(len(columns[0]))]
    path = tmp_path / name
    path.write_text("\n".join([head, *rows]) + "\n")
    return path


def test_the_layouts_of_fmpy_and_of_flexjoint_run_are_read_as_they_stand(tmp_path):
    c = good_columns()
    fmpy = write_text(tmp_path, ["time", "e_a", "omega1", "omega2", "i_d"],
                      [c["time"], c["e_a"], c["omega1"], c["omega2"], c["time"]],
                      name="fmpy.csv", quote=True)
    run = write_text(tmp_path, ["time", "plant.e_a", "plant.tau_d2", "plant.theta1",
                                "plant.omega1", "plant.omega2"],
                     [c["time"], c["e_a"], 0 * c["time"], c["time"], c["omega1"], 2 * c["omega2"]],
                     name="run.csv", quote=True)
    for path, factor in ((fmpy, 1.0), (run, 2.0)):
        record = read_record(path)
        assert np.array_equal(record.time, c["time"]) and np.array_equal(record.e_a, c["e_a"])
        assert np.array_equal(record.omega1, c["omega1"])
        assert np.array_equal(record.omega2, factor * c["omega2"])
    assert read_record(run).columns == ("time", "plant.e_a", "plant.omega1", "plant.omega2")


def test_named_columns_are_read_and_the_others_found_as_without_them(tmp_path):
    c = good_columns()
    path = write_text(tmp_path, ["t", "u", "omega1", "w2"],
                      [c["time"], c["e_a"], c["omega1"], 3 * c["omega2"]])
    record = read_record(path, {"time": "t", "e_a": "u", "omega2": "w2"})
    assert record.columns == ("t", "u", "omega1", "w2")
    assert np.array_equal(record.omega2, 3 * c["omega2"]) and record.step == pytest.approx(H)


def test_a_header_that_fits_no_layout_lists_the_columns_found_and_needed(tmp_path, capsys):
    """fmpy simulate's default CSV records outputs only: no voltage."""
    c = good_columns()
    path = write_text(tmp_path, ["time", "theta1", "omega1", "theta2", "omega2"],
                      [c["time"], c["time"], c["omega1"], c["time"], c["omega2"]], quote=True)
    identify_fails(tmp_path, path, capsys, "line 1: missing column(s) e_a (the voltage",
                   "columns found: time, theta1, omega1, theta2, omega2",
                   "needed: time, e_a, omega1, omega2, or time and INSTANCE.e_a", "--columns")


def test_columns_of_two_instances_are_ambiguous(tmp_path, capsys):
    c = good_columns()
    header = ["time"] + [f"{x}.{q}" for x in ("a", "b") for q in ("e_a", "omega1", "omega2")]
    path = write_text(tmp_path, header, [c["time"]] + [c[q] for _ in "ab"
                                                        for q in ("e_a", "omega1", "omega2")])
    identify_fails(tmp_path, path, capsys, "the columns of several instances fit (a, b)")
    record = read_record(path, {"e_a": "b.e_a", "omega1": "b.omega1", "omega2": "b.omega2"})
    assert record.columns[1:] == ("b.e_a", "b.omega1", "b.omega2")


def test_an_instance_lacking_a_column_is_named_with_it(tmp_path, capsys):
    c = good_columns()
    path = write_text(tmp_path, ["time", "plant.e_a", "plant.omega1"],
                      [c["time"], c["e_a"], c["omega1"]])
    identify_fails(tmp_path, path, capsys, "line 1: missing column(s) plant.omega2")


def test_messages_name_the_column_as_the_file_has_it(tmp_path, capsys):
    c = good_columns()
    c["omega1"][40] = np.nan
    path = write_text(tmp_path, ["time", "plant.e_a", "plant.omega1", "plant.omega2"],
                      [c["time"], c["e_a"], c["omega1"], c["omega2"]])
    identify_fails(tmp_path, path, capsys, "line 42: column plant.omega1: nan is not finite")


def test_bad_column_mappings(tmp_path):
    path = write(tmp_path, good_columns())
    with pytest.raises(UserError, match=r"no column 'w1' \(given for omega1\); columns found: "
                                        "time, e_a, omega1, omega2"):
        read_record(path, {"omega1": "w1"})
    with pytest.raises(UserError, match="column 'omega2' would be read for both omega1 and "
                                        "omega2"):
        read_record(path, {"omega1": "omega2"})
    with pytest.raises(UserError, match="unknown quantity 'omega3' in the column mapping"):
        read_record(path, {"omega3": "omega2"})


# --- several records --------------------------------------------------------------------

def test_records_with_different_sample_periods_are_refused(tmp_path):
    a = read_record(write(tmp_path, good_columns(), name="a.csv"))
    slow = good_columns()
    slow["time"] = slow["time"] * 2
    b = read_record(write(tmp_path, slow, name="b.csv"))
    assert check_records([a, a]) == (a, a)
    with pytest.raises(UserError, match=r"b\.csv: sample period 0\.01 s, but .*a\.csv has "
                                        r"0\.005 s: records fitted together must share one"):
        check_records([a, b])
