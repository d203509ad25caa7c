"""The variable table of the encoder FMU ``EncoderSpeed`` (docs/fmus.md).

Each row is a :class:`~flexjoint.fmu.variable_table.VariableRow`.  The FMUs have Real
variables only, so ``counts_per_rev`` and ``smoothing`` are Reals that must hold whole
numbers (:func:`flexjoint.fmu.encoder.core.validate`).  Standard library only: it runs inside
the FMU.
"""

from __future__ import annotations

from ..variable_table import VariableRow, rows
from .core import COUNTS_PER_REV

__all__ = ["DEFAULTS", "DESCRIPTION", "MODEL_NAME", "VARIABLES"]

MODEL_NAME = "EncoderSpeed"
DESCRIPTION = (
    "An incremental encoder read as a speed sensor, as on the paper's rig: the count "
    "floor(theta*gear_ratio*counts_per_rev/(2 pi) + offset) at each communication point, the "
    "count difference over the step as a speed, the mean of the last smoothing speeds as the "
    "output, held over the step (no delay beyond the counts up to the step's start)."
)

VARIABLES: tuple[VariableRow, ...] = rows(
    ("theta", "input", "continuous", "rad",
     "Angle of the joint the encoder measures (the encoder shaft turns gear_ratio times as far)"),
    ("omega", "output", "discrete", "rad/s",
     ("Speed estimate of the joint: the mean of the last smoothing count-difference speeds "
     "(fewer while fewer exist, 0 at the start), from the counts up to the step's start")),
    ("counts_per_rev", "parameter", "fixed", "1",
     ("Counts per revolution of the encoder shaft, a whole number >= 1 (4000: 1000 lines read "
     "in quadrature)")),
    ("gear_ratio", "parameter", "fixed", "1",
     "Encoder shaft turns per joint turn, > 0 (19 for encoder I on the motor, 1 for encoder II)"),
    ("smoothing", "parameter", "fixed", "1",
     ("Moving-average order: how many count-difference speeds are averaged, a whole number "
     "from 1 to 1000")),
    ("offset", "parameter", "fixed", "1",
     ("Where the joint's zero lies between two counts, in counts, [0, 1) (a seeded random "
     "offset makes the rounding realistic)")),
)

DEFAULTS: dict[str, float] = {"counts_per_rev": float(COUNTS_PER_REV), "gear_ratio": 1.0,
                              "smoothing": 4.0, "offset": 0.0}
"""Encoder II of the rig: 4000 counts per revolution on joint II, order-4 smoothing."""
