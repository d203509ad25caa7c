"""Reading and checking an identification record: the CSV ``time, e_a, omega1, omega2``.

A record has the columns ``time`` (s), ``e_a`` (V), ``omega1``, ``omega2`` (rad/s), in any
order, with a header line; other columns are ignored.  It is sampled at one fixed period,
starts at rest, and ``e_a`` in a row is the voltage held over the period that ends there
(:mod:`flexjoint.identification.rig_test`).  Every problem is a :class:`~flexjoint.errors.UserError`
naming the file, the line or column, and what is wrong.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexjoint.errors import UserError

__all__ = ["MIN_SAMPLES", "REQUIRED", "Record", "read_record", "record_from_arrays"]

REQUIRED = ("time", "e_a", "omega1", "omega2")
MIN_SAMPLES = 100
_EVEN = 1e-3
"""Largest deviation of a sample period from the median one, as a share of it."""
_AT_REST = 0.02
"""Largest |speed| in the first row, as a share of the largest |speed| of the record."""


@dataclass(frozen=True)
class Record:
    """A checked record: arrays of equal length, sampled every ``step`` seconds from rest.

    Attributes
    ----------
    time, e_a, omega1, omega2 : ndarray
        The columns, SI.
    step : float
        The sample period, s.
    source : str
        Where the record came from (a file name), for messages.
    """

    time: np.ndarray
    e_a: np.ndarray
    omega1: np.ndarray
    omega2: np.ndarray
    step: float
    source: str

    @property
    def speeds(self) -> np.ndarray:
        """Both speeds as one array of shape (n, 2)."""
        return np.column_stack([self.omega1, self.omega2])

    @property
    def mean_speed1(self) -> float:
        """The mean of ``|omega1|``, rad/s: where the steady load of joint I is fixed."""
        return float(np.mean(np.abs(self.omega1)))


def read_record(path: str | Path) -> Record:
    """Read and check an identification CSV.

    Parameters
    ----------
    path : str or Path
        The CSV file.

    Returns
    -------
    Record
        The checked record.

    Raises
    ------
    UserError
        A missing file or column, a value that is not a number, NaN or infinity, time that
        does not increase or is unevenly spaced, fewer than 100 samples, no excitation, or a
        record that does not start at rest; the message names the file, line or column.
    """
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8-sig") as stream:
            lines = list(csv.reader(stream))
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise UserError(f"{path}: cannot read the CSV ({exc})") from None
    columns = _columns(path, lines)
    return record_from_arrays(str(path), **columns)


def _columns(path: Path, lines: list[list[str]]) -> dict[str, np.ndarray]:
    """Parse the header and the number rows into the required columns."""
    if not lines:
        raise UserError(f"{path}: empty file (expected a header line {','.join(REQUIRED)})")
    header = [name.strip() for name in lines[0]]
    missing = [name for name in REQUIRED if name not in header]
    if missing:
        raise UserError(f"{path}: line 1: missing column(s) {', '.join(missing)} "
                        f"(header: {','.join(header)}; needed: {','.join(REQUIRED)})")
    where = {name: header.index(name) for name in REQUIRED}
    values = {name: np.empty(len(lines) - 1) for name in REQUIRED}
    for row, fields in enumerate(lines[1:]):
        line = row + 2
        if not fields or all(not f.strip() for f in fields):
            raise UserError(f"{path}: line {line}: empty line")
        for name, column in where.items():
            values[name][row] = _number(path, line, name, fields, column)
    return values


def _number(path: Path, line: int, name: str, fields: list[str], column: int) -> float:
    """One field as a finite float, or a UserError naming line and column."""
    if column >= len(fields):
        raise UserError(f"{path}: line {line}: column {name}: missing value "
                        f"({len(fields)} fields)")
    text = fields[column].strip()
    try:
        value = float(text)
    except ValueError:
        raise UserError(f"{path}: line {line}: column {name}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise UserError(f"{path}: line {line}: column {name}: {text} is not finite")
    return value


def record_from_arrays(source: str, time: np.ndarray, e_a: np.ndarray, omega1: np.ndarray,
                       omega2: np.ndarray) -> Record:
    """Check the columns of a record (line numbers count a header line, as in the CSV).

    Parameters
    ----------
    source : str
        A name for messages (the file).
    time, e_a, omega1, omega2 : ndarray
        The columns, SI.

    Returns
    -------
    Record

    Raises
    ------
    UserError
        As :func:`read_record`.
    """
    arrays = {name: np.asarray(v, dtype=float) for name, v in
              zip(REQUIRED, (time, e_a, omega1, omega2), strict=True)}
    for name, values in arrays.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise UserError(f"{source}: line {bad[0] + 2}: column {name}: "
                            f"{float(values[bad[0]])} is not finite")
    n = len(arrays["time"])
    if n < MIN_SAMPLES:
        raise UserError(f"{source}: {n} samples; the identification needs at least "
                        f"{MIN_SAMPLES}")
    step = _check_time(source, arrays["time"])
    _check_excitation(source, arrays)
    return Record(arrays["time"], arrays["e_a"], arrays["omega1"], arrays["omega2"], step,
                  source)


def _check_time(source: str, time: np.ndarray) -> float:
    """Return the sample period; raise when time does not increase evenly."""
    periods = np.diff(time)
    bad = np.flatnonzero(periods <= 0)
    if bad.size:
        k = bad[0] + 1
        raise UserError(f"{source}: line {k + 2}: column time: {float(time[k])!r} does not "
                        f"increase (previous line: {float(time[k - 1])!r})")
    step = float(np.median(periods))
    uneven = np.flatnonzero(np.abs(periods - step) > _EVEN * step)
    if uneven.size:
        k = uneven[0] + 1
        raise UserError(f"{source}: line {k + 2}: column time: uneven sampling (period "
                        f"{periods[k - 1]:.6g} s here, {step:.6g} s elsewhere); the "
                        "identification needs a fixed sample period")
    return (float(time[-1]) - float(time[0])) / (len(time) - 1)


def _check_excitation(source: str, arrays: dict[str, np.ndarray]) -> None:
    """Raise when the voltage is zero throughout or the record does not start at rest."""
    if not np.any(arrays["e_a"] != 0.0):
        raise UserError(f"{source}: column e_a: the voltage is zero throughout: no excitation, "
                        "nothing to identify")
    for name in ("omega1", "omega2"):
        speed = arrays[name]
        peak = float(np.max(np.abs(speed)))
        if peak == 0.0:
            raise UserError(f"{source}: column {name}: the joint never moves: no excitation "
                            "of its parameters")
        if abs(speed[0]) > _AT_REST * peak:
            raise UserError(f"{source}: line 2: column {name}: {float(speed[0])!r} rad/s; "
                            "the record must start at rest (the model starts from rest)")
