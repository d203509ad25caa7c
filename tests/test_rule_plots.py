"""``flexjoint plot-rules`` writes the two PNG pictures."""

from __future__ import annotations

import struct

from flexjoint.cli.main import main


def png_size(path):
    """Width and height from a PNG header (and a check that it is one)."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def test_plot_rules_writes_the_surfaces_and_memberships(tmp_path, capsys):
    assert main(["plot-rules", "-o", str(tmp_path)]) == 0
    for name in ("rule_surfaces.png", "membership.png"):
        width, height = png_size(tmp_path / name)
        assert width > 600 and height > 300
        assert (tmp_path / name).stat().st_size > 20_000  # a drawn figure, not an empty canvas
    printed = capsys.readouterr().out
    assert "rule_surfaces.png" in printed and "membership.png" in printed
    assert not list(tmp_path.glob(".*.partial"))
