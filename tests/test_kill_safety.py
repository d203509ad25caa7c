"""Crash-safe outputs: SIGKILL at a random moment never leaves a truncated file.

Each command of :data:`COMMANDS` first runs to completion once, which gives its complete
output and its duration; then it is started again writing into the same place and killed
(SIGKILL, the whole process group) after a seeded random delay in ``[0, 1.1 x duration]``,
one delay per equal slice of that interval, so the kills spread over the whole run, its
writing and renaming at the end included.  After every kill each *unit* of the output (a
folder swapped in as a whole, or a single file renamed into place) must be the complete
previous one (same bytes), a complete new one (every CSV row, JSON and TOML key and PNG
chunk there, the final line break too), or, for a folder, absent; no other visible file may
exist.  Dot-prefixed temporary names (``.NAME.partial``, ``.NAME.partial-XXXX``,
``.NAME.old-XXXX``) are allowed; when the kills left some, a complete run must succeed beside
them and leave none (it removes those of dead processes).  One more kill goes into an empty
place: afterwards each unit is absent or complete.

To cover another command, add a :class:`Command` to :data:`COMMANDS`.
"""

from __future__ import annotations

import csv
import io
import json
import os
import random
import re
import signal
import struct
import subprocess
import sys
import tempfile
import time
import tomllib
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from flexjoint.atomic import MARKER

ROOT = Path(__file__).resolve().parents[1]
KILLS = 5
"""Kills per command into the location holding the previous complete output."""
SEED = 8
TIMEOUT = 300.0
TEMPORARY = re.compile(r"^\.[^/]+\.(partial|partial-[\w-]+|old-[\w-]+)$")
"""The names :mod:`flexjoint.atomic` writes under before renaming."""
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _no_inputs(work: Path, fmu_dir: Path) -> None:
    """Most commands need nothing prepared."""


def _experiment(work: Path, fmu_dir: Path) -> None:
    """The record ``identify`` fits: a 2 s test (the fit of the default 10 s takes longer)."""
    _flexjoint("experiment", "-o", str(work / "data.csv"), "--duration", "2",
               "--fmu-dir", str(fmu_dir))


@dataclass(frozen=True)
class Command:
    """A ``flexjoint`` command whose output is checked after kills.

    ``arguments(work, out, fmu_dir)`` gives its arguments writing under ``out`` (inputs,
    made by ``prepare(work, fmu_dir)``, are in ``work``); ``units`` are the paths under
    ``out``, relative, that appear at once: a folder (swapped in whole) or a file.
    """

    name: str
    arguments: Callable[[Path, Path, Path], list[str]]
    units: tuple[str, ...]
    prepare: Callable[[Path, Path], None] = _no_inputs


COMMANDS = (
    Command("run", lambda work, out, fmus: [
        "run", str(ROOT / "scenarios" / "fig8_step.toml"), "-o", str(out),
        "--fmu-dir", str(fmus)], units=("fig8_step",)),
    Command("identify", lambda work, out, fmus: [
        "identify", str(work / "data.csv"), "-o", str(out / "params.toml"),
        "--plot", str(out / "plots")],
        units=("params.toml", "plots"),
        prepare=_experiment),
    Command("sweep", lambda work, out, fmus: [
        "sweep", str(ROOT / "scenarios" / "fig8_step.toml"), "--vary", "plant.K=0.7:1.3",
        "--samples", "3", "--in-process", "-o", str(out / "sweep"), "--fmu-dir", str(fmus)],
        units=("sweep",)),
)


def _command_line(*arguments: str) -> list[str]:
    return [sys.executable, "-m", "flexjoint", *arguments]


def _environment() -> dict[str, str]:
    return {**os.environ, "MPLBACKEND": "Agg"}


def _flexjoint(*arguments: str) -> float:
    """Run ``flexjoint ARGUMENTS`` to completion; return how long it took, s."""
    started = time.perf_counter()
    done = subprocess.run(_command_line(*arguments), check=False, capture_output=True,
                          text=True, timeout=TIMEOUT, env=_environment(), cwd=ROOT)
    assert done.returncode == 0, f"flexjoint {' '.join(arguments)}:\n{done.stderr}"
    return time.perf_counter() - started


def _run_and_kill(arguments: list[str], delay: float) -> bool:
    """Start ``flexjoint ARGUMENTS``, SIGKILL it after ``delay`` s; False if it had finished."""
    with tempfile.TemporaryFile() as stderr:  # not a pipe: a full one would stall the command
        process = subprocess.Popen(_command_line(*arguments), stdout=subprocess.DEVNULL,
                                   stderr=stderr, env=_environment(), cwd=ROOT,
                                   start_new_session=True)
        try:
            time.sleep(delay)
            killed = process.poll() is None
            if killed:
                os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=TIMEOUT)
        except BaseException:
            process.kill()
            process.wait()
            raise
        stderr.seek(0)
        assert killed or process.returncode == 0, (
            f"flexjoint {' '.join(arguments)}:\n{stderr.read().decode()}")
    return killed


# ----------------------------------------------------------------------------- checking


def _shape(name: str, data: bytes) -> Any:
    """What a complete file of this kind must keep: raises AssertionError when truncated.

    For text, whether it ends with a line break too: a file cut inside its last number
    still parses.
    """
    if name.endswith(".csv"):
        return data.endswith(b"\n"), _csv_shape(data)
    if name.endswith(".json"):
        return data.endswith(b"\n"), _skeleton(json.loads(data.decode("utf-8")))
    if name.endswith(".toml"):
        return data.endswith(b"\n"), _skeleton(tomllib.loads(data.decode("utf-8")))
    if name.endswith(".png"):
        return _png_shape(data)
    raise AssertionError(f"{name}: no check for this kind of file; add one to _shape")


def _csv_shape(data: bytes) -> tuple[tuple[str, ...], int]:
    rows = list(csv.reader(io.StringIO(data.decode("utf-8"))))
    header, body = tuple(rows[0]), rows[1:]
    assert header and body, "CSV without header or rows"
    for number, row in enumerate(body, start=2):
        assert len(row) == len(header), f"line {number}: {len(row)} fields, not {len(header)}"
        for column, cell in zip(header, row):
            if column != "error" and cell != "":  # empty: a time that does not exist
                float(cell)
    return header, len(body)


def _skeleton(value: Any) -> Any:
    """Keys and list lengths, values left out (they may change from one run to the next)."""
    if isinstance(value, dict):
        return {key: _skeleton(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_skeleton(item) for item in value]
    return None


def _png_shape(data: bytes) -> tuple[int, int]:
    assert data.startswith(PNG_SIGNATURE), "no PNG signature"
    position, kind = len(PNG_SIGNATURE), b""
    while kind != b"IEND":
        assert position + 12 <= len(data), "PNG cut off before its IEND chunk"
        length, kind = struct.unpack(">I4s", data[position:position + 8])
        position += 12 + length
    assert position == len(data), "bytes after the PNG's IEND chunk"
    width, height = struct.unpack(">II", data[16:24])
    return width, height


@dataclass
class Snapshot:
    """The visible files under an output location, and its temporary (dot-prefixed) names."""

    files: dict[str, bytes] = field(default_factory=dict)
    temporary: set[str] = field(default_factory=set)


def _snapshot(out: Path) -> Snapshot:
    snapshot = Snapshot()
    if not out.exists():
        return snapshot
    pending = [out]
    while pending:
        for path in sorted(pending.pop().iterdir()):
            relative = path.relative_to(out).as_posix()
            if path.name.startswith(".") and path.name != MARKER:  # the marker is an output
                assert TEMPORARY.match(path.name), f"{relative}: unexpected hidden name"
                snapshot.temporary.add(relative)
            elif path.is_dir():
                pending.append(path)
            else:
                snapshot.files[relative] = path.read_bytes()
    return snapshot


def _in_unit(relative: str, unit: str) -> bool:
    return relative == unit or relative.startswith(f"{unit}/")


@dataclass(frozen=True)
class Reference:
    """The complete output: every file's bytes and shape, grouped by unit."""

    files: dict[str, bytes]
    shapes: dict[str, Any]
    units: tuple[str, ...]

    @classmethod
    def of(cls, snapshot: Snapshot, units: tuple[str, ...]) -> Reference:
        for unit in units:
            assert any(_in_unit(r, unit) for r in snapshot.files), f"{unit}: not written"
        for relative in snapshot.files:
            assert any(_in_unit(relative, u) for u in units), f"{relative}: in no unit"
        assert not snapshot.temporary, f"a complete run left {sorted(snapshot.temporary)}"
        shapes = {r: _shape(r, data) for r, data in snapshot.files.items()}
        return cls(dict(snapshot.files), shapes, units)

    def unit_files(self, unit: str) -> set[str]:
        return {r for r in self.files if _in_unit(r, unit)}

    def states(self, snapshot: Snapshot) -> dict[str, str]:
        """Each unit: ``previous``, ``new`` (complete, other bytes) or ``absent``.

        Raises AssertionError on a stray, missing, extra or truncated file.
        """
        for relative in snapshot.files:
            assert any(_in_unit(relative, u) for u in self.units), f"{relative}: stray file"
        states = {}
        for unit in self.units:
            present = {r for r in snapshot.files if _in_unit(r, unit)}
            if not present:
                states[unit] = "absent"
                continue
            assert present == self.unit_files(unit), (
                f"{unit}: holds {sorted(present)}, not {sorted(self.unit_files(unit))}")
            same = True
            for relative in present:
                if snapshot.files[relative] != self.files[relative]:
                    same = False
                    try:
                        shape = _shape(relative, snapshot.files[relative])
                    except (AssertionError, ValueError, IndexError, struct.error) as exc:
                        raise AssertionError(f"{relative}: truncated or corrupt: {exc}") from exc
                    assert shape == self.shapes[relative], f"{relative}: not the same shape"
            states[unit] = "previous" if same else "new"
        return states

    def restore(self, out: Path, unit: str) -> None:
        for relative in self.unit_files(unit):
            (out / relative).parent.mkdir(parents=True, exist_ok=True)
            (out / relative).write_bytes(self.files[relative])


def _outcome(killed: bool, states: dict[str, str]) -> str:
    if not killed:
        return "finished before the kill"
    values = set(states.values())
    if values == {"previous"}:
        return "previous output intact"
    if "absent" in values:
        return "absent" if values == {"absent"} else "partly absent"
    return "complete, partly or wholly new"


# ----------------------------------------------------------------------------- the test


@pytest.mark.slow
@pytest.mark.parametrize("command", COMMANDS, ids=[c.name for c in COMMANDS])
def test_a_killed_command_leaves_the_previous_output_or_nothing(command, fmu_dir, tmp_path):
    started = time.perf_counter()
    rng = random.Random(f"{SEED}-{command.name}")
    command.prepare(tmp_path, fmu_dir)
    out = tmp_path / "out"
    arguments = command.arguments(tmp_path, out, fmu_dir)
    duration = _flexjoint(*arguments)
    reference = Reference.of(_snapshot(out), command.units)
    folders = {u for u in command.units if (out / u).is_dir()}
    outcomes: Counter[str] = Counter()

    for kill in range(KILLS):
        for _attempt in range(3):  # a run that ends before its kill: a shorter delay
            delay = rng.uniform(kill, kill + 1) * 1.1 * duration / KILLS
            started_run = time.perf_counter()
            killed = _run_and_kill(arguments, delay)
            if killed:
                break
            duration = min(duration, time.perf_counter() - started_run)
        try:
            states = reference.states(_snapshot(out))
        except AssertionError as exc:
            raise AssertionError(f"kill {kill} after {delay:.2f} s of {duration:.2f}: "
                                 f"{exc}") from exc
        for unit, state in states.items():
            assert state != "absent" or unit in folders, (
                f"kill {kill} after {delay:.2f} s: {unit} vanished (a file is renamed over "
                "the previous one, never removed first)")
            if state == "absent":  # only between the two renames of a folder swap
                reference.restore(out, unit)
        outcomes[_outcome(killed, states)] += 1
    leftovers = _snapshot(out).temporary

    fresh = tmp_path / "fresh"
    delay = rng.uniform(0.5, 1.1) * duration
    killed = _run_and_kill(command.arguments(tmp_path, fresh, fmu_dir), delay)
    fresh_states = reference.states(_snapshot(fresh))
    fresh_outcome = ("finished before the kill" if not killed
                     else ", ".join(f"{u} {'absent' if s == 'absent' else 'complete'}"
                                    for u, s in fresh_states.items()))

    final = Snapshot(temporary=leftovers)
    if leftovers:  # does a complete run beside them succeed, and remove or ignore them?
        _flexjoint(*arguments)
        final = _snapshot(out)
        assert set(reference.states(final).values()) <= {"previous", "new"}
        assert not final.temporary, f"a complete run left {sorted(final.temporary)}"
    removed = len(leftovers - final.temporary)

    kills = sum(n for o, n in outcomes.items() if o != "finished before the kill")
    intact = outcomes["previous output intact"] + outcomes["complete, partly or wholly new"]
    print(f"\nkill safety, flexjoint {command.name} ({duration:.1f} s a run, "
          f"{time.perf_counter() - started:.0f} s in all): {kills} kills of {KILLS} runs, "
          f"{intact} survived with intact output ({dict(outcomes)}); kill into an empty place "
          f"after "
          f"{delay:.1f} s: {fresh_outcome}; temporary names left by the kills: "
          f"{len(leftovers)}, {removed} removed and {len(final.temporary)} ignored by the "
          f"next complete run ({sorted(final.temporary)})")
