"""Hosting FMI 2.0 co-simulation FMUs with fmpy: one instance, addressed by variable name.

Used by the master, the benchmarks and the tests.  It knows FMI, not physics: any FMI 2.0
co-simulation FMU works.  Each instance gets its own logger callback, so the messages an
FMU logs (such as why it refused a step) are kept per instance and can be shown.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Self

from fmpy import calloc as fmpy_calloc
from fmpy import extract, read_model_description
from fmpy import free as fmpy_free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

__all__ = ["STATUS_NAMES", "ExtractedFmu", "FmuInstance", "LogEntry"]

STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


@dataclass(frozen=True)
class LogEntry:
    """One message an FMU logged: its FMI status (0 OK .. 4 Fatal), category and text."""

    status: int
    category: str
    message: str

    def __str__(self) -> str:
        """Format as ``[Error] text``."""
        return f"[{STATUS_NAMES[self.status]}] {self.message}"


class ExtractedFmu:
    """An FMU unpacked once, shared by any number of instances; remove with :meth:`close`."""

    def __init__(self, path: str | Path) -> None:
        """Read the model description and extract the archive to a temporary folder."""
        self.path = Path(path)
        self.model_description = read_model_description(str(self.path))
        self._tmp = tempfile.mkdtemp(prefix="flexjoint_fmu_")
        self.directory = extract(str(self.path), unzipdir=self._tmp)
        self.variables = {v.name: v for v in self.model_description.modelVariables}

    def value_reference(self, name: str) -> int:
        """The value reference of a variable; KeyError naming the FMU when unknown."""
        try:
            return self.variables[name].valueReference
        except KeyError:
            model = self.model_description.modelName
            raise KeyError(f"{model} has no variable '{name}'") from None

    def instantiate(self, instance_name: str) -> FmuInstance:
        """Create a new instance of this FMU."""
        return FmuInstance(self, instance_name)

    def close(self) -> None:
        """Delete the extracted files."""
        shutil.rmtree(self._tmp, ignore_errors=True)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class FmuInstance:
    """One co-simulation instance with name-based access and a log of its messages."""

    fmu: ExtractedFmu
    name: str
    log: list[LogEntry] = field(default_factory=list)

    def __post_init__(self) -> None:
        md = self.fmu.model_description
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._on_log)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy_calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy_free)
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=self.fmu.directory,
                               modelIdentifier=md.coSimulation.modelIdentifier,
                               instanceName=self.name)
        self.slave.instantiate(callbacks=self._callbacks, loggingOn=True)
        self.time = 0.0

    def _on_log(self, env: object, instance: bytes, status: int, category: bytes,
                message: bytes) -> None:
        text = message.decode("utf-8", "replace") if message else ""
        self.log.append(LogEntry(int(status), (category or b"").decode(), text))

    def refs(self, names: Sequence[str]) -> list[int]:
        """Value references of the named variables."""
        return [self.fmu.value_reference(n) for n in names]

    def initialize(self, start_time: float = 0.0, stop_time: float | None = None,
                   start_values: Mapping[str, float] | None = None) -> None:
        """Set up the experiment, apply start values and leave initialization mode."""
        self.slave.setupExperiment(startTime=start_time, stopTime=stop_time)
        self.slave.enterInitializationMode()
        if start_values:
            self.set(start_values)
        self.slave.exitInitializationMode()
        self.time = start_time

    def set(self, values: Mapping[str, float]) -> None:
        """Set real variables by name."""
        self.slave.setReal(self.refs(list(values)), [float(v) for v in values.values()])

    def get(self, names: Iterable[str]) -> list[float]:
        """Get real variables by name."""
        names = list(names)
        return list(self.slave.getReal(self.refs(names)))

    def do_step(self, step_size: float) -> None:
        """Advance by one communication step (raises fmpy's exception on a refused step)."""
        self.slave.doStep(currentCommunicationPoint=self.time, communicationStepSize=step_size)
        self.time += step_size

    def errors(self) -> list[str]:
        """The messages logged with status Error or Fatal, as text."""
        return [str(e) for e in self.log if e.status >= 3]

    def free(self) -> None:
        """Terminate and free the instance."""
        try:
            self.slave.terminate()
        finally:
            self.slave.freeInstance()
