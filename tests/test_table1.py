"""Table 1 as the engine loads it, against an independent transcription of the paper."""

from __future__ import annotations

import pytest
from flexjoint.fmu.controller import fuzzy

# Table 1 of the paper, row by row (rows: the deviation NB..PB; columns: its rate NB..PB).
PAPER_TABLE_1 = {
    "NB": "PB,NB,PS  PB,NB,NS  PM,NM,NB  PM,NM,NB  PS,NS,NB  0,0,NM    0,0,PS",
    "NM": "PB,NB,PS  PB,NB,NS  PM,NM,NB  PS,NS,NM  PS,NS,NM  0,0,NS    NS,0,0",
    "NS": "PM,NB,0   PM,NM,NS  PM,NS,NM  PS,NS,NM  0,0,NS    NS,PS,NS  NS,PS,0",
    "0": "PM,NM,0   PM,NM,NS  PS,NS,NS  0,0,NS    NS,PS,NS  NM,PM,NS  NM,PM,0",
    "PS": "PS,NM,0   PS,NS,0   0,0,0     NS,PS,0   NS,PS,0   NM,PM,0   NM,PB,0",
    "PM": "PS,0,PB   0,0,NS    NS,PS,PS  NM,PS,PS  NM,PM,PS  NM,PB,PS  NB,PB,PB",
    "PB": "0,0,PB    0,0,PM    NM,PS,PM  NM,PM,PM  NM,PM,PS  NB,PB,PS  NB,PB,PB",
}
ORDER = ("NB", "NM", "NS", "0", "PS", "PM", "PB")
CENTRE = {"NB": -3.0, "NM": -2.0, "NS": -1.0, "0": 0.0, "PS": 1.0, "PM": 2.0, "PB": 3.0}


def _paper_cells() -> list[tuple[int, int, int, str]]:
    """(row, column, output, label) for each of the 147 entries of the transcription."""
    cells = []
    for i, row_label in enumerate(ORDER):
        columns = PAPER_TABLE_1[row_label].split()
        assert len(columns) == 7
        for j, cell in enumerate(columns):
            for k, label in enumerate(cell.split(",")):
                cells.append((i, j, k, label))
    return cells


def test_all_147_labels_match_the_paper():
    cells = _paper_cells()
    assert len(cells) == 147
    mismatches = [c for c in cells if fuzzy.RULE_LABELS[c[0]][c[1]][c[2]] != c[3]]
    assert mismatches == []


def test_all_147_centres_used_by_the_engine_match_the_paper():
    assert fuzzy.RULE_TABLE.shape == (7, 7, 3)
    mismatches = [c for c in _paper_cells() if fuzzy.RULE_TABLE[c[0], c[1], c[2]] != CENTRE[c[3]]]
    assert mismatches == []


def test_first_row_is_the_deviation_nb_row():
    # Rule (1) of the paper: a large deviation takes a large Kp and Ki towards 0 (NB row).
    assert fuzzy.RULE_LABELS[0][0] == ("PB", "NB", "PS")
    assert fuzzy.RULE_LABELS[0][6] == ("0", "0", "PS")
    assert fuzzy.RULE_LABELS[6][0] == ("0", "0", "PB")


def test_the_table_is_read_only():
    with pytest.raises(ValueError):
        fuzzy.RULE_TABLE[0, 0, 0] = 0.0


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t.replace("d\\dd  NB", "d\\dd  NM"), "line 6: header"),
        (lambda t: t.replace("PS,NS,NB", "PS,NS"), "line 7: bad cell"),
        (lambda t: t.replace("NS    PM,NB,0", "Z     PM,NB,0"), "line 9: expected the row label"),
        (lambda t: t + "PB    0,0,PB\n", "found 9 rows"),
    ],
)
def test_a_malformed_table_is_refused_with_its_line(tmp_path, edit, message):
    path = tmp_path / "table1.txt"
    path.write_text(edit(fuzzy.TABLE1_PATH.read_text(encoding="utf-8")), encoding="utf-8")
    with pytest.raises(ValueError, match=message):
        fuzzy.load_rule_table(path)


def test_the_shipped_file_loads_to_the_engine_table():
    assert fuzzy.load_rule_table(fuzzy.TABLE1_PATH) == fuzzy.RULE_LABELS
