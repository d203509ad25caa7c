"""The variable table of the loop FMU ``FlexibleJointLoop``, from the plant's and the controller's.

The loop's inputs are the setpoint ``omega_ref`` (the controller's) and the disturbance
``tau_d2`` (the plant's); its outputs are the plant's state and what the controller computes
(``e_a`` and the gains); its parameters are those of both, plus the internal control period.
The rows come from the two tables, so names, units and descriptions stay the same as in
``FlexibleJointPlant`` and ``FuzzyPID``.  Standard library only: this runs inside the FMU, and
takes the two tables as arguments so that it imports no sibling package.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

from ..variable_table import VariableRow

__all__ = [
    "CONTROL_PERIOD",
    "CONTROL_PERIOD_ROW",
    "DESCRIPTION",
    "INPUTS",
    "MODEL_NAME",
    "check_loop",
    "loop_defaults",
    "loop_variables",
]

MODEL_NAME = "FlexibleJointLoop"
DESCRIPTION = (
    "Closed loop of the paper's fuzzy PID (section 4) and the flexible-joint plant "
    "(eqs. 1-10) in one FMU: the controller samples the plant every control_period and holds "
    "its voltage over the period, exactly as the two FMUs stepped in gauss-seidel order."
)
INPUTS = ("omega_ref", "tau_d2")
CONTROL_PERIOD = 0.005
CONTROL_PERIOD_ROW = VariableRow(
    "control_period", "parameter", "fixed", "s",
    ("Internal step of the loop: the controller samples and the plant is held over it; a "
     "communication step must be a whole multiple of it"),
)


def loop_variables(plant: Sequence[VariableRow],
                   controller: Sequence[VariableRow]) -> tuple[VariableRow, ...]:
    """Combine the plant's and the controller's tables into the loop's.

    Parameters
    ----------
    plant, controller : sequence of VariableRow
        The tables of ``FlexibleJointPlant`` and ``FuzzyPID``.

    Returns
    -------
    tuple of VariableRow
        Inputs, then the plant's outputs, the controller's outputs, the plant's parameters,
        the controller's parameters and ``control_period``.

    Raises
    ------
    ValueError
        If a name would appear twice.
    """
    def where(table: Sequence[VariableRow], causality: str) -> list[VariableRow]:
        return [row for row in table if row.causality == causality]

    rows = [r for r in controller if r.name == "omega_ref"]
    rows += [r for r in plant if r.name == "tau_d2"]
    rows += where(plant, "output") + where(controller, "output") + where(plant, "parameter")
    rows += where(controller, "parameter") + [CONTROL_PERIOD_ROW]
    names = [r.name for r in rows]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"names in both tables: {', '.join(twice)}")
    return tuple(rows)


def loop_defaults(plant: Mapping[str, float], controller: Mapping[str, float]) -> dict[str, float]:
    """The start values of the loop's parameters: both sets and ``control_period``."""
    return {**plant, **controller, "control_period": CONTROL_PERIOD}


def check_loop(values: Mapping[str, float], plant_names: Sequence[str],
               validate_plant: Callable[[dict[str, float]], list[str]],
               validate_controller: Callable[[dict[str, float]], list[str]]) -> list[str]:
    """Every problem with the loop's parameters: the plant's checks on the plant's names,
    the controller's on the rest, and ``control_period`` finite and > 0.

    The two validators come as arguments, so that this module imports no sibling package.
    """
    plant = {k: v for k, v in values.items() if k in plant_names}
    controller = {k: v for k, v in values.items()
                  if k not in plant_names and k != "control_period"}
    problems = validate_plant(plant) + validate_controller(controller)
    period = values.get("control_period", 1.0)
    if not (math.isfinite(period) and period > 0.0):
        problems.append(f"control_period = {period!r} must be finite and > 0")
    return problems
