"""Crash-safe writes: a failed write keeps the previous file and leaves no partial one."""

from __future__ import annotations

import json

import pytest

from flexjoint.atomic import (
    MARKER,
    write_atomically,
    write_folder_atomically,
    write_text_atomically,
)
from flexjoint.errors import UserError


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


# --- output folders: the tool's own, or refused ---------------------------------------------

def _write(names: dict[str, str]):
    def write(staging):
        for name, text in names.items():
            (staging / name).parent.mkdir(parents=True, exist_ok=True)
            (staging / name).write_text(text)
        return sorted(names)
    return write


def _tree(folder):
    return {p.relative_to(folder).as_posix(): p.read_text() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != MARKER}


def test_a_new_folder_is_marked_and_rewritten_whole(tmp_path):
    out = tmp_path / "out"
    write_folder_atomically(out, _write({"a.csv": "1", "plots/a.png": "2"}))
    assert json.loads((out / MARKER).read_text())["files"] == ["a.csv", "plots/a.png"]
    write_folder_atomically(out, _write({"b.csv": "3"}))
    assert _tree(out) == {"b.csv": "3"}  # the earlier outputs are gone, being the tool's
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no staging left


def test_a_folder_with_a_users_file_is_refused_and_kept_as_it_is(tmp_path):
    out = tmp_path / "out"
    write_folder_atomically(out, _write({"a.csv": "1"}))
    (out / "notes.md").write_text("mine")
    with pytest.raises(UserError, match=r"out: the folder holds files flexjoint did not "
                                        r"write \(notes.md\).*--overwrite"):
        write_folder_atomically(out, _write({"a.csv": "2"}))
    assert _tree(out) == {"a.csv": "1", "notes.md": "mine"}
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "a.csv", "notes.md"]


def test_overwrite_writes_beside_the_users_files_and_never_over_them(tmp_path):
    out = tmp_path / "out"
    write_folder_atomically(out, _write({"a.csv": "1", "old.png": "x"}))
    (out / "notes.md").write_text("mine")
    write_folder_atomically(out, _write({"a.csv": "2", "b.csv": "3"}), overwrite=True)
    assert _tree(out) == {"a.csv": "2", "b.csv": "3", "notes.md": "mine"}
    with pytest.raises(UserError, match=r"would replace files flexjoint did not write "
                                        r"\(notes.md\)"):
        write_folder_atomically(out, _write({"notes.md": "theirs"}), overwrite=True)
    assert _tree(out) == {"a.csv": "2", "b.csv": "3", "notes.md": "mine"}
    assert not [p for p in out.iterdir() if p.name.startswith(".flexjoint.partial")]


def test_the_current_folder_is_refused_and_written_beside_with_overwrite(tmp_path,
                                                                         monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.txt").write_text("mine")
    with pytest.raises(UserError, match=r"\.: the folder holds files flexjoint did not write "
                                        r"\(mine.txt\)"):
        write_folder_atomically(".", _write({"a.csv": "1"}))
    write_folder_atomically(".", _write({"a.csv": "1"}), overwrite=True)
    assert _tree(tmp_path) == {"a.csv": "1", "mine.txt": "mine"}
    assert not [p for p in tmp_path.parent.iterdir() if ".partial-" in p.name or ".old-" in p.name]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".flexjoint.partial")]


def test_a_failed_write_into_a_users_folder_leaves_it_as_it_was(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.md").write_text("mine")

    def fail(staging):
        (staging / "a.csv").write_text("half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        write_folder_atomically(out, fail, overwrite=True)
    assert sorted(p.name for p in out.iterdir()) == ["notes.md"]


def test_an_empty_current_folder_is_written_file_by_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    write_folder_atomically(".", _write({"a.csv": "1"}))
    write_folder_atomically(".", _write({"b.csv": "2"}))  # its own now: a rerun replaces
    assert _tree(tmp_path) == {"b.csv": "2"}
    assert sorted(p.name for p in tmp_path.iterdir()) == [MARKER, "b.csv"]
