"""Verdicts: one check of one run (a requirement or a baseline signal), and the verdict table.

A :class:`Verdict` is what ``flexjoint test``, its JUnit XML, its HTML report and the pytest
plugin all show: the scenario and run, the check's name, what was measured, the bound it
was held to, pass or fail, and for a failure the detail (when and by how much).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["Verdict", "format_number", "format_verdicts"]


@dataclass(frozen=True)
class Verdict:
    """The outcome of one check of one run.

    Attributes
    ----------
    scenario : str
        The scenario's name.
    run : str
        The run's name.
    name : str
        The check: a requirement's name (``settling_time_s<=0.5``) or ``baseline SIGNAL``.
    kind : str
        ``"requirement"`` or ``"baseline"``.
    measured : str
        What the run gave, with its unit (``0.189 s``, ``never``, ``[-3.2, 24] V``).
    bound : str
        What it was held to (``<= 0.5 s``, ``in [-24, 24] V``, a tube's tolerances).
    passed : bool
        Whether the run meets it.
    detail : str
        For a failure: where and by how much (the first and the worst time outside, the
        value and the allowed band); empty for a pass.
    """

    scenario: str
    run: str
    name: str
    kind: str
    measured: str
    bound: str
    passed: bool
    detail: str = ""

    @property
    def status(self) -> str:
        """``pass`` or ``FAIL``."""
        return "pass" if self.passed else "FAIL"

    def message(self) -> str:
        """One line: ``measured M against bound B`` and, for a failure, the detail."""
        text = f"measured {self.measured} against {self.bound}"
        return f"{text}: {self.detail}" if self.detail else text


def format_number(value: float) -> str:
    """A measured value for a table: four significant digits (``0.1886``, ``-24``)."""
    return f"{value:.4g}"


def format_verdicts(verdicts: Sequence[Verdict]) -> str:
    """The verdict table: one row per check, then the detail of every failure.

    Parameters
    ----------
    verdicts : sequence of Verdict
        The checks of one or more scenarios.

    Returns
    -------
    str
        Columns scenario, run, requirement, measured, bound, verdict; a closing line with the
        counts (``12 checks: 11 passed, 1 failed``).
    """
    rows = [["scenario", "run", "requirement", "measured", "bound", "verdict"]]
    rows += [[v.scenario, v.run, v.name, v.measured, v.bound, v.status] for v in verdicts]
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = []
    for number, row in enumerate(rows):
        lines.append("  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
        if number == 0:
            lines.append("  ".join("-" * w for w in widths))
    failed = [v for v in verdicts if not v.passed]
    for verdict in failed:
        lines.append(f"FAIL {verdict.scenario}/{verdict.run}: {verdict.name}: "
                     f"{verdict.message()}")
    lines.append(f"{len(verdicts)} checks: {len(verdicts) - len(failed)} passed, "
                 f"{len(failed)} failed")
    return "\n".join(lines)
