"""Child process of the FMI call fuzzer: replays sequences of FMI calls on one FMU.

Run as ``python tests/fmi_fuzz_driver.py FMU_PATH``.  It reads batches from stdin, one JSON
line each: ``{"sequences": [[call, ...], ...], "fresh_canonical": true}``, and answers each
batch with one JSON line ``{"results": [...], "fresh": ...}``, one result per sequence.  A
crash of the FMU kills this process, which the parent sees as an exit code or a signal; the
process ends through :func:`flexjoint.process_exit.run_then_exit`, so pythonfmu's faulty
native teardown at exit is not mistaken for one.

A call is a JSON list ``[name, *arguments]``:

``["setup", start]``, ``["enter"]``, ``["exit"]``, ``["terminate"]``, ``["reset"]``,
``["set", vrs, values]``, ``["get", vrs]``, ``["step", time_offset, step_size]`` (the current
communication point is the driver's notion of the FMU time plus ``time_offset``),
``["seti", vrs, ints]``, ``["geti", vrs]``, ``["setb", vrs, bools]``, ``["getb", vrs]``,
``["sets", vrs, strings]``, ``["gets", vrs]``, ``["save"]``, ``["restore"]``,
``["serialize"]``.

Each sequence runs on a fresh instance.  Its result holds, per call, the FMI status (0 for
OK or Warning, as fmpy raises only above Warning), the statuses of the messages the FMU
logged during the call, and the first such message.  After the sequence the instance is
reset with ``fmi2Reset`` and runs the canonical trajectory (:func:`canonical`), whose outputs
are returned for comparison with those of a fresh instance.  With ``fresh_canonical``, a fresh
instance runs it before the batch and the answer's ``fresh`` is its result; a sequence's
outputs equal to it exactly are sent as :data:`SAME` instead of in full (they are most of the
answer, and nearly always equal).
"""

from __future__ import annotations

import json
import math
import sys
from typing import Any

from fmpy import calloc as fmpy_calloc
from fmpy import free as fmpy_free
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from flexjoint.cosim.fmi_host import ExtractedFmu, LogEntry
from flexjoint.process_exit import run_then_exit

CANONICAL_STEPS = 8
SAME = "same as fresh"


def _status(call: Any, *args: Any) -> tuple[int, Any]:
    """Run an fmpy call; return (status, value) with status 0 for OK or Warning."""
    try:
        return 0, call(*args)
    except FMICallException as exc:
        return int(exc.status), None


class Instance:
    """One FMU instance on the driver's one loaded library, with the messages it logged."""

    def __init__(self, slave: FMU2Slave, callbacks: fmi2CallbackFunctions,
                 log: list[LogEntry]) -> None:
        self.slave, self.log = slave, log
        log.clear()
        slave.instantiate(callbacks=callbacks, loggingOn=True)

    def free(self) -> None:
        """Free the instance, keeping the library loaded for the next one."""
        self.slave.fmi2FreeInstance(self.slave.component)


def canonical(inst: Instance, refs: list[int], inputs: list[int]) -> dict[str, Any]:
    """Initialize, drive a few steps with fixed inputs, return statuses and all real values.

    Parameters
    ----------
    inst : Instance
        A freshly instantiated or reset instance.
    refs : list of int
        The value references of all the FMU's variables.
    inputs : list of int
        Those of its inputs.

    Returns
    -------
    dict
        ``statuses`` of the calls and ``values``: every variable after each step, as
        ``repr`` strings so that NaN and -0.0 compare exactly.
    """
    slave = inst.slave
    statuses = [_status(slave.setupExperiment, None, 0.0)[0],
                _status(slave.enterInitializationMode)[0],
                _status(slave.exitInitializationMode)[0]]
    values = []
    t = 0.0
    for k in range(CANONICAL_STEPS):
        drive = [1.5 + 0.25 * k - 0.75 * i for i in range(len(inputs))]
        statuses.append(_status(slave.setReal, inputs, drive)[0])
        statuses.append(_status(slave.doStep, t, 0.005)[0])
        t += 0.005
        status, got = _status(slave.getReal, refs)
        statuses.append(status)
        values.append([repr(x) for x in got] if got is not None else None)
    return {"statuses": statuses, "values": values}


class Replayer:
    """Replays call sequences on instances of one extracted FMU."""

    def __init__(self, fmu: ExtractedFmu) -> None:
        self.md = md = fmu.model_description
        self.log: list[LogEntry] = []
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._on_log)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy_calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy_free)
        self.slave = slave = FMU2Slave(guid=md.guid, unzipDirectory=fmu.directory,
                                       modelIdentifier=md.coSimulation.modelIdentifier,
                                       instanceName="fuzz")
        self.refs = [v.valueReference for v in md.modelVariables]
        self.inputs = [v.valueReference for v in md.modelVariables if v.causality == "input"]
        self._simple = {
            "enter": slave.enterInitializationMode, "exit": slave.exitInitializationMode,
            "terminate": slave.terminate, "set": slave.setReal, "get": slave.getReal,
            "seti": slave.setInteger, "geti": slave.getInteger,
            "setb": slave.setBoolean, "getb": slave.getBoolean,
            "sets": slave.setString, "gets": slave.getString}

    def _on_log(self, env: object, instance: bytes, status: int, category: bytes,
                message: bytes) -> None:
        text = message.decode("utf-8", "replace") if message else ""
        self.log.append(LogEntry(int(status), "", text))

    def instantiate(self) -> Instance:
        """A new instance of the FMU."""
        return Instance(self.slave, self._callbacks, self.log)

    def fresh_canonical(self) -> dict[str, Any]:
        """:func:`canonical` on a new instance."""
        fresh = self.instantiate()
        reference = canonical(fresh, self.refs, self.inputs)
        _status(fresh.slave.terminate)
        fresh.free()
        return reference

    def run_sequence(self, calls: list[list[Any]],
                     reference: dict[str, Any] | None = None) -> dict[str, Any]:
        """Run one sequence on a fresh instance, then reset it and run :func:`canonical`.

        Parameters
        ----------
        calls : list of list
            The calls, as described in the module docstring.
        reference : dict, optional
            The canonical result of a fresh instance.

        Returns
        -------
        dict
            ``calls``: ``[status, logged statuses, first message]`` per call;
            ``reset``: the status of ``fmi2Reset``; ``canonical``: its result, or
            :data:`SAME` when it equals ``reference``.
        """
        inst = self.instantiate()
        log = inst.log
        states: list[Any] = []
        clock = {"t": 0.0}
        out = []
        for call in calls:
            before = len(log)
            status = self._call(inst, call, states, clock)
            if len(log) == before:
                out.append([status, [], ""])
            else:
                new = log[before:]
                out.append([status, [e.status for e in new], new[0].message])
        for state in states:
            _status(inst.slave.freeFMUstate, state)
        reset = _status(inst.slave.reset)[0]
        after = canonical(inst, self.refs, self.inputs)
        result = {"calls": out, "reset": reset,
                  "canonical": SAME if after == reference else after}
        _status(inst.slave.terminate)
        inst.free()
        return result

    def _call(self, inst: Instance, call: list[Any], states: list[Any],
              clock: dict[str, float]) -> int:
        slave = inst.slave
        name, args = call[0], call[1:]
        if name == "setup":
            status = _status(slave.setupExperiment, None, args[0])[0]
            if status == 0 and math.isfinite(args[0]):
                clock["t"] = args[0]
            return status
        if name == "step":
            status = _status(slave.doStep, clock["t"] + args[0], args[1])[0]
            if status == 0:
                clock["t"] = clock["t"] + args[0] + args[1]
            return status
        if name == "reset":
            clock["t"] = 0.0
            return _status(slave.reset)[0]
        if name == "save":
            status, state = _status(slave.getFMUstate)
            if status == 0:
                states.append(state)
            return status
        if name == "restore":
            return _status(slave.setFMUstate, states[-1])[0] if states else 0
        if name == "serialize":
            return _status(slave.serializeFMUstate, states[-1])[0] if states else 0
        return _status(self._simple[name], *args)[0]


def main() -> int:
    """Serve batches from stdin until it closes."""
    fmu = ExtractedFmu(sys.argv[1])
    replayer = Replayer(fmu)
    try:
        for line in sys.stdin:
            batch = json.loads(line)
            reference = replayer.fresh_canonical() if batch.get("fresh_canonical") else None
            results = [replayer.run_sequence(seq, reference) for seq in batch["sequences"]]
            sys.stdout.write(json.dumps({"results": results, "fresh": reference}) + "\n")
            sys.stdout.flush()
    finally:
        replayer.slave.freeLibrary()
        fmu.close()
    return 0


if __name__ == "__main__":
    # Ends without the C exit handlers, where pythonfmu's own teardown can abort a finished
    # process (flexjoint.process_exit): a crash the fuzzer reports is then one of the calls.
    run_then_exit(main)
