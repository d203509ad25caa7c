"""The fuzzy PID of section 4: Table 1's engine schedules the gains of the PID core.

Gain schedule (eqs. 15-17, docs/controllers.md): the fuzzy inputs are the speed deviation
``d = omega2 - omega_ref = -e`` and its rate ``dd = -de`` (the rate the PID uses, filtered),
quantised as ``x = clip(q_e*d, -3, 3)``, ``y = clip(q_de*dd, -3, 3)``; the engine's centre
averages ``(y_Kp, y_Ki, y_Kd)`` on [-3, 3] (eq. 22) are scaled to ``dK = s_K*y_K``; the gains
are ``K = max(0, K0 + dK)``. The PID then runs with these gains (see :mod:`.pid`).
"""

from __future__ import annotations

from collections.abc import Mapping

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
    "FuzzyPidLaw",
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


_LAW_PARAMETERS = ("Kp0", "Ki0", "Kd0", "q_e", "q_de", "s_Kp", "s_Ki", "s_Kd", "k_sync", "u_max",
                   "tau_de")
"""The parameters of :class:`FuzzyPidLaw`, named as in the FMU."""


class FuzzyPidLaw:
    """The fuzzy PID with its parameters bound: the gain schedule, then the PID law.

    The controller FMU and the closed loop build one when the parameters are set or change,
    so a step passes only the inputs and gets plain tuples back (no keyword call, no named
    tuple but the state).

    Parameters
    ----------
    Kp0, Ki0, Kd0 : float
        The initial gains K'p, K'i, K'd.
    q_e, q_de : float
        Quantisation factors: the engine gets ``clip(q_e*d, -3, 3)``, ``clip(q_de*dd, -3, 3)``.
    s_Kp, s_Ki, s_Kd : float
        Scale factors from the universe [-3, 3] to the increments: ``dK = s_K * y_K``.
    k_sync, u_max, tau_de : float
        As in :class:`.pid.PidLaw`.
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
        """The gain schedule: Table 1's increments added to the initial gains (eqs. 15-17).

        Parameters
        ----------
        d, dd : float
            Speed deviation ``-e`` (rad/s) and its rate ``-de`` (rad/s^2).

        Returns
        -------
        Gains
            ``(dKp, dKi, dKd, Kp, Ki, Kd)`` with ``dK = s_K * y_K`` and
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
        """One step of the fuzzy PID: error and rate, :meth:`gains` on ``(-e, -de)``, then
        :func:`.pid.pid_law` with the scheduled gains.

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
            ``(u, e, de, gains, next state)``: the command, the error, the rate used (``-dd``
            of the fuzzy inputs), the increments and gains of this step and the state for the
            next step.
        """
        e = speed_error(omega_ref, omega2)
        de = error_rate(state, e, h=h, tau_de=self.tau_de)
        gains = self.gains(-e, -de)
        u, next_state = pid_law(state, e, de, h, gains[3], gains[4], gains[5],
                                self.k_sync * (omega1 - omega2), self.u_max)
        return u, e, de, gains, next_state


def validate_fuzzy_pid_parameters(params: Mapping[str, object]) -> list[str]:
    """Every problem with the ``FuzzyPID`` controller's parameters (empty: all good).

    See :func:`.pid.validate_parameters`; the rules are :data:`FUZZY_PARAMETER_RULES`.
    """
    return validate_parameters(params, FUZZY_PARAMETER_RULES)
