"""Variable tables of the controller FMUs ``PID`` and ``FuzzyPID`` (docs/fmus.md).

Each row is a :class:`~flexjoint.fmu.variable_table.VariableRow`; the start values of the
parameters are in ``PID_DEFAULTS`` and ``FUZZY_DEFAULTS``.  Gains act on the speed error in
rad/s: ``Kp`` in V per rad/s, ``Ki`` in V per rad (it integrates ``Ki*e``), ``Kd`` in V per
rad/s^2.  The tables drive registration, the modelDescription units, docs and tests.
Standard library only: they run inside the FMUs.
"""

from __future__ import annotations

from ..variable_table import VariableRow, rows
from .tuned import FUZZY_TUNED, PID_TUNED

__all__ = [
    "FUZZY_DEFAULTS",
    "FUZZY_DESCRIPTION",
    "FUZZY_VARIABLES",
    "PID_DEFAULTS",
    "PID_DESCRIPTION",
    "PID_VARIABLES",
]

_IO: tuple[VariableRow, ...] = rows(
    ("omega_ref", "input", "continuous", "rad/s",
     "Desired speed of joint II (2000 deg/s = 34.906585 rad/s in the paper)"),
    ("omega2", "input", "continuous", "rad/s", "Measured speed of joint II"),
    ("omega1", "input", "continuous", "rad/s", "Measured speed of joint I"),
    ("e_a", "output", "discrete", "V",
     "Voltage command, held over the step, saturated to [-u_max, u_max]"),
    ("Kp", "output", "discrete", "V.s/rad", "Proportional gain in force this step"),
    ("Ki", "output", "discrete", "V/rad", "Integral gain in force this step (integrates Ki*e)"),
    ("Kd", "output", "discrete", "V.s2/rad", "Derivative gain in force this step"),
)

_FUZZY_INCREMENTS: tuple[VariableRow, ...] = rows(
    ("dKp", "output", "discrete", "V.s/rad", "Fuzzy increment of Kp this step (eq. 15)"),
    ("dKi", "output", "discrete", "V/rad", "Fuzzy increment of Ki this step (eq. 16)"),
    ("dKd", "output", "discrete", "V.s2/rad", "Fuzzy increment of Kd this step (eq. 17)"),
)

_PID_PARAMETERS: tuple[VariableRow, ...] = rows(
    ("Kp0", "parameter", "tunable", "V.s/rad", "Proportional gain (K'p of eq. 15)"),
    ("Ki0", "parameter", "tunable", "V/rad", "Integral gain (K'i of eq. 16)"),
    ("Kd0", "parameter", "tunable", "V.s2/rad", "Derivative gain (K'd of eq. 17)"),
    ("u_max", "parameter", "tunable", "V", "Voltage limit of the command, > 0"),
    ("k_sync", "parameter", "tunable", "V.s/rad",
     "Gain on the speed difference: e_a gets -k_sync*(omega1 - omega2); 0 = off"),
    ("tau_de", "parameter", "tunable", "s",
     "Time constant of the first-order filter on the error rate; 0 = plain difference"),
)

_FUZZY_PARAMETERS: tuple[VariableRow, ...] = rows(
    ("q_e", "parameter", "tunable", "s/rad",
     "Quantization factor of the deviation: fuzzy input clip(q_e*d, -3, 3)"),
    ("q_de", "parameter", "tunable", "s2/rad",
     "Quantization factor of the deviation rate: fuzzy input clip(q_de*dd, -3, 3)"),
    ("s_Kp", "parameter", "tunable", "V.s/rad", "Scale factor: dKp = s_Kp * y_p"),
    ("s_Ki", "parameter", "tunable", "V/rad", "Scale factor: dKi = s_Ki * y_i"),
    ("s_Kd", "parameter", "tunable", "V.s2/rad", "Scale factor: dKd = s_Kd * y_d"),
)

PID_DESCRIPTION = (
    "Conventional fixed-gain discrete PID of section 5 on the speed of joint II, with the "
    "speed-difference term and anti-windup; sample-and-hold at the communication step."
)
FUZZY_DESCRIPTION = (
    "Fuzzy PID of section 4: Table 1's rules (eqs. 19-22) schedule the gains of the discrete "
    "PID (eqs. 15-17) from the speed deviation of joint II and its rate."
)

PID_VARIABLES: tuple[VariableRow, ...] = _IO + _PID_PARAMETERS
FUZZY_VARIABLES: tuple[VariableRow, ...] = (_IO + _FUZZY_INCREMENTS + _PID_PARAMETERS
                                             + _FUZZY_PARAMETERS)

PID_DEFAULTS: dict[str, float] = dict(PID_TUNED)
FUZZY_DEFAULTS: dict[str, float] = dict(FUZZY_TUNED)
