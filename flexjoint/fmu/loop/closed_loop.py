"""The closed loop of a controller core and the plant core, stepped together in one process.

This is exactly the master's ``gauss-seidel`` run of the controller FMU and the plant FMU
(the command computed from the outputs at ``t`` acts on ``[t, t + h)``), without FMI in
between: the same core functions, the same arithmetic.  The tuner uses it to run thousands
of candidate controllers quickly (``flexjoint.studies.tuning.simulate_loop``), and the loop FMU
``FlexibleJointLoop`` bundles it; a test holds it against the master's run of the FMUs.

It imports the cores relatively (``..plant``, ``..controller``), so the same file runs in
the package ``flexjoint.fmu.loop`` and inside the loop FMU's bundle.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from ..controller.fuzzy_pid import FuzzyPidLaw
from ..controller.pid import PidLaw, PidState
from ..plant.core import PlantIntegrator, build_model

__all__ = ["CONTROLLERS", "ClosedLoop", "LoopStep"]

CONTROLLERS = ("FuzzyPID", "PID")


@dataclass(frozen=True)
class LoopStep:
    """What one loop step produced: the command and gains in force over the step."""

    e_a: float
    gains: tuple[float, float, float, float, float, float]  # dKp, dKi, dKd, Kp, Ki, Kd


@dataclass
class ClosedLoop:
    """Controller core + plant core, stepped in gauss-seidel order at a fixed step ``h``.

    Parameters
    ----------
    controller : {"FuzzyPID", "PID"}
        Which controller core.
    controller_params : mapping
        Its parameters, named as in the FMU (``Kp0``, ``k_sync``, ``q_e``, ...).
    plant_params : mapping, optional
        Plant parameters overriding the defaults.
    """

    controller: str
    controller_params: Mapping[str, float]
    plant_params: Mapping[str, float] = field(default_factory=dict)
    plant: PlantIntegrator = field(init=False)
    state: PidState = field(init=False)
    _law: PidLaw | FuzzyPidLaw = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise ValueError(f"unknown controller {self.controller!r} (known: {CONTROLLERS})")
        self.plant = PlantIntegrator(build_model(self.plant_params))
        self.state = PidState()
        self._law = _bind_law(self.controller, self.controller_params)

    def retune(self, controller_params: Mapping[str, float]) -> None:
        """Use new controller parameters from the next step on; the states stay.

        Parameters
        ----------
        controller_params : mapping
            The controller's parameters, named as in the FMU.
        """
        self.controller_params = controller_params
        self._law = _bind_law(self.controller, controller_params)

    def reset(self) -> None:
        """Back to rest: plant at rest, controller state cleared."""
        self.plant.reset()
        self.state = PidState()

    def step(self, omega_ref: float, tau_d2: float, h: float,
             measured_omega2: float | None = None, measured_omega1: float | None = None
             ) -> LoopStep | None:
        """One communication step: the controller samples, then the plant moves by ``h``.

        ``measured_omega2`` and ``measured_omega1`` replace the plant's speeds seen by the
        controller (noise, an encoder's estimate).  Returns None, with both states left as
        they were, when the plant discards the step (its result is not finite:
        ``self.plant.discarded`` says why).
        """
        _, omega1, _, omega2, _ = self.plant.state_list()
        seen = omega2 if measured_omega2 is None else measured_omega2
        seen1 = omega1 if measured_omega1 is None else measured_omega1
        e_a, _, _, gains, state = self._law.step(self.state, omega_ref, seen, seen1, h)
        if not self.plant.step(e_a, tau_d2, h):
            return None
        self.state = state
        return LoopStep(e_a, gains)


def _bind_law(controller: str, params: Mapping[str, float]) -> PidLaw | FuzzyPidLaw:
    """The controller's law with its parameters bound (named as in the FMU)."""
    law = FuzzyPidLaw if controller == "FuzzyPID" else PidLaw
    return law.from_parameters(params)
