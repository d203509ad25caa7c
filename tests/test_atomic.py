"""Crash-safe writes: a failed write keeps the previous file and leaves no partial one."""

from __future__ import annotations

import pytest

from flexjoint.atomic import write_atomically, write_text_atomically


def test_a_failed_write_keeps_the_previous_file_and_leaves_nothing(tmp_path):
    target = tmp_path / "out.csv"
    write_text_atomically(target, "time,x\n0,1\n")

    def half_then_fail(partial):
        partial.write_text("time,x\n0,")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        write_atomically(target, half_then_fail)
    assert target.read_text() == "time,x\n0,1\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


def test_a_write_creates_the_folder_and_replaces_the_file(tmp_path):
    target = tmp_path / "new" / "params.toml"
    write_text_atomically(target, "a")
    write_text_atomically(target, "b")
    assert target.read_text() == "b"
    assert sorted(p.name for p in target.parent.iterdir()) == ["params.toml"]


def test_staging_folders_of_dead_processes_are_removed_and_live_ones_kept(tmp_path):
    import os
    import subprocess

    from flexjoint.atomic import write_folder_atomically

    dead_pid = subprocess.Popen(["true"])
    dead_pid.wait()
    stale = tmp_path / f".out.partial-{dead_pid.pid}-abc"
    stale_old = tmp_path / f".out.old-{dead_pid.pid}-def"
    live = tmp_path / f".out.partial-{os.getpid()}-ghi"
    other = tmp_path / f".other.partial-{dead_pid.pid}-jkl"
    for folder in (stale, stale_old, live, other):
        folder.mkdir()
    write_folder_atomically(tmp_path / "out", lambda staging: (staging / "a.txt").write_text("a"))
    assert (tmp_path / "out" / "a.txt").read_text() == "a"
    assert not stale.exists() and not stale_old.exists()
    assert live.exists() and other.exists()
