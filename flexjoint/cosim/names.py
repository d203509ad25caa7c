"""The master's vocabulary: its orderings and how a variable is named, ``instance.variable``.

Standard library only, so that the command line can build its parser without numpy or fmpy.
"""

from __future__ import annotations

from collections.abc import Mapping

__all__ = ["ORDERINGS", "instance_of", "split_name", "values_of"]

ORDERINGS = ("gauss-seidel", "jacobi")
"""How the master steps its FMUs: ``gauss-seidel`` (each FMU on the outputs of those before
it, in the order given) or ``jacobi`` (every FMU on the outputs of the last step)."""


def split_name(name: str) -> tuple[str, str]:
    """Split ``instance.variable`` at its first dot (a variable name may hold dots).

    Raises
    ------
    ValueError
        When ``name`` has no instance or no variable part.
    """
    instance, dot, variable = name.partition(".")
    if not dot or not instance or not variable:
        raise ValueError(f"'{name}' is not of the form instance.variable")
    return instance, variable


def instance_of(name: str) -> str:
    """The instance part of ``instance.variable`` (the whole name when it has no dot)."""
    return name.partition(".")[0]


def values_of(instance: str, values: Mapping[str, float]) -> dict[str, float]:
    """The values of ``instance``'s variables, by variable name, from ``instance.variable`` keys."""
    return {name.partition(".")[2]: value for name, value in values.items()
            if instance_of(name) == instance}
