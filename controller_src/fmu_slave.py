"""The pythonfmu slaves ``PID`` and ``FuzzyPID``: thin shells over :mod:`.pid` and :mod:`.fuzzy_pid`.

This module only runs inside the built FMUs, where ``flexjoint build`` places this package
beside the shared FMI shell under one bundle package (hence the ``..`` import).  The
controller samples its inputs at the start of each step and holds ``e_a`` over the step.
"""

from __future__ import annotations

from ..fmi_shell import TableSlave
from .fuzzy_pid import fuzzy_pid_step, validate_fuzzy_pid_parameters
from .pid import PidState, pid_step, validate_parameters
from .variables import (
    FUZZY_DEFAULTS,
    FUZZY_DESCRIPTION,
    FUZZY_VARIABLES,
    PID_DEFAULTS,
    PID_DESCRIPTION,
    PID_VARIABLES,
)


class _ControllerSlave(TableSlave):
    """What both controllers share: the PID state, its FMU state and the measured inputs."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._state = PidState()
        self.Kp, self.Ki, self.Kd = self.Kp0, self.Ki0, self.Kd0

    def _start(self) -> None:
        self._state = PidState()
        self.e_a = 0.0
        self.Kp, self.Ki, self.Kd = self.Kp0, self.Ki0, self.Kd0  # in force until the first step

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

    def _advance(self, current_time: float, step_size: float) -> None:
        step = pid_step(self._state, omega_ref=self.omega_ref, omega2=self.omega2,
                        omega1=self.omega1, h=step_size, Kp=self.Kp0, Ki=self.Ki0, Kd=self.Kd0,
                        k_sync=self.k_sync, u_max=self.u_max, tau_de=self.tau_de)
        self._state = step.state
        self.e_a, self.Kp, self.Ki, self.Kd = step.u, self.Kp0, self.Ki0, self.Kd0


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

    def _advance(self, current_time: float, step_size: float) -> None:
        step = fuzzy_pid_step(self._state, omega_ref=self.omega_ref, omega2=self.omega2,
                              omega1=self.omega1, h=step_size, Kp0=self.Kp0, Ki0=self.Ki0,
                              Kd0=self.Kd0, q_e=self.q_e, q_de=self.q_de, s_Kp=self.s_Kp,
                              s_Ki=self.s_Ki, s_Kd=self.s_Kd, k_sync=self.k_sync,
                              u_max=self.u_max, tau_de=self.tau_de)
        self._state = step.state
        self.e_a = step.u
        self.dKp, self.dKi, self.dKd, self.Kp, self.Ki, self.Kd = step.gains
