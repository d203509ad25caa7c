"""Reading checked values out of TOML data, collecting every problem with its file and key.

:class:`TableReader` never raises on bad data: each getter returns None (or the default) and
records a problem ``FILE: KEY: what is wrong``, so that a file is checked whole and the user
sees every problem at once.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from flexjoint.scenarios.units import known_units, psd_to_si, to_si

__all__ = ["REQUIRED", "TableReader", "join_key"]

REQUIRED = object()
"""A default meaning: the key must be present."""


def join_key(where: str, key: str) -> str:
    """Join a key path: ``join_key("runs.pid", "fmus")`` is ``runs.pid.fmus``."""
    return f"{where}.{key}" if where and key else where or key


class TableReader:
    """Typed getters over TOML tables that record problems instead of raising.

    Parameters
    ----------
    source : str
        The file's name, the first part of every problem.
    """

    def __init__(self, source: str) -> None:
        """Start with no problem."""
        self.source = source
        self.problems: list[str] = []

    def problem(self, key: str, text: str) -> None:
        """Record a problem at ``key``."""
        self.problems.append(f"{self.source}: {key}: {text}")

    def known_keys(self, table: Mapping[str, Any], allowed: tuple[str, ...], where: str) -> None:
        """Record every key of ``table`` that is not in ``allowed``."""
        for key in table:
            if key not in allowed:
                self.problem(join_key(where, key), f"unknown key (known: {', '.join(allowed)})")

    def table(self, data: Mapping[str, Any], key: str, where: str, required: bool = False
              ) -> dict[str, Any]:
        """The sub-table ``key`` ({} when absent or not a table)."""
        value = data.get(key)
        if value is None:
            if required:
                self.problem(join_key(where, key), "missing (a table is required)")
            return {}
        if not isinstance(value, dict):
            self.problem(join_key(where, key), f"{value!r} is not a table")
            return {}
        return value

    def number(self, data: Mapping[str, Any], key: str, where: str, default: Any = REQUIRED
               ) -> float | None:
        """A finite number as float; ``default`` when absent (REQUIRED: a problem)."""
        name = join_key(where, key)
        if key not in data:
            if default is REQUIRED:
                self.problem(name, "missing (a number is required)")
                return None
            return default
        return self.finite(data[key], name)

    def finite(self, value: Any, key: str) -> float | None:
        """``value`` as a float when it is a finite number, else None and a problem."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.problem(key, f"{value!r} is not a number")
            return None
        if not math.isfinite(value):
            self.problem(key, f"{value!r} is not finite")
            return None
        return float(value)

    def integer(self, data: Mapping[str, Any], key: str, where: str) -> int | None:
        """A required integer >= 0."""
        if key not in data:
            self.problem(join_key(where, key), "missing (an integer >= 0 is required)")
            return None
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            self.problem(join_key(where, key), f"{value!r} is not an integer >= 0")
            return None
        return value

    def string(self, data: Mapping[str, Any], key: str, where: str, default: Any = REQUIRED,
               choices: tuple[str, ...] | None = None) -> str | None:
        """A string (one of ``choices`` when given); ``default`` when absent."""
        name = join_key(where, key)
        if key not in data:
            if default is REQUIRED:
                self.problem(name, "missing (a string is required)")
                return None
            return default
        value = data[key]
        if not isinstance(value, str):
            self.problem(name, f"{value!r} is not a string")
            return None
        if choices and value not in choices:
            self.problem(name, f"'{value}' is not one of {', '.join(choices)}")
            return None
        return value

    def quantity(self, data: Mapping[str, Any], key: str, where: str
                 ) -> tuple[float | None, str | None]:
        """A required number ``key`` with an optional ``unit`` beside it, in SI.

        Returns
        -------
        tuple of (float or None, str or None)
            The value in SI and its SI unit (None when given without a unit).
        """
        number = self.number(data, key, where)
        unit = self.string(data, "unit", where, None)
        return self.converted(number, unit, join_key(where, "unit"))

    def value(self, raw: Any, key: str) -> tuple[float | None, str | None]:
        """A number (SI) or a table ``{value = x, unit = "deg/s"}``, in SI with its SI unit."""
        if isinstance(raw, dict):
            self.known_keys(raw, ("value", "unit"), key)
            number = self.number(raw, "value", key)
            unit = self.string(raw, "unit", key)
            if unit is None:
                return None, None
            return self.converted(number, unit, join_key(key, "unit"))
        return self.finite(raw, key), None

    def converted(self, number: float | None, unit: str | None, key: str
                  ) -> tuple[float | None, str | None]:
        """``number`` in ``unit`` converted to SI (unit None: taken as SI already)."""
        if number is None or unit is None:
            return number, None
        try:
            return to_si(number, unit)
        except KeyError:
            self.problem(key, f"unknown unit '{unit}' (known: {known_units()})")
            return None, None

    def psd(self, data: Mapping[str, Any], where: str) -> tuple[float | None, str | None]:
        """A required PSD height ``psd`` >= 0 with an optional ``unit`` (``U^2/Hz``), in SI.

        Returns
        -------
        tuple of (float or None, str or None)
            The PSD in SI and the SI unit ``U`` of the signal (None without a unit).
        """
        value = self.number(data, "psd", where)
        unit = self.string(data, "unit", where, None)
        if value is None:
            return None, None
        if value < 0:
            self.problem(join_key(where, "psd"), f"{value!r} must be >= 0")
            return None, None
        if unit is None:
            return value, None
        try:
            return psd_to_si(value, unit)
        except KeyError:
            self.problem(join_key(where, "unit"), f"unknown PSD unit '{unit}' (write U^2/Hz "
                         f"or (U)^2/Hz with U one of {known_units()})")
            return None, None
