"""The pythonfmu slaves ``PID`` and ``FuzzyPID``: thin shells over the PID and fuzzy PID cores.

This module only runs inside the built FMUs, where ``flexjoint build`` places this package
beside the shared FMI shell under one bundle package (hence the ``..`` import).  The
controller samples its inputs at the start of each step and holds ``e_a`` over the step.
The control law is built, with its parameters bound, when the model starts and whenever a
parameter is retuned, so a step only passes the inputs to it.
"""

from __future__ import annotations

import math

from ..shell import TableSlave
from .fuzzy_pid import FuzzyPidLaw, validate_fuzzy_pid_parameters
from .pid import PidLaw, PidState, validate_parameters
from .variables import (
    FUZZY_DEFAULTS,
    FUZZY_DESCRIPTION,
    FUZZY_VARIABLES,
    PID_DEFAULTS,
    PID_DESCRIPTION,
    PID_VARIABLES,
)


class _ControllerSlave(TableSlave):
    """What both controllers share: the PID state, the bound law, the FMU state, the step."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._state = PidState()
        self._law: PidLaw | FuzzyPidLaw | None = None
        self.Kp, self.Ki, self.Kd = self.Kp0, self.Ki0, self.Kd0

    def _bind_law(self) -> PidLaw | FuzzyPidLaw:
        """The control law with the current parameters (valid ones make a useful law; with
        impossible ones the shell refuses every step before the law is used)."""
        raise NotImplementedError

    def _store_gains(self, gains: tuple[float, ...]) -> None:
        """Store ``(dKp, dKi, dKd, Kp, Ki, Kd)`` in the gain outputs this FMU has."""
        self.Kp, self.Ki, self.Kd = gains[3], gains[4], gains[5]

    def _start(self) -> None:
        self._state = PidState()
        self._law = self._bind_law()
        self.e_a = 0.0
        self.Kp, self.Ki, self.Kd = self.Kp0, self.Ki0, self.Kd0  # in force until the first step

    def _retune(self, name: str, value: float) -> None:
        super()._retune(name, value)
        self._law = self._bind_law()  # the value in force now: the new one, or the old one kept

    def _advance(self, current_time: float, step_size: float) -> str | None:
        e_a, _, _, gains, state = self._law.step(
            self._state, self.omega_ref, self.omega2, self.omega1, step_size)
        if not math.isfinite(sum(gains, e_a + state.integral + state.e_prev + state.de_filt)):
            return (f"the command or the PID state is not finite (e_a = {e_a!r}, state "
                    f"{state.to_tuple()!r}): the speeds omega_ref = {self.omega_ref!r}, "
                    f"omega2 = {self.omega2!r}, omega1 = {self.omega1!r} overflow float64")
        self.e_a, self._state = e_a, state
        self._store_gains(gains)
        return None

    def _internal_state(self) -> list[float]:
        return list(self._state.to_tuple())

    def _load_internal_state(self, values: list[float]) -> None:
        self._state = PidState.from_sequence(values)


class PID(_ControllerSlave):
    """FMI 2.0 co-simulation slave of the conventional fixed-gain PID (section 5)."""

    VARIABLES = PID_VARIABLES
    DEFAULTS = PID_DEFAULTS

    def __init__(self, **kwargs):
        """Create the slave with the shipped gains."""
        super().__init__(**kwargs)
        self.description = PID_DESCRIPTION

    def _check_parameters(self) -> list[str]:
        return validate_parameters(self.parameter_values())

    def _bind_law(self) -> PidLaw:
        return PidLaw.from_parameters(self.parameter_values())


class FuzzyPID(_ControllerSlave):
    """FMI 2.0 co-simulation slave of the fuzzy PID of section 4 (Table 1, eqs. 15-22)."""

    VARIABLES = FUZZY_VARIABLES
    DEFAULTS = FUZZY_DEFAULTS

    def __init__(self, **kwargs):
        """Create the slave with the shipped gains and scale factors."""
        super().__init__(**kwargs)
        self.description = FUZZY_DESCRIPTION

    def _check_parameters(self) -> list[str]:
        return validate_fuzzy_pid_parameters(self.parameter_values())

    def _bind_law(self) -> FuzzyPidLaw:
        return FuzzyPidLaw.from_parameters(self.parameter_values())

    def _store_gains(self, gains: tuple[float, ...]) -> None:
        self.dKp, self.dKi, self.dKd, self.Kp, self.Ki, self.Kd = gains
