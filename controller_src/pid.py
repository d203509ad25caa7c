"""The discrete PID core shared by the ``PID`` and ``FuzzyPID`` controllers (docs/controllers.md).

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

Everything here is a pure function of its arguments: the state lives in :class:`PidState`
(:class:`PidLaw` only binds the parameters).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import NamedTuple

__all__ = [
    "PARAMETER_RULES",
    "U_MAX",
    "Gains",
    "LawStep",
    "PidLaw",
    "PidState",
    "error_rate",
    "pid_law",
    "rate_filter_gain",
    "speed_error",
    "validate_parameters",
]

U_MAX = 24.0
"""Default voltage limit (V), the motor's 24 V."""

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
    return state.de_filt + rate_filter_gain(h, tau_de) * (raw - state.de_filt)


def rate_filter_gain(h: float, tau_de: float) -> float:
    """``alpha = 1 - exp(-h/tau_de)``: the rate filter's exact discretisation over a step.

    Parameters
    ----------
    h : float
        Communication step (s), > 0.
    tau_de : float
        Filter time constant (s), > 0.

    Returns
    -------
    float
        The weight of the new raw rate in :func:`error_rate`'s filtered rate.
    """
    return -math.expm1(-h / tau_de)


def pid_law(state: PidState, e: float, de: float, h: float, Kp: float, Ki: float, Kd: float,
            sync: float, u_max: float) -> tuple[float, PidState]:
    """The PID law with anti-windup (the module docstring): the command and the next state.

    Parameters
    ----------
    state : PidState
        The state from the last step.
    e, de : float
        This step's error (rad/s) and the rate from :func:`error_rate` (rad/s^2).
    h : float
        Communication step (s).
    Kp, Ki, Kd : float
        The gains in force this step.
    sync : float
        The speed-difference term ``k_sync * (omega1 - omega2)``, subtracted from the output.
    u_max : float
        Voltage limit (V), > 0.

    Returns
    -------
    tuple
        The command on ``[-u_max, u_max]`` and the state to carry to the next step.

    Notes
    -----
    Positional, returning a plain tuple, and written with conditional expressions instead
    of ``min``/``max`` (their exact equivalents, NaN included): this runs at every step of
    the controller FMUs, where CPython 3.11's keyword calls, extra named tuples and
    ``min``/``max`` calls would cost more than the arithmetic.
    """
    rest = Kp * e + Kd * de - sync
    old = state.integral
    new = old + Ki * e * h
    if rest + new > u_max and e > 0.0:  # anti-windup: integrate only up to the limit
        bound = u_max - rest
        new = bound if bound < new else new  # min(new, bound)  # noqa: FURB136
        new = new if new > old else old  # max(old, ...)  # noqa: FURB136
    elif rest + new < -u_max and e < 0.0:
        bound = -u_max - rest
        new = bound if bound > new else new  # max(new, bound)  # noqa: FURB136
        new = new if new < old else old  # min(old, ...)  # noqa: FURB136
    u = rest + new
    u = u_max if u_max < u else u  # min(u, u_max)  # noqa: FURB136
    u = -u_max if -u_max > u else u  # max(..., -u_max)  # noqa: FURB136
    return u, PidState(new, e, de, True)


Gains = tuple[float, float, float, float, float, float]
"""``(dKp, dKi, dKd, Kp, Ki, Kd)``: the increments and the gains in force over a step."""

LawStep = tuple[float, float, float, Gains, PidState]
"""What a control law's ``step`` returns: ``(u, e, de, gains, next state)``."""


class PidLaw:
    """The fixed-gain PID with its parameters bound: one :meth:`step` per sample.

    The controller FMU and the closed loop build one when the parameters are set or change,
    so a step passes only the inputs and gets plain tuples back (no keyword call, no named
    tuple but the state).

    Parameters
    ----------
    Kp, Ki, Kd : float
        Gains.
    k_sync : float
        Gain on the speed difference ``omega1 - omega2`` (V.s/rad), subtracted from the output.
    u_max : float
        Voltage limit (V), > 0: the command lies on ``[-u_max, u_max]``, with the anti-windup
        of :func:`pid_law`.
    tau_de : float
        Time constant of the error-rate filter (s); 0 = none (see :func:`error_rate`).
    """

    __slots__ = ("_gains", "k_sync", "kd", "ki", "kp", "tau_de", "u_max")

    def __init__(self, *, Kp: float, Ki: float, Kd: float, k_sync: float = 0.0,
                 u_max: float = U_MAX, tau_de: float = 0.0) -> None:
        self.kp, self.ki, self.kd = Kp, Ki, Kd
        self.k_sync, self.u_max, self.tau_de = k_sync, u_max, tau_de
        self._gains: Gains = (0.0, 0.0, 0.0, Kp, Ki, Kd)

    @classmethod
    def from_parameters(cls, params: Mapping[str, float]) -> PidLaw:
        """The law from parameters named as in the FMUs (``Kp0``, ``Ki0``, ``Kd0``,
        ``k_sync``, ``u_max``, ``tau_de``; other names are not read)."""
        return cls(Kp=params["Kp0"], Ki=params["Ki0"], Kd=params["Kd0"],
                   k_sync=params["k_sync"], u_max=params["u_max"], tau_de=params["tau_de"])

    def step(self, state: PidState, omega_ref: float, omega2: float, omega1: float, h: float
             ) -> LawStep:
        """One step of the fixed-gain PID: error, rate, then :func:`pid_law`.

        Parameters
        ----------
        state : PidState
            The state from the last step (``PidState()`` before the first).
        omega_ref, omega2, omega1 : float
            Setpoint and measured speeds of joints II and I (rad/s).
        h : float
            Communication step (s), > 0.

        Returns
        -------
        LawStep
            ``(u, e, de, gains, next state)``: the command, the error, the rate used, the
            fixed gains ``(0, 0, 0, Kp, Ki, Kd)`` (no increments) and the state for the next
            step.
        """
        e = speed_error(omega_ref, omega2)
        de = error_rate(state, e, h=h, tau_de=self.tau_de)
        u, next_state = pid_law(state, e, de, h, self.kp, self.ki, self.kd,
                                self.k_sync * (omega1 - omega2), self.u_max)
        return u, e, de, self._gains, next_state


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
