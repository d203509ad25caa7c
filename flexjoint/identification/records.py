"""Reading and checking an identification record: time, e_a, omega1, omega2 from a CSV.

A record has a header line and the columns time (s), e_a (V), omega1, omega2 (rad/s), in any
order; other columns are ignored.  Three layouts are read as they stand:

* the record layout, as ``flexjoint experiment`` writes it: ``time, e_a, omega1, omega2``;
* ``fmpy simulate``'s, whose header quotes the same names (when asked to record ``e_a`` too:
  it writes its outputs only unless told which variables to record);
* ``flexjoint run``'s, whose columns carry the instance: ``time, plant.e_a, plant.omega1,
  plant.omega2`` (any one instance that has all three).

Other names are given by a mapping, quantity to column (:func:`check_columns`).  A record is
sampled at one fixed period, starts at rest, and ``e_a`` in a row is the voltage held over the
period that ends there (:mod:`flexjoint.identification.rig_test`).  Every problem is a
:class:`~flexjoint.errors.UserError` naming the file, the line or column, and what is wrong; a
header that fits no layout is a :class:`LayoutError`, which lists the columns found and what
is needed.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexjoint.errors import UserError

__all__ = ["MIN_SAMPLES", "REQUIRED", "SAME_PERIOD", "LayoutError", "Record", "check_columns",
           "read_record", "record_from_arrays"]

REQUIRED = ("time", "e_a", "omega1", "omega2")
MIN_SAMPLES = 100
_EVEN = 1e-3
"""Largest deviation of a sample period from the median one, as a share of it."""
SAME_PERIOD = _EVEN
"""Largest difference of the sample periods of records fitted together, as a share."""
_AT_REST = 0.02
"""Largest |speed| in the first row, as a share of the largest |speed| of the record."""


class LayoutError(UserError):
    """A header that fits no record layout (without a mapping for its names)."""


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
    columns : tuple of str
        The columns read for time, e_a, omega1, omega2.
    """

    time: np.ndarray
    e_a: np.ndarray
    omega1: np.ndarray
    omega2: np.ndarray
    step: float
    source: str
    columns: tuple[str, ...] = REQUIRED

    @property
    def speeds(self) -> np.ndarray:
        """Both speeds as one array of shape (n, 2)."""
        return np.column_stack([self.omega1, self.omega2])


def read_record(path: str | Path, columns: Mapping[str, str] | None = None) -> Record:
    """Read and check an identification CSV.

    Parameters
    ----------
    path : str or Path
        The CSV file.
    columns : mapping, optional
        Quantity (``time``, ``e_a``, ``omega1``, ``omega2``) to the name of its column, for
        names that fit none of the layouts read as they stand; the quantities not given are
        found as without it.

    Returns
    -------
    Record
        The checked record.

    Raises
    ------
    UserError
        A missing file or column, a value that is not a number, NaN or infinity, time that
        does not increase or is unevenly spaced, fewer than 100 samples, no excitation, or a
        record that does not start at rest; the message names the file, line or column.  A
        header that fits no layout is a :class:`LayoutError`.
    """
    given = check_columns(columns)
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8-sig") as stream:
            lines = list(csv.reader(stream))
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise UserError(f"{path}: cannot read the CSV ({exc})") from None
    if not lines:
        raise UserError(f"{path}: empty file (expected a header line {','.join(REQUIRED)})")
    header = [name.strip() for name in lines[0]]
    names = _layout(path, header, given)
    values = _columns(path, lines, header, names)
    return record_from_arrays(str(path), *values, columns=names)


def check_columns(columns: Mapping[str, str] | None) -> dict[str, str]:
    """A mapping of quantities to column names, checked.

    Parameters
    ----------
    columns : mapping or None
        Quantity (``time``, ``e_a``, ``omega1``, ``omega2``) to column name.

    Returns
    -------
    dict
        The mapping, names stripped (empty for None).

    Raises
    ------
    UserError
        An unknown quantity or an empty column name.
    """
    given: dict[str, str] = {}
    for quantity, name in (columns or {}).items():
        if quantity not in REQUIRED:
            raise UserError(f"unknown quantity {quantity!r} in the column mapping (known: "
                            f"{', '.join(REQUIRED)})")
        if not isinstance(name, str) or not name.strip():
            raise UserError(f"{quantity}: {name!r} is no column name")
        given[quantity] = name.strip()
    return given


_NEEDED = (f"needed: {', '.join(REQUIRED)}, or time and INSTANCE.e_a, INSTANCE.omega1, "
           "INSTANCE.omega2 as flexjoint run writes them")


def _layout(path: Path, header: list[str], given: dict[str, str]) -> tuple[str, ...]:
    """The column of each quantity of :data:`REQUIRED`: given, plain or instance-prefixed."""
    found = ", ".join(header)
    for quantity, name in given.items():
        if name not in header:
            raise UserError(f"{path}: line 1: no column {name!r} (given for {quantity}); "
                            f"columns found: {found}")
    rest = [q for q in REQUIRED if q not in given]
    if all(q in header for q in rest):
        return _distinct(path, tuple(given.get(q, q) for q in REQUIRED))
    prefixed = [q for q in rest if q != "time"]
    instances: dict[str, int] = {}
    for column in header:
        instance, _, variable = column.rpartition(".")
        if instance and variable in prefixed:
            instances[instance] = instances.get(instance, 0) + 1
    complete = sorted(x for x, count in instances.items() if count == len(prefixed))
    if len(complete) > 1:
        raise LayoutError(f"{path}: line 1: the columns of several instances fit "
                          f"({', '.join(complete)}): name the columns to read; columns "
                          f"found: {found}")

    def column_of(quantity: str, instance: str) -> str:
        return given.get(quantity, quantity if quantity == "time" else f"{instance}.{quantity}")

    if complete and ("time" not in rest or "time" in header):
        return _distinct(path, tuple(column_of(q, complete[0]) for q in REQUIRED))
    if instances:  # the instance with the most of them: what it lacks
        best = max(instances, key=lambda x: (instances[x], x))
        missing = [column_of(q, best) for q in rest if column_of(q, best) not in header]
    else:
        missing = [q for q in rest if q not in header]
    what = " (the voltage the record was driven with)" if any(
        m.rpartition(".")[2] == "e_a" for m in missing) else ""
    raise LayoutError(f"{path}: line 1: missing column(s) {', '.join(missing)}{what}; columns "
                      f"found: {found}; {_NEEDED}")


def _distinct(path: Path, names: tuple[str, ...]) -> tuple[str, ...]:
    """The columns of the four quantities, refused when one column would serve two."""
    for i, name in enumerate(names):
        if name in names[:i]:
            first = REQUIRED[names.index(name)]
            raise UserError(f"{path}: line 1: column {name!r} would be read for both {first} "
                            f"and {REQUIRED[i]}")
    return names


def _columns(path: Path, lines: list[list[str]], header: list[str], names: tuple[str, ...]
             ) -> list[np.ndarray]:
    """Parse the number rows of the named columns."""
    where = [header.index(name) for name in names]
    values = [np.empty(len(lines) - 1) for _ in names]
    for row, fields in enumerate(lines[1:]):
        line = row + 2
        if not fields or all(not f.strip() for f in fields):
            raise UserError(f"{path}: line {line}: empty line")
        for array, name, column in zip(values, names, where, strict=True):
            array[row] = _number(path, line, name, fields, column)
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
                       omega2: np.ndarray, columns: tuple[str, ...] = REQUIRED) -> Record:
    """Check the columns of a record (line numbers count a header line, as in the CSV).

    Parameters
    ----------
    source : str
        A name for messages (the file).
    time, e_a, omega1, omega2 : ndarray
        The columns, SI.
    columns : tuple of str
        The names of the four columns in the file, for messages.

    Returns
    -------
    Record

    Raises
    ------
    UserError
        As :func:`read_record`.
    """
    named = dict(zip(REQUIRED, columns, strict=True))
    arrays = {name: np.asarray(v, dtype=float) for name, v in
              zip(REQUIRED, (time, e_a, omega1, omega2), strict=True)}
    for name, values in arrays.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise UserError(f"{source}: line {bad[0] + 2}: column {named[name]}: "
                            f"{float(values[bad[0]])} is not finite")
    n = len(arrays["time"])
    if n < MIN_SAMPLES:
        raise UserError(f"{source}: {n} samples; the identification needs at least "
                        f"{MIN_SAMPLES}")
    step = _check_time(source, arrays["time"], named["time"])
    _check_excitation(source, arrays, named)
    return Record(arrays["time"], arrays["e_a"], arrays["omega1"], arrays["omega2"], step,
                  source, tuple(columns))


def _check_time(source: str, time: np.ndarray, column: str) -> float:
    """Return the sample period; raise when time does not increase evenly."""
    periods = np.diff(time)
    bad = np.flatnonzero(periods <= 0)
    if bad.size:
        k = bad[0] + 1
        raise UserError(f"{source}: line {k + 2}: column {column}: {float(time[k])!r} does not "
                        f"increase (previous line: {float(time[k - 1])!r})")
    step = float(np.median(periods))
    uneven = np.flatnonzero(np.abs(periods - step) > _EVEN * step)
    if uneven.size:
        k = uneven[0] + 1
        raise UserError(f"{source}: line {k + 2}: column {column}: uneven sampling (period "
                        f"{periods[k - 1]:.6g} s here, {step:.6g} s elsewhere); the "
                        "identification needs a fixed sample period")
    return (float(time[-1]) - float(time[0])) / (len(time) - 1)


def _check_excitation(source: str, arrays: dict[str, np.ndarray], named: dict[str, str]
                      ) -> None:
    """Raise when the voltage is zero throughout or the record does not start at rest."""
    if not np.any(arrays["e_a"] != 0.0):
        raise UserError(f"{source}: column {named['e_a']}: the voltage is zero throughout: no "
                        "excitation, nothing to identify")
    for name in ("omega1", "omega2"):
        speed = arrays[name]
        peak = float(np.max(np.abs(speed)))
        if peak == 0.0:
            raise UserError(f"{source}: column {named[name]}: the joint never moves: no excitation "
                            "of its parameters")
        if abs(speed[0]) > _AT_REST * peak:
            raise UserError(f"{source}: line 2: column {named[name]}: {float(speed[0])!r} rad/s; "
                            "the record must start at rest (the model starts from rest)")
