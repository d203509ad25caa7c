"""Default parameters of the flexible-joint plant, each with its unit and source.

This is the one file of plant defaults: the FMU, the build, the master, the
identification and the tests read it.  K, C1, C2, f1 and f2 are the values the paper
identified in section 3.  The paper gives no motor or inertia data (Table A1 only
names them), so the others are representative values of a 24 V maxon RE 25 class
motor and of small mass blocks (docs/model.md lists them with their sources).

Only the Python standard library is used: this module runs inside the plant FMU.
"""

from __future__ import annotations

import math
from typing import NamedTuple

__all__ = ["DEFAULTS", "NON_NEGATIVE", "STRICTLY_POSITIVE", "Parameter", "validate"]


class Parameter(NamedTuple):
    """One plant parameter: default value (SI), unit, meaning and where the value comes from."""

    value: float
    unit: str
    description: str
    source: str


_MOTOR = "representative maxon RE 25 class motor (the paper gives no datasheet values)"
_BLOCKS = "representative small mass block (the paper's CAD values are not given)"
_IDENT = "identified in the paper, section 3"

DEFAULTS: dict[str, Parameter] = {
    "J0": Parameter(1.03e-6, "kg.m2", "Moment of inertia of the DC motor shaft", _MOTOR),
    "Jr": Parameter(1.0e-7, "kg.m2", "Moment of inertia of the harmonic reducer", _MOTOR),
    "J1": Parameter(1.0e-4, "kg.m2", "Moment of inertia of joint I", _BLOCKS),
    "J2": Parameter(2.0e-5, "kg.m2", "Moment of inertia of joint II", _BLOCKS),
    "i_m": Parameter(19.0, "1", "Reduction ratio of the harmonic reducer", _MOTOR),
    "R": Parameter(2.32, "Ohm", "Armature resistance of the DC motor", _MOTOR),
    "L": Parameter(0.24e-3, "H", "Armature inductance of the DC motor", _MOTOR),
    "Ke": Parameter(0.02346, "V.s/rad", "Back EMF constant of the DC motor", _MOTOR),
    "Km": Parameter(0.0234, "N.m/A", "Motor torque constant", _MOTOR),
    "K": Parameter(0.00183, "N.m/rad", "Torsional stiffness of the joint connecting shaft", _IDENT),
    "C1": Parameter(
        1.0e-4, "N.m.s/rad", "Viscous friction coefficient of joint I (connecting shaft)", _IDENT
    ),
    "C2": Parameter(5.65e-6, "N.m.s/rad", "Viscous friction coefficient of joint II", _IDENT),
    "f1": Parameter(0.16813, "N.m", "Coulomb (static) friction torque of joint I", _IDENT),
    "f2": Parameter(0.00142, "N.m", "Coulomb (static) friction torque of joint II", _IDENT),
}

STRICTLY_POSITIVE = ("J0", "Jr", "J1", "J2", "i_m", "R", "L", "Ke", "Km")
"""Parameters that must be > 0: inertias, ratio, resistance, inductance, motor constants."""

NON_NEGATIVE = ("K", "C1", "C2", "f1", "f2")
"""Parameters that must be >= 0: stiffness, viscous and Coulomb friction."""


def validate(values: dict[str, float]) -> list[str]:
    """Return every problem with a set of plant parameters, one readable line each.

    Parameters
    ----------
    values : dict
        Parameter name to value (SI units).  Unknown names are reported too.

    Returns
    -------
    list of str
        Empty when the parameters describe a physical plant.
    """
    problems = [f"unknown plant parameter '{name}'" for name in values if name not in DEFAULTS]
    for name, value in values.items():
        if name not in DEFAULTS:
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            problems.append(f"{name} = {value!r} is not a finite number")
        elif name in STRICTLY_POSITIVE and value <= 0:
            problems.append(f"{name} = {value!r} must be > 0 ({DEFAULTS[name].description})")
        elif name in NON_NEGATIVE and value < 0:
            problems.append(f"{name} = {value!r} must be >= 0 ({DEFAULTS[name].description})")
    return problems
