"""The pythonfmu slave of ``FlexibleJointPlant``: a thin shell over :mod:`.core`.

This module only runs inside the built FMU, where ``flexjoint build`` places this package
beside the shared FMI shell under one bundle package (hence the ``..`` import).
"""

from __future__ import annotations

from ..shell import TableSlave
from .core import PlantIntegrator, build_model
from .parameters import validate
from .variables import DESCRIPTION, START_VALUES, VARIABLES

MAX_STEP_SIZE = 1e5
"""The longest ``doStep`` (s, about 28 h) the plant takes in one exact step.  The exact
step's matrix exponential loses accuracy as the step grows (one 22 V step from rest against
the steady state: omega within 1.2e-7 relative at 1e5 s, 6e-6 at 1e6 s, 0.5 % at 1e9 s,
meaningless at 1e12 s, zeros or NaN from 1e15 s), so a longer step is refused."""


class FlexibleJointPlant(TableSlave):
    """FMI 2.0 co-simulation slave of the flexible-joint plant (eqs. 1-10)."""

    VARIABLES = VARIABLES
    DEFAULTS = START_VALUES

    def __init__(self, **kwargs):
        """Create the slave; the model is built at fmi2ExitInitializationMode."""
        super().__init__(**kwargs)
        self.description = DESCRIPTION
        self._plant: PlantIntegrator | None = None

    def _check_parameters(self) -> list[str]:
        return validate(self.parameter_values())

    def _start(self) -> None:
        self._plant = PlantIntegrator(build_model(self.parameter_values()))
        self._store_outputs()

    def _step_problem(self, current_time: float, step_size: float) -> str:
        reason = super()._step_problem(current_time, step_size)
        if reason or step_size <= MAX_STEP_SIZE:
            return reason
        return (f"communication step {step_size!r} s is longer than {MAX_STEP_SIZE:g} s, beyond "
                "which the exact step loses accuracy; split it into shorter steps")

    def _advance(self, current_time: float, step_size: float) -> None:
        self._plant.step(self.e_a, self.tau_d2, step_size)
        self._store_outputs()

    def _store_outputs(self) -> None:
        self.theta1, self.omega1, self.theta2, self.omega2, self.i_d = self._plant.state_list()

    def _internal_state(self) -> list[float]:
        return self._plant.state_list()

    def _load_internal_state(self, values: list[float]) -> None:
        self._plant.load_state(values)
        self._store_outputs()
