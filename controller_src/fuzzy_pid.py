"""The fuzzy PID of section 4: Table 1's engine schedules the gains of the PID core.

Gain schedule (eqs. 15-17, docs/controllers.md): the fuzzy inputs are the speed deviation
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
    Gains,
    LawStep,
    PidState,
    error_rate,
    pid_law,
    speed_error,
    validate_parameters,
)

__all__ = [
    "FUZZY_PARAMETER_RULES",
    "FuzzyGains",
    "FuzzyPidLaw",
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


_LAW_PARAMETERS = ("Kp0", "Ki0", "Kd0", "q_e", "q_de", "s_Kp", "s_Ki", "s_Kd", "k_sync", "u_max",
                   "tau_de")
"""The parameters of :class:`FuzzyPidLaw`, named as in the FMU."""


class FuzzyPidLaw:
    """The fuzzy PID with its parameters bound: the gain schedule, then the PID law.

    The controller FMU and the closed loop build one when the parameters are set or change,
    so a step passes only the inputs and gets plain tuples back (no keyword call, no named
    tuple but the state).  :func:`fuzzy_gains` and :func:`fuzzy_pid_step` are the same
    schedule and law for one call.

    Parameters
    ----------
    Kp0, Ki0, Kd0, q_e, q_de, s_Kp, s_Ki, s_Kd : float
        See :func:`fuzzy_gains`.
    k_sync, u_max, tau_de : float
        See :func:`.pid.pid_output` and :func:`.pid.error_rate`.
    """

    __slots__ = ("k_sync", "kd0", "ki0", "kp0", "q_de", "q_e", "s_kd", "s_ki", "s_kp", "tau_de",
                 "u_max")

    def __init__(self, *, Kp0: float, Ki0: float, Kd0: float, q_e: float, q_de: float,
                 s_Kp: float, s_Ki: float, s_Kd: float, k_sync: float = 0.0,
                 u_max: float = U_MAX, tau_de: float = 0.0) -> None:
        self.kp0, self.ki0, self.kd0 = Kp0, Ki0, Kd0
        self.q_e, self.q_de = q_e, q_de
        self.s_kp, self.s_ki, self.s_kd = s_Kp, s_Ki, s_Kd
        self.k_sync, self.u_max, self.tau_de = k_sync, u_max, tau_de

    @classmethod
    def from_parameters(cls, params: Mapping[str, float]) -> FuzzyPidLaw:
        """The law from parameters named as in the FMU (``Kp0`` ... ``s_Kd``, ``k_sync``,
        ``u_max``, ``tau_de``; other names are not read)."""
        return cls(**{name: params[name] for name in _LAW_PARAMETERS})

    def gains(self, d: float, dd: float) -> Gains:
        """The gain schedule of eqs. (15)-(17) for deviation ``d`` and rate ``dd``.

        Returns ``(dKp, dKi, dKd, Kp, Ki, Kd)`` with ``dK = s_K * y_K`` and
        ``K = max(0, K0 + dK)``.
        """
        y_p, y_i, y_d = infer(self.q_e * d, self.q_de * dd)  # infer clips to [-3, 3]
        d_kp, d_ki, d_kd = self.s_kp * y_p, self.s_ki * y_i, self.s_kd * y_d
        kp, ki, kd = self.kp0 + d_kp, self.ki0 + d_ki, self.kd0 + d_kd
        # max(0.0, k) written out: a min()/max() call costs several times the comparison
        kp = kp if kp > 0.0 else 0.0  # noqa: FURB136
        ki = ki if ki > 0.0 else 0.0  # noqa: FURB136
        kd = kd if kd > 0.0 else 0.0  # noqa: FURB136
        return d_kp, d_ki, d_kd, kp, ki, kd

    def step(self, state: PidState, omega_ref: float, omega2: float, omega1: float, h: float
             ) -> LawStep:
        """One step from ``state``: error and rate, gain schedule on ``(-e, -de)``, PID law."""
        e = speed_error(omega_ref, omega2)
        de = error_rate(state, e, h=h, tau_de=self.tau_de)
        gains = self.gains(-e, -de)
        u, next_state = pid_law(state, e, de, h, gains[3], gains[4], gains[5],
                                self.k_sync * (omega1 - omega2), self.u_max)
        return u, e, de, gains, next_state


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
    law = FuzzyPidLaw(Kp0=Kp0, Ki0=Ki0, Kd0=Kd0, q_e=q_e, q_de=q_de, s_Kp=s_Kp, s_Ki=s_Ki,
                      s_Kd=s_Kd)
    return FuzzyGains(*law.gains(d, dd))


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

    See Also
    --------
    FuzzyPidLaw : the same law with the parameters bound, for many steps.
    """
    law = FuzzyPidLaw(Kp0=Kp0, Ki0=Ki0, Kd0=Kd0, q_e=q_e, q_de=q_de, s_Kp=s_Kp, s_Ki=s_Ki,
                      s_Kd=s_Kd, k_sync=k_sync, u_max=u_max, tau_de=tau_de)
    u, e, de, gains, next_state = law.step(state, omega_ref, omega2, omega1, h)
    return FuzzyPidStep(u, e, de, FuzzyGains(*gains), next_state)


def validate_fuzzy_pid_parameters(params: Mapping[str, object]) -> list[str]:
    """Every problem with the ``FuzzyPID`` controller's parameters (empty: all good).

    See :func:`.pid.validate_parameters`; the rules are :data:`FUZZY_PARAMETER_RULES`.
    """
    return validate_parameters(params, FUZZY_PARAMETER_RULES)
