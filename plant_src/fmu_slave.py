"""The pythonfmu slave of ``FlexibleJointPlant``: a thin shell over :mod:`.core`.

This module only runs inside the built FMU, where ``flexjoint build`` places this package
beside the shared FMI shell under one bundle package (hence the ``..`` import).
"""

from __future__ import annotations

from ..fmi_shell import TableSlave
from .core import PlantIntegrator, build_model
from .parameters import validate
from .variables import DESCRIPTION, START_VALUES, VARIABLES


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
