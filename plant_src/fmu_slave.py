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
"""The longest ``doStep`` (s, about 28 h) the plant takes.  Over one step of 1e5 s, 22 V from
rest, the defaults are exact to 7e-14 (against the 60-digit solution), over 1e9 s only to
1e-5; and the bound on the plant's fastest rate (``parameters.MAX_RATE``) counts on it.  With
friction a step is also at most ``PlantIntegrator.max_step`` (a million pieces of one period
of the fastest swing)."""


class FlexibleJointPlant(TableSlave):
    """FMI 2.0 co-simulation slave of the flexible-joint plant (eqs. 1-10)."""

    VARIABLES = VARIABLES
    DEFAULTS = START_VALUES

    def __init__(self, **kwargs):
        """Create the slave; the model is built at fmi2ExitInitializationMode."""
        super().__init__(**kwargs)
        self.description = DESCRIPTION
        self._plant: PlantIntegrator | None = None
        self._max_step = MAX_STEP_SIZE

    def _check_parameters(self) -> list[str]:
        return validate(self.parameter_values())

    def _start(self) -> None:
        self._plant = PlantIntegrator(build_model(self.parameter_values()))
        self._max_step = min(MAX_STEP_SIZE, self._plant.max_step)
        self._store_outputs()

    def _step_problem(self, current_time: float, step_size: float) -> str:
        reason = super()._step_problem(current_time, step_size)
        if reason or step_size <= self._max_step:
            return reason
        return (f"communication step {step_size!r} s is longer than {self._max_step:.6g} s, "
                "the longest the plant takes with these parameters (range of validity); "
                "split it into shorter steps")

    def _advance(self, current_time: float, step_size: float) -> str | None:
        if not self._plant.step(self.e_a, self.tau_d2, step_size):
            return self._plant.discarded
        self._store_outputs()
        return None

    def _store_outputs(self) -> None:
        self.theta1, self.omega1, self.theta2, self.omega2, self.i_d = self._plant.state_list()

    def _internal_state(self) -> list[float]:
        return self._plant.state_list()

    def _load_internal_state(self, values: list[float]) -> None:
        self._plant.load_state(values)
        self._store_outputs()
