"""The fuzzy PID of section 4: Table 1's engine schedules the gains of the PID core.

Gain schedule (eqs. 15-17, DESIGN.md): the fuzzy inputs are the speed deviation
``d = omega2 - omega_ref = -e`` and its rate ``dd = -de`` (the rate the PID uses, filtered),
quantised as ``x = clip(q_e*d, -3, 3)``, ``y = clip(q_de*dd, -3, 3)``; the engine's centre
averages ``(y_Kp, y_Ki, y_Kd)`` on [-3, 3] (eq. 22) are scaled to ``dK = s_K*y_K``; the gains
are ``K = max(0, K0 + dK)``. The PID then runs with these gains (see :mod:`.pid`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

from .fuzzy import infer
from .pid import (
    PARAMETER_RULES,
    U_MAX,
    PidState,
    error_rate,
    pid_output,
    speed_error,
    validate_parameters,
)

__all__ = [
    "FUZZY_PARAMETER_RULES",
    "FuzzyGains",
    "FuzzyPidStep",
    "fuzzy_gains",
    "fuzzy_pid_step",
    "validate_fuzzy_pid_parameters",
]

FUZZY_PARAMETER_RULES: dict[str, str] = {
    **PARAMETER_RULES,
    "q_e": "nonnegative",
    "q_de": "nonnegative",
    "s_Kp": "finite",
    "s_Ki": "finite",
    "s_Kd": "finite",
}
"""What each parameter of the ``FuzzyPID`` controller must be."""


class FuzzyGains(NamedTuple):
    """The fuzzy increments and the gains in force (eqs. 15-17)."""

    dKp: float
    dKi: float
    dKd: float
    Kp: float
    Ki: float
    Kd: float


class FuzzyPidStep(NamedTuple):
    """Result of one fuzzy-PID step."""

    u: float
    """The command held over the step, on [-u_max, u_max] (V)."""
    e: float
    """The error ``omega_ref - omega2`` (rad/s)."""
    de: float
    """The rate the PID used, ``-dd`` of the fuzzy inputs (rad/s^2)."""
    gains: FuzzyGains
    """Increments and gains of this step."""
    state: PidState
    """The state for the next step."""


def fuzzy_gains(
    d: float,
    dd: float,
    *,
    q_e: float,
    q_de: float,
    s_Kp: float,
    s_Ki: float,
    s_Kd: float,
    Kp0: float,
    Ki0: float,
    Kd0: float,
) -> FuzzyGains:
    """The gain schedule: Table 1's increments added to the initial gains (eqs. 15-17).

    Parameters
    ----------
    d, dd : float
        Speed deviation ``-e`` (rad/s) and its rate ``-de`` (rad/s^2).
    q_e, q_de : float
        Quantisation factors: the engine gets ``clip(q_e*d, -3, 3)``, ``clip(q_de*dd, -3, 3)``.
    s_Kp, s_Ki, s_Kd : float
        Scale factors from the universe [-3, 3] to the increments: ``dK = s_K * y_K``.
    Kp0, Ki0, Kd0 : float
        The initial gains K'p, K'i, K'd.

    Returns
    -------
    FuzzyGains
        ``(dKp, dKi, dKd, Kp, Ki, Kd)`` with ``K = max(0, K0 + dK)``.
    """
    y_p, y_i, y_d = infer(q_e * d, q_de * dd)  # infer clips its inputs to [-3, 3]
    d_kp, d_ki, d_kd = s_Kp * y_p, s_Ki * y_i, s_Kd * y_d
    return FuzzyGains(
        d_kp, d_ki, d_kd, max(0.0, Kp0 + d_kp), max(0.0, Ki0 + d_ki), max(0.0, Kd0 + d_kd)
    )


def fuzzy_pid_step(
    state: PidState,
    *,
    omega_ref: float,
    omega2: float,
    omega1: float,
    h: float,
    Kp0: float,
    Ki0: float,
    Kd0: float,
    q_e: float,
    q_de: float,
    s_Kp: float,
    s_Ki: float,
    s_Kd: float,
    k_sync: float = 0.0,
    u_max: float = U_MAX,
    tau_de: float = 0.0,
) -> FuzzyPidStep:
    """One step of the fuzzy PID: error and rate, gain schedule, then the PID core.

    Parameters
    ----------
    state : PidState
        The state from the last step (``PidState()`` before the first).
    omega_ref, omega2, omega1 : float
        Setpoint and measured speeds of joints II and I (rad/s).
    h : float
        Communication step (s), > 0.
    Kp0, Ki0, Kd0, q_e, q_de, s_Kp, s_Ki, s_Kd : float
        See :func:`fuzzy_gains`.
    k_sync, u_max, tau_de : float
        See :func:`.pid.pid_output` and :func:`.pid.error_rate`.

    Returns
    -------
    FuzzyPidStep
        The command, the error, the rate used, the gains and the next state.
    """
    e = speed_error(omega_ref, omega2)
    de = error_rate(state, e, h=h, tau_de=tau_de)
    gains = fuzzy_gains(
        -e,
        -de,
        q_e=q_e,
        q_de=q_de,
        s_Kp=s_Kp,
        s_Ki=s_Ki,
        s_Kd=s_Kd,
        Kp0=Kp0,
        Ki0=Ki0,
        Kd0=Kd0,
    )
    step = pid_output(
        state,
        e,
        de,
        h=h,
        Kp=gains.Kp,
        Ki=gains.Ki,
        Kd=gains.Kd,
        omega1=omega1,
        omega2=omega2,
        k_sync=k_sync,
        u_max=u_max,
    )
    return FuzzyPidStep(step.u, e, de, gains, step.state)


def validate_fuzzy_pid_parameters(params: Mapping[str, object]) -> list[str]:
    """Every problem with the ``FuzzyPID`` controller's parameters (empty: all good).

    See :func:`.pid.validate_parameters`; the rules are :data:`FUZZY_PARAMETER_RULES`.
    """
    return validate_parameters(params, FUZZY_PARAMETER_RULES)
