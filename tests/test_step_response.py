"""``flexjoint step-response``: the plant FMU alone under a constant voltage."""

from __future__ import annotations

import pytest

from flexjoint.cli.main import main


def test_prints_the_22_V_response(tmp_path, fmu_dir, capsys):
    assert main(["step-response", "--stop-time", "1", "--print-interval", "0.5",
                 "--fmu-dir", str(fmu_dir)]) == 0
    rows = capsys.readouterr().out.strip().splitlines()
    assert len(rows) == 4  # header, 0, 0.5 and 1 s
    assert float(rows[-1].split()[2]) == pytest.approx(87.936, abs=1e-3)  # omega2 at 1 s


@pytest.mark.parametrize(("args", "message"), [
    (["--print-interval", "nan"], "print interval nan s must be finite"),
    (["--stop-time", "1.0025"], "whole number of steps"),
    (["--voltage", "inf"], "voltage inf is not finite"),
    (["--step-size", "0"], "must be > 0"),
])
def test_bad_options_exit_2_naming_the_quantity(fmu_dir, capsys, args, message):
    assert main(["step-response", "--fmu-dir", str(fmu_dir), *args]) == 2
    assert message in capsys.readouterr().err
