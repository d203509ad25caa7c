"""The pythonfmu slave ``EncoderSpeed``: a thin shell over the encoder core's ``Encoder``.

This module only runs inside the built FMU, where ``flexjoint build`` places this package
beside the shared FMI shell under one bundle package (hence the ``..`` import).  At each
``fmi2DoStep(t, h)`` the encoder samples its input ``theta`` (the angle at ``t``) and holds
the new estimate over ``[t, t + h)``, as the controllers hold their command: stepped before
the controller in gauss-seidel order, it gives the controller the estimate from the counts
up to ``t``.  The speed of a sample is its count difference over the step that ended at it.
A sample that cannot be taken (a count beyond 2**53, an estimate that is not finite) refuses
the step before anything changes.
"""

from __future__ import annotations

from ..shell import TableSlave
from .core import Encoder, validate
from .variables import DEFAULTS, DESCRIPTION, VARIABLES


class EncoderSpeed(TableSlave):
    """FMI 2.0 co-simulation slave of an incremental encoder read as a speed sensor."""

    VARIABLES = VARIABLES
    DEFAULTS = DEFAULTS

    def __init__(self, **kwargs):
        """Create the slave; the encoder is built at fmi2ExitInitializationMode."""
        super().__init__(**kwargs)
        self.description = DESCRIPTION
        self._encoder: Encoder | None = None
        self._last_step = 0.0  # the step that ends at the next sample
        self._pending = (0.0, 0.0, 0.0)  # count, speed, estimate of the sample being taken

    def _check_parameters(self) -> list[str]:
        return validate(self.parameter_values())

    def _start(self) -> None:
        self._encoder = Encoder(self.counts_per_rev, self.gear_ratio, self.smoothing,
                                self.offset)
        self._last_step = 0.0
        self.omega = 0.0

    def _step_problem(self, current_time: float, step_size: float) -> str:
        reason = super()._step_problem(current_time, step_size)
        if reason:
            return reason
        reason, count, speed, estimate = self._encoder.next_sample(self.theta, self._last_step)
        self._pending = (count, speed, estimate)
        return reason

    def _advance(self, current_time: float, step_size: float) -> str | None:
        count, speed, estimate = self._pending
        self._encoder.take(count, speed)
        self.omega = estimate
        self._last_step = step_size
        return None

    def _internal_state(self) -> list[float]:
        return [self._last_step, *self._encoder.state()]

    def _load_internal_state(self, values: list[float]) -> None:
        self._last_step = float(values[0]) if values else 0.0
        self._encoder.load_state(values[1:])
