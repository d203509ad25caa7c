"""The discrete PID core shared by the ``PID`` and ``FuzzyPID`` controllers (DESIGN.md).

A sample-and-hold controller: at the start of each communication step of length ``h`` it reads
``omega_ref``, ``omega2``, ``omega1`` and computes the voltage ``u`` held over the step.

- Error ``e = omega_ref - omega2``; its rate ``de = (e_k - e_(k-1)) / h``, with ``de = 0`` on
  the first step.
- Optional first-order filter ``tau_de * d(de_f)/dt + de_f = de`` (``tau_de = 0``: none). The
  raw rate is the mean slope of ``e`` over the last interval, so it is held constant over that
  interval and the filter is propagated exactly across it:
  ``de_f_k = de_f_(k-1) + alpha * (de_k - de_f_(k-1))`` with ``alpha = 1 - exp(-h / tau_de)``.
  The filter starts from 0 (the first step's rate).
- Output ``u = clip(Kp*e + I + Kd*de_f - k_sync*(omega1 - omega2), -u_max, u_max)``.
- Integral: ``I`` accumulates ``Ki*e*h`` (it integrates ``Ki*e``, so a change of ``Ki`` does not
  kick the output). Backward Euler: the increment with the current ``e`` is added before the
  output is formed. Anti-windup: integration stops while the output is saturated in the
  direction of the error (``u_unsat > u_max`` and ``e > 0``, or ``u_unsat < -u_max`` and
  ``e < 0``): the increment is cut so that the output just reaches the limit, and the
  integral never moves further in the error's direction once the rest of the output alone
  saturates.  So the integral cannot wind up (under a held error ``e > 0`` with
  ``Kd = k_sync = 0`` it stays at most ``u_max - Kp*e``), and the command reaches ``u_max``.

Everything here is a pure function of its arguments: the state lives in :class:`PidState`.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import NamedTuple

__all__ = [
    "PARAMETER_RULES",
    "U_MAX",
    "PidState",
    "PidStep",
    "error_rate",
    "pid_output",
    "pid_step",
    "speed_error",
    "validate_parameters",
]

U_MAX = 24.0
"""Default voltage limit (V), DESIGN.md."""

PARAMETER_RULES: dict[str, str] = {
    "Kp0": "finite",
    "Ki0": "finite",
    "Kd0": "finite",
    "u_max": "positive",
    "k_sync": "nonnegative",
    "tau_de": "nonnegative",
}
"""What each parameter of the ``PID`` controller must be: finite, nonnegative or positive."""

_REQUIREMENT = {
    "finite": "must be finite",
    "nonnegative": "must be finite and >= 0",
    "positive": "must be finite and > 0",
}


class PidState(NamedTuple):
    """What the PID carries from one step to the next (immutable; a NamedTuple for speed).

    Attributes
    ----------
    integral : float
        ``I``, the accumulated ``sum(Ki*e*h)`` (V).
    e_prev : float
        The error of the last step (rad/s).
    de_filt : float
        The (filtered) error rate of the last step (rad/s^2).
    started : bool
        False before the first step (then the rate is 0).
    """

    integral: float = 0.0
    e_prev: float = 0.0
    de_filt: float = 0.0
    started: bool = False

    def to_tuple(self) -> tuple[float, float, float, float]:
        """The state as four floats (``started`` as 0.0/1.0), for FMU states and JSON."""
        return (self.integral, self.e_prev, self.de_filt, 1.0 if self.started else 0.0)

    @classmethod
    def from_sequence(cls, values: Sequence[float]) -> PidState:
        """Rebuild a state from :meth:`to_tuple`'s four floats (a tuple or a JSON list).

        Raises
        ------
        ValueError
            If there are not four finite numbers or the flag is not 0 or 1.
        """
        try:
            floats = [float(v) for v in values]
        except (TypeError, ValueError):
            floats = []
        if len(floats) != 4 or not all(math.isfinite(v) for v in floats):
            raise ValueError(f"a PID state is four finite numbers, got {values!r}")
        if floats[3] not in (0.0, 1.0):
            raise ValueError(f"the PID state's started flag must be 0 or 1, got {floats[3]}")
        return cls(floats[0], floats[1], floats[2], floats[3] == 1.0)


class PidStep(NamedTuple):
    """Result of one PID step."""

    u: float
    """The command held over the step, on [-u_max, u_max] (V)."""
    e: float
    """The error ``omega_ref - omega2`` (rad/s)."""
    de: float
    """The rate the PID used: filtered, 0 on the first step (rad/s^2)."""
    state: PidState
    """The state for the next step."""


def speed_error(omega_ref: float, omega2: float) -> float:
    """The error ``e = omega_ref - omega2`` (rad/s) that the PID acts on."""
    return omega_ref - omega2


def error_rate(state: PidState, e: float, *, h: float, tau_de: float = 0.0) -> float:
    """The error rate the PID uses this step: the backward difference, filtered.

    Parameters
    ----------
    state : PidState
        The state from the last step.
    e : float
        This step's error (rad/s).
    h : float
        Communication step (s), > 0.
    tau_de : float
        Filter time constant (s); 0 = the plain backward difference.

    Returns
    -------
    float
        0 on the first step; else ``(e - e_prev)/h``, filtered exactly for a held input
        (``alpha = 1 - exp(-h/tau_de)``) when ``tau_de > 0``.
    """
    if not state.started:
        return 0.0
    raw = (e - state.e_prev) / h
    if tau_de <= 0.0:
        return raw
    alpha = -math.expm1(-h / tau_de)
    return state.de_filt + alpha * (raw - state.de_filt)


def pid_output(
    state: PidState,
    e: float,
    de: float,
    *,
    h: float,
    Kp: float,
    Ki: float,
    Kd: float,
    omega1: float,
    omega2: float,
    k_sync: float = 0.0,
    u_max: float = U_MAX,
) -> PidStep:
    """The saturated command and the next state, from the error and the rate to use.

    Parameters
    ----------
    state : PidState
        The state from the last step.
    e, de : float
        This step's error and the rate from :func:`error_rate`.
    h : float
        Communication step (s).
    Kp, Ki, Kd : float
        The gains in force this step.
    omega1, omega2 : float
        Measured speeds of joints I and II (rad/s), for the ``k_sync`` term.
    k_sync : float
        Gain on the speed difference (V.s/rad).
    u_max : float
        Voltage limit (V), > 0.

    Returns
    -------
    PidStep
        ``u`` with anti-windup (see the module docstring), ``e``, ``de`` and the new state.
    """
    rest = Kp * e + Kd * de - k_sync * (omega1 - omega2)
    integral = state.integral + Ki * e * h
    if rest + integral > u_max and e > 0.0:  # anti-windup: integrate only up to the limit
        integral = max(state.integral, min(integral, u_max - rest))
    elif rest + integral < -u_max and e < 0.0:
        integral = min(state.integral, max(integral, -u_max - rest))
    u = max(min(rest + integral, u_max), -u_max)
    return PidStep(u, e, de, PidState(integral, e, de, True))


def pid_step(
    state: PidState,
    *,
    omega_ref: float,
    omega2: float,
    omega1: float,
    h: float,
    Kp: float,
    Ki: float,
    Kd: float,
    k_sync: float = 0.0,
    u_max: float = U_MAX,
    tau_de: float = 0.0,
) -> PidStep:
    """One step of the fixed-gain PID: error, rate, then :func:`pid_output`.

    Parameters
    ----------
    state : PidState
        The state from the last step (``PidState()`` before the first).
    omega_ref, omega2, omega1 : float
        Setpoint and measured speeds of joints II and I (rad/s).
    h : float
        Communication step (s), > 0.
    Kp, Ki, Kd : float
        Gains.
    k_sync, u_max, tau_de : float
        See :func:`pid_output` and :func:`error_rate`.

    Returns
    -------
    PidStep
        The command, the error, the rate used and the next state.
    """
    e = speed_error(omega_ref, omega2)
    de = error_rate(state, e, h=h, tau_de=tau_de)
    return pid_output(
        state,
        e,
        de,
        h=h,
        Kp=Kp,
        Ki=Ki,
        Kd=Kd,
        omega1=omega1,
        omega2=omega2,
        k_sync=k_sync,
        u_max=u_max,
    )


def validate_parameters(
    params: Mapping[str, object], rules: Mapping[str, str] = PARAMETER_RULES
) -> list[str]:
    """Every problem with a set of controller parameters, each naming the parameter.

    Parameters
    ----------
    params : Mapping
        Parameter name to value; names not in ``rules`` are reported as unknown, names of
        ``rules`` that are absent are not checked.
    rules : Mapping
        Name to requirement, ``"finite"``, ``"nonnegative"`` or ``"positive"``
        (default: the ``PID`` controller's, :data:`PARAMETER_RULES`).

    Returns
    -------
    list of str
        Empty if every value is acceptable.
    """
    problems = []
    for name, value in params.items():
        if name not in rules:
            problems.append(f"{name}: unknown parameter")
        elif isinstance(value, bool) or not isinstance(value, numbers.Real):
            problems.append(f"{name} = {value!r}: not a number")
        elif not _meets(float(value), rules[name]):
            problems.append(f"{name} = {value!r}: {_REQUIREMENT[rules[name]]}")
    return problems


def _meets(value: float, requirement: str) -> bool:
    """Whether ``value`` meets ``requirement`` (``finite``, ``nonnegative``, ``positive``)."""
    if not math.isfinite(value):
        return False
    if requirement == "positive":
        return value > 0.0
    return requirement == "finite" or value >= 0.0
