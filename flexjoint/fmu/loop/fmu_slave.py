"""The pythonfmu slave ``FlexibleJointLoop``: the closed loop of the cores behind one FMI interface.

This module only runs inside the built FMU, where ``flexjoint build`` places this package
beside ``plant_src/``, ``controller_src/``, ``closed_loop.py`` and the shared FMI shell
under one bundle package (hence the ``..`` imports).  Each communication step of length
``n * control_period`` runs ``n`` steps of :class:`~flexjoint.fmu.loop.closed_loop.ClosedLoop` with
the inputs held; any other step is refused with a logged reason.
"""

from __future__ import annotations

from ..controller.fuzzy_pid import validate_fuzzy_pid_parameters
from ..controller.pid import PidState
from ..controller.variables import FUZZY_DEFAULTS, FUZZY_VARIABLES
from ..plant.core import STATE_NAMES
from ..plant.parameters import validate as validate_plant
from ..plant.variables import START_VALUES, VARIABLES
from ..shell import TableSlave
from .closed_loop import ClosedLoop
from .variables import DESCRIPTION, check_loop, loop_defaults, loop_variables

_PLANT = tuple(r.name for r in VARIABLES if r.causality == "parameter")
_CONTROLLER = tuple(r.name for r in FUZZY_VARIABLES if r.causality == "parameter")
_GAINS = ("dKp", "dKi", "dKd", "Kp", "Ki", "Kd")
_WHOLE = 1e-9  # relative tolerance on "a whole multiple of control_period"
MAX_PERIODS = 1_000_000
"""The most control periods one doStep runs (83 min at 5 ms, some seconds of CPU): a longer
step (a host's ``doStep(t, 1e300)``) would hang the host, so it is refused."""


class FlexibleJointLoop(TableSlave):
    """FMI 2.0 co-simulation slave of the fuzzy PID and the plant stepped together."""

    VARIABLES = loop_variables(VARIABLES, FUZZY_VARIABLES)
    DEFAULTS = loop_defaults(START_VALUES, FUZZY_DEFAULTS)

    def __init__(self, **kwargs):
        """Create the slave; the loop is built at fmi2ExitInitializationMode."""
        super().__init__(**kwargs)
        self.description = DESCRIPTION
        self.Kp, self.Ki, self.Kd = self.Kp0, self.Ki0, self.Kd0
        self._loop: ClosedLoop | None = None

    def _plant_params(self) -> dict[str, float]:
        return {name: getattr(self, name) for name in _PLANT}

    def _controller_params(self) -> dict[str, float]:
        return {name: getattr(self, name) for name in _CONTROLLER}

    def _check_parameters(self) -> list[str]:
        return check_loop(self.parameter_values(), _PLANT, validate_plant,
                          validate_fuzzy_pid_parameters)

    def _start(self) -> None:
        self._loop = ClosedLoop("FuzzyPID", self._controller_params(), self._plant_params())
        self._store_plant()

    def _retune(self, name: str, value: float) -> None:
        super()._retune(name, value)
        if self._loop is not None:
            self._loop.retune(self._controller_params())

    def _step_problem(self, current_time: float, step_size: float) -> str:
        reason = super()._step_problem(current_time, step_size)
        if reason:
            return reason
        if step_size > MAX_PERIODS * self.control_period:
            return (f"communication step {step_size!r} s is more than {MAX_PERIODS} control "
                    f"periods of {self.control_period!r} s; split it into shorter steps")
        if self._periods(step_size):
            return ""
        return (f"communication step {step_size!r} s is not a whole multiple of "
                f"control_period = {self.control_period!r} s")

    def _periods(self, step_size: float) -> int:
        """How many control periods make up ``step_size`` (0 when not a whole number)."""
        n = round(step_size / self.control_period)
        whole = abs(n * self.control_period - step_size) <= _WHOLE * step_size
        return n if n >= 1 and whole else 0

    def _advance(self, current_time: float, step_size: float) -> str | None:
        loop = self._loop
        plant, controller = loop.plant.state_list(), loop.state
        for _ in range(self._periods(step_size)):
            out = loop.step(self.omega_ref, self.tau_d2, self.control_period)
            if out is None:  # the whole communication step is discarded
                loop.plant.load_state(plant)
                loop.state = controller
                return loop.plant.discarded
        self.e_a = out.e_a
        for name, value in zip(_GAINS, out.gains):
            setattr(self, name, value)
        self._store_plant()
        return None

    def _store_plant(self) -> None:
        for name, value in zip(STATE_NAMES, self._loop.plant.z[:5].tolist()):
            setattr(self, name, value)

    def _internal_state(self) -> list[float]:
        return self._loop.plant.state_list() + list(self._loop.state.to_tuple())

    def _load_internal_state(self, values: list[float]) -> None:
        self._loop.plant.load_state(values[:5])
        self._loop.state = PidState.from_sequence(values[5:])
        self._store_plant()
