"""The FMI side of every flexjoint FMU, written once: a pythonfmu slave driven by a variable table.

An FMU model subclasses :class:`TableSlave`, gives its table of variables (rows of
:class:`~flexjoint.fmu.variable_table.VariableRow`) and four small hooks: ``_check_parameters``,
``_start``, ``_advance`` and the pair ``_internal_state``/``_load_internal_state``.  This
class does the rest: registration, start values (baked in by ``flexjoint build``),
argument and state checks, the FMU state, and the logging.

Why so defensive: pythonfmu 0.7 turns any Python exception escaping a slave method into
``fmi2Fatal`` and releases its Python instance while still holding a pointer to it, after
which the host crashes at random (see the robustness notes of ``docs/fmus.md``).  So no
exception leaves this
class.  A refusal is logged with ``fmi2Error`` status and, where pythonfmu lets a return
value through (``fmi2DoStep``), returned as ``fmi2Discard``; calls whose return value
pythonfmu ignores (``fmi2ExitInitializationMode``, ``fmi2SetReal``) log the reason and
leave the instance refusing every later step.

This module is bundled into each FMU (as ``<bundle>/shell.py``) and runs with only the
standard library, numpy and pythonfmu.
"""

from __future__ import annotations

import json
import math
import operator
import traceback
from abc import abstractmethod
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, ClassVar

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status

from .variable_table import VariableRow

__all__ = ["START_VALUES_FILE", "TableSlave"]

START_VALUES_FILE = "start_values.json"
"""Parameter start values baked in by ``flexjoint build``, beside this module in the FMU."""

_CAUSALITY = {
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
    "parameter": Fmi2Causality.parameter,
}
_VARIABILITY = {
    "continuous": Fmi2Variability.continuous,
    "discrete": Fmi2Variability.discrete,
    "fixed": Fmi2Variability.fixed,
    "tunable": Fmi2Variability.tunable,
}


_READERS_KEPT = 64  # distinct getReal reference lists whose readers are kept (a master has a few)


def _describe(exc: Exception) -> str:
    return traceback.format_exception_only(type(exc), exc)[-1].strip()


def _values_getter(names: Sequence[str]) -> Callable[[object], tuple[Any, ...]]:
    """A function that reads the named attributes of an object as one tuple, in one C call."""
    if len(names) > 1:
        return operator.attrgetter(*names)
    if names:
        one = operator.attrgetter(names[0])
        return lambda obj: (one(obj),)
    return lambda obj: ()


def _baked_start_values(model_name: str) -> dict[str, float]:
    path = Path(__file__).with_name(START_VALUES_FILE)
    if not path.exists():
        return {}
    return dict(json.loads(path.read_text()).get(model_name, {}))


class TableSlave(Fmi2Slave):
    """Base of the flexjoint FMUs: variables from ``VARIABLES``, every call guarded.

    Subclasses set ``VARIABLES`` (a tuple of :class:`VariableRow`), ``DEFAULTS`` (start
    values by name) and implement the hooks.

    Every variable holds a Python float: the start values, ``fmi2SetReal`` and the FMU
    state go through ``float()``, and the models store float results.  So ``fmi2GetReal``
    reads the attributes as they are.

    The calls a master makes at every step (``fmi2SetReal`` of inputs, ``fmi2DoStep``,
    ``fmi2GetReal``) take a fast path that makes the same checks as the full one with less
    work: a table of what a plain ``fmi2SetReal`` may assign in the current state (rebuilt
    when the state changes), the common case of ``fmi2DoStep`` tested in one expression, and
    one attribute reader per reference list read.  Anything off that path (an unknown
    reference, an output, a parameter, a refused step) goes through the full checks, which
    log the reason.
    """

    VARIABLES: ClassVar[tuple[VariableRow, ...]] = ()
    DEFAULTS: ClassVar[dict[str, float]] = {}

    def __init__(self, **kwargs: Any) -> None:
        """Register the table's variables with their (baked) start values."""
        super().__init__(**kwargs)
        starts = dict(self.DEFAULTS)
        starts.update(_baked_start_values(type(self).__name__))
        self._by_ref: dict[int, VariableRow] = {}
        for row in self.VARIABLES:
            name, causality, variability, _unit, description = row
            setattr(self, name, float(starts.get(name, 0.0)))
            self.register_variable(Real(
                name, causality=_CAUSALITY[causality], variability=_VARIABILITY[variability],
                description=description,
            ))
            self._by_ref[len(self._by_ref)] = row
        self._inputs = [row.name for row in self.VARIABLES if row.causality == "input"]
        self._input_values = _values_getter(self._inputs)
        self._readers: dict[tuple[int, ...], Callable[[object], tuple[Any, ...]]] = {}
        self._assignable: dict[int, str] = {}
        self._enter_phase("instantiated")  # -> initialization -> stepping -> terminated
        self._refusal = ""
        self._time = 0.0

    # --- lifecycle ---------------------------------------------------------------------
    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        """Record the start time of the experiment."""
        self._guard(self._setup, start_time)

    def _setup(self, start_time: float) -> None:
        if self._out_of_order("setupExperiment", ("instantiated",)):
            return
        if not math.isfinite(start_time):
            self._log_error(f"setupExperiment: start time {start_time!r} is not finite; "
                            "the FMU starts at 0")
        self._time = float(start_time) if math.isfinite(start_time) else 0.0

    def enter_initialization_mode(self) -> None:
        """Enter initialization: parameters and inputs may still be set."""
        if not self._out_of_order("enterInitializationMode", ("instantiated",)):
            self._enter_phase("initialization")

    def exit_initialization_mode(self) -> None:
        """Check the parameters and start the model; log every problem as an error."""
        self._guard(self._exit_initialization)

    def _exit_initialization(self) -> None:
        if self._out_of_order("exitInitializationMode", ("initialization",)):
            return
        problems = self._check_parameters()
        self._enter_phase("stepping")
        if problems:
            self._refuse("impossible parameters: " + "; ".join(problems))
            return
        self._start()

    def terminate(self) -> None:
        """End the simulation; further steps are refused."""
        self._out_of_order("terminate", ("initialization", "stepping"))
        self._enter_phase("terminated")

    def _enter_phase(self, phase: str) -> None:
        """Go to ``phase`` and list what a plain ``fmi2SetReal`` may assign in it."""
        self._phase = phase
        self._assignable = {vr: row.name for vr, row in self._by_ref.items()
                            if self._set_action(row.causality, row.variability) == "assign"}

    def _out_of_order(self, call: str, allowed: tuple[str, ...]) -> bool:
        """Log an error and return True when ``call`` is not allowed in the current state."""
        if self._phase in allowed:
            return False
        self._log_error(f"{call} called in state '{self._phase}' (allowed in: "
                        f"{', '.join(allowed)}); the call is ignored")
        return True

    def do_step(self, current_time: float, step_size: float) -> bool:
        """Advance by ``step_size``; False (fmi2Discard) with a logged reason when refused.

        A step is refused before it runs (:meth:`_step_problem`), or discarded after, when
        the model finds its result unusable (not finite): the model then keeps the state it
        had, and the FMU stays at its time.
        """
        try:  # the hot path of every co-simulation step: no wrapper call in between
            reason = self._step_problem(current_time, step_size)
            if reason:
                self._log_error(f"doStep refused: {reason}")
                return False
            reason = self._advance(current_time, step_size)
            if reason:
                self._log_error(f"doStep discarded: {reason}; the state is unchanged")
                return False
            self._time = current_time + step_size
            return True
        except Exception as exc:  # noqa: BLE001 - no exception may reach pythonfmu
            self._refuse(f"internal error in doStep: {_describe(exc)}")
            return False

    def _step_problem(self, current_time: float, step_size: float) -> str:
        """Why ``doStep(current_time, step_size)`` is refused now ('' when it is not)."""
        t = self._time
        slack = 1e-9 * (t if t > 1.0 else (-t if t < -1.0 else 1.0))  # 1e-9 * max(1, |t|)
        if (not self._refusal and self._phase == "stepping" and 0.0 < step_size < math.inf
                and -slack <= current_time - t <= slack
                and all(map(math.isfinite, self._input_values(self)))):
            return ""  # the common case, in one test (False for NaN too)
        return self._step_refusal(current_time, step_size, slack)

    def _step_refusal(self, current_time: float, step_size: float, slack: float) -> str:
        """The first reason, in this order, why a step is refused ('' for none).

        ``slack`` is how far ``current_time`` may be from the FMU's time.
        """
        if self._refusal:
            return self._refusal
        if self._phase != "stepping":
            return f"doStep called in state '{self._phase}' (initialize the FMU first)"
        if not 0.0 < step_size < math.inf:  # False for NaN too
            return f"step size {step_size!r} must be finite and > 0"
        if not -math.inf < current_time < math.inf:
            return f"current time {current_time!r} is not finite"
        if not -slack <= current_time - self._time <= slack:
            return f"current time {current_time!r} does not match the FMU's time {self._time!r}"
        bad = [f"{n} = {getattr(self, n)!r}" for n in self._inputs
               if not math.isfinite(getattr(self, n))]
        return "non-finite input " + ", ".join(bad) if bad else ""

    # --- values ------------------------------------------------------------------------
    def set_real(self, vrs: list[int], values: list[float]) -> None:
        """Set variables; unknown references and late parameter changes are logged and ignored."""
        try:
            assignable = self._assignable
            for vr, value in zip(vrs, values):
                name = assignable.get(vr)
                if name is None:
                    self._set_checked(vr, value)
                else:
                    setattr(self, name, float(value))
        except Exception as exc:  # noqa: BLE001 - no exception may reach pythonfmu
            self._refuse(f"internal error in set_real: {_describe(exc)}")

    def _set_action(self, causality: str, variability: str) -> str:
        """What ``fmi2SetReal`` does to such a variable now: assign, retune, or refuse why."""
        if causality == "output":
            return "output"
        if variability == "fixed" and self._phase not in ("instantiated", "initialization"):
            return "fixed"
        if variability == "tunable" and self._phase == "stepping":
            return "retune"
        return "assign"

    def _set_checked(self, vr: int, value: float) -> None:
        """Set one variable that is not plainly assignable now: refuse it, or retune it."""
        entry = self._by_ref.get(vr)
        if entry is None:
            self._log_error(f"setReal: unknown value reference {vr}")
            return
        name, causality, variability, *_ = entry
        action = self._set_action(causality, variability)
        if action == "output":
            self._log_error(f"setReal: '{name}' is an output and cannot be set")
        elif action == "fixed":
            self._log_error(f"setReal: fixed parameter '{name}' cannot change after "
                            "initialization (set it before fmi2ExitInitializationMode)")
        elif action == "retune":
            self._retune(name, float(value))
        else:
            setattr(self, name, float(value))

    def _retune(self, name: str, value: float) -> None:
        """Change a tunable parameter while stepping; an impossible value is refused."""
        old = getattr(self, name)
        setattr(self, name, value)
        problems = self._check_parameters()
        if problems:
            setattr(self, name, old)
            self._log_error(f"setReal: {name} = {value!r} refused, it stays {old!r}: "
                            + "; ".join(problems))

    def get_real(self, vrs: list[int]) -> list[float]:
        """Get variables; an unknown reference is logged and read as NaN."""
        try:
            key = tuple(vrs)
            read = self._readers.get(key)
            if read is None:
                return self._get_checked(key)
            return list(read(self))
        except Exception as exc:  # noqa: BLE001 - no exception may reach pythonfmu
            self._refuse(f"internal error in get_real: {_describe(exc)}")
            return [math.nan] * len(vrs)

    def _get_checked(self, vrs: tuple[int, ...]) -> list[float]:
        """Read a reference list not read before: keep its reader when every one is known."""
        entries = [self._by_ref.get(vr) for vr in vrs]
        if None not in entries:
            if len(self._readers) >= _READERS_KEPT:
                self._readers.clear()
            read = self._readers[vrs] = _values_getter([entry.name for entry in entries])
            return list(read(self))
        values = []
        for vr, entry in zip(vrs, entries):
            if entry is None:
                self._log_error(f"getReal: unknown value reference {vr}")
                values.append(math.nan)
            else:
                values.append(float(getattr(self, entry.name)))
        return values

    # --- the types these FMUs do not have: every reference is unknown ---------------------
    def get_integer(self, vrs: list[int]) -> list[int]:
        """Log that these FMUs have no Integer variables; read 0 (pythonfmu returns fmi2OK)."""
        self._no_such_type("getInteger", vrs)
        return [0] * len(vrs)

    def get_boolean(self, vrs: list[int]) -> list[bool]:
        """Log that these FMUs have no Boolean variables; read False."""
        self._no_such_type("getBoolean", vrs)
        return [False] * len(vrs)

    def get_string(self, vrs: list[int]) -> list[str]:
        """Log that these FMUs have no String variables; read ''."""
        self._no_such_type("getString", vrs)
        return [""] * len(vrs)

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        """Log that these FMUs have no Integer variables; nothing changes."""
        self._no_such_type("setInteger", vrs)

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        """Log that these FMUs have no Boolean variables; nothing changes."""
        self._no_such_type("setBoolean", vrs)

    def set_string(self, vrs: list[int], values: list[str]) -> None:
        """Log that these FMUs have no String variables; nothing changes."""
        self._no_such_type("setString", vrs)

    def _no_such_type(self, call: str, vrs: list[int]) -> None:
        if len(vrs):
            self._guard(self._log_error, f"{call}: no variable of this type, value "
                        f"references {list(vrs)[:8]} ignored")

    # --- FMU state -----------------------------------------------------------------------
    def _get_fmu_state(self) -> dict[str, Any]:
        state = self._guard(self._capture_state)
        return state if state is not None else {}

    def _capture_state(self) -> dict[str, Any]:
        return {
            "values": [getattr(self, row.name) for row in self.VARIABLES],
            "internal": self._internal_state() if self._running() else [],
            "phase": self._phase, "refusal": self._refusal, "time": self._time,
        }

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        self._guard(self._restore_state, state)

    def _restore_state(self, state: dict[str, Any]) -> None:
        if not state or len(state.get("values", ())) != len(self.VARIABLES):
            self._log_error("setFMUstate: the state does not belong to this model")
            return
        self._assign_values(state["values"])
        self._enter_phase(state["phase"])
        self._refusal, self._time = state["refusal"], state["time"]
        if self._running():
            self._start()  # rebuilds the model from the restored parameters ...
            self._assign_values(state["values"])  # ... and its outputs are the saved ones
            self._load_internal_state(list(state["internal"]))

    def _assign_values(self, values: list[float]) -> None:
        for row, value in zip(self.VARIABLES, values):
            setattr(self, row.name, float(value))

    # --- helpers -------------------------------------------------------------------------
    def parameter_values(self) -> dict[str, float]:
        """Return the current values of all parameters, by name."""
        return {row.name: getattr(self, row.name) for row in self.VARIABLES
                if row.causality == "parameter"}

    def _running(self) -> bool:
        return self._phase == "stepping" and not self._refusal

    def _refuse(self, reason: str) -> None:
        self._refusal = reason
        self._log_error(reason)

    def _log_error(self, message: str) -> None:
        self.log(f"{type(self).__name__} '{self.instance_name}': {message}", Fmi2Status.error)

    def _guard(self, method: Any, *args: Any) -> Any:
        """Run ``method``; an unexpected exception refuses the instance instead of escaping."""
        try:
            return method(*args)
        except Exception as exc:  # noqa: BLE001 - no exception may reach pythonfmu
            self._refuse(f"internal error in {getattr(method, '__name__', method)}: "
                         f"{_describe(exc)}")
            return None

    # --- hooks for the model -------------------------------------------------------------
    def _check_parameters(self) -> list[str]:
        """Return every problem with the current parameter values (empty when fine)."""
        return []

    def _start(self) -> None:
        """Build the model from the parameters and put it at its initial state."""

    @abstractmethod
    def _advance(self, current_time: float, step_size: float) -> str | None:
        """Advance the model by one communication step and store its outputs.

        Return None (or ''), or why the step is discarded: the model found its result not
        finite and kept, outputs included, the state it had before the step.
        """

    def _internal_state(self) -> list[float]:
        """Return the state that is not in the registered variables, as floats."""
        return []

    def _load_internal_state(self, values: list[float]) -> None:
        """Restore what :meth:`_internal_state` returned."""
