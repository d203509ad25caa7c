"""Units a scenario file may use, and their conversion to SI (used only at the edges).

Inside flexjoint every value is SI; a scenario may give a value in another unit when it says
so (``unit = "deg/s"``), and the loader converts it here.  A power spectral density is given
as ``"U^2/Hz"`` or ``"(U)^2/Hz"`` for any unit ``U`` of the table.
"""

from __future__ import annotations

import math
import re

__all__ = ["UNIT_CONVERSIONS", "known_units", "psd_to_si", "to_si"]

UNIT_CONVERSIONS: dict[str, tuple[str, float]] = {
    "1": ("1", 1.0),
    "s": ("s", 1.0),
    "ms": ("s", 1e-3),
    "rad": ("rad", 1.0),
    "deg": ("rad", math.pi / 180.0),
    "rad/s": ("rad/s", 1.0),
    "deg/s": ("rad/s", math.pi / 180.0),
    "rpm": ("rad/s", math.pi / 30.0),
    "V": ("V", 1.0),
    "mV": ("V", 1e-3),
    "A": ("A", 1.0),
    "mA": ("A", 1e-3),
    "N.m": ("N.m", 1.0),
    "mN.m": ("N.m", 1e-3),
}
"""Unit name -> (SI unit, factor): ``value_si = factor * value``."""

_PSD = re.compile(r"^\(?(?P<unit>[^()^]+?)\)?\^2/Hz$")


def to_si(value: float, unit: str) -> tuple[float, str]:
    """Convert a value to SI.

    Parameters
    ----------
    value : float
        The value in ``unit``.
    unit : str
        A name of :data:`UNIT_CONVERSIONS`.

    Returns
    -------
    tuple of (float, str)
        The value in SI and the SI unit's name.

    Raises
    ------
    KeyError
        When the unit is not in :data:`UNIT_CONVERSIONS`.
    """
    si_unit, factor = UNIT_CONVERSIONS[unit]
    return value * factor, si_unit


def psd_to_si(value: float, unit: str) -> tuple[float, str]:
    """Convert a power spectral density ``U^2/Hz`` to ``SI(U)^2/Hz``.

    Parameters
    ----------
    value : float
        The PSD height in ``unit``.
    unit : str
        ``"(deg/s)^2/Hz"``, ``"V^2/Hz"``: a unit of :data:`UNIT_CONVERSIONS` squared, per hertz.

    Returns
    -------
    tuple of (float, str)
        The PSD in SI and the SI unit ``U`` whose square per hertz it is.

    Raises
    ------
    KeyError
        When the unit is not of that form.

    Examples
    --------
    >>> psd_to_si(0.4, "(deg/s)^2/Hz")[1]
    'rad/s'
    """
    match = _PSD.match(unit.replace(" ", ""))
    if not match or match["unit"] not in UNIT_CONVERSIONS:
        raise KeyError(unit)
    si_unit, factor = UNIT_CONVERSIONS[match["unit"]]
    return value * factor * factor, si_unit


def known_units() -> str:
    """The unit names, comma separated, for messages."""
    return ", ".join(UNIT_CONVERSIONS)
