"""One row of an FMU's variable table: the single description of a variable.

Each FMU's table (``plant.variables``, ``controller.variables``, ``loop.variables``) drives
the slave's registration, the model description's units, the FMU's documentation page and
the tests.  Standard library only: it runs inside the FMUs.
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["VariableRow", "rows"]


class VariableRow(NamedTuple):
    """A variable of an FMU: what the model description says of it."""

    name: str
    causality: str
    """``input``, ``output`` or ``parameter``."""
    variability: str
    """``continuous``, ``discrete``, ``fixed`` or ``tunable``."""
    unit: str
    """The unit's name, one of ``flexjoint.build.SI_BASE_UNITS``."""
    description: str


def rows(*entries: tuple[str, str, str, str, str]) -> tuple[VariableRow, ...]:
    """The table of the given ``(name, causality, variability, unit, description)`` entries."""
    return tuple(VariableRow(*entry) for entry in entries)
