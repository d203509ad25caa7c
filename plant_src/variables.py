"""The variable table of the plant FMU ``FlexibleJointPlant`` (docs/fmus.md).

Each row is a :class:`~flexjoint.fmu.variable_table.VariableRow`.  This one table drives
the FMU's registration, the modelDescription fix-up (units), the FMU's documentation and
the tests.  Standard library only: it runs inside the FMU.
"""

from __future__ import annotations

from ..variable_table import VariableRow, rows
from .parameters import DEFAULTS

__all__ = ["DESCRIPTION", "MODEL_NAME", "START_VALUES", "VARIABLES"]

MODEL_NAME = "FlexibleJointPlant"
DESCRIPTION = (
    "DC motor, harmonic reducer, joint I, torsion spring and joint II of a flexible-joint "
    "robot (eqs. 1-10 of the paper; C1 term as eq. (7) into eq. (5) gives it, "
    "C1*omega1/(J*i_m**2)), with Coulomb friction and "
    "stiction on both joints; exact zero-order-hold integration."
)

VARIABLES: tuple[VariableRow, ...] = rows(
    ("e_a", "input", "continuous", "V", "Armature voltage of the DC motor (eq. 2)"),
    ("tau_d2", "input", "continuous", "N.m",
     "External torque on joint II, a disturbance; positive drives it forward (eq. 9)"),
    ("theta1", "output", "continuous", "rad", "Rotation angle of joint I"),
    ("omega1", "output", "continuous", "rad/s", "Angular speed of joint I"),
    ("theta2", "output", "continuous", "rad", "Rotation angle of joint II"),
    ("omega2", "output", "continuous", "rad/s", "Angular speed of joint II"),
    ("i_d", "output", "continuous", "A", "Armature current of the DC motor (eq. 4)"),
) + tuple(
    VariableRow(name, "parameter", "fixed", par.unit, f"{par.description} [{par.source}]")
    for name, par in DEFAULTS.items()
)

START_VALUES: dict[str, float] = {name: par.value for name, par in DEFAULTS.items()}
