"""The FMI call fuzzer's parent side: generators, the child process, and the checks.

The calls run in a child process (``tests/fmi_fuzz_driver.py``) so that a crash of an FMU is
a test failure, not the end of the test session.  :class:`FuzzChild` keeps one child for many
batches and starts a new one after ``sequences_per_child`` sequences; a batch that kills its
child is replayed one sequence at a time in a new child to find the sequence that did it, and
that sequence alone in another.

Sequences come from two generators with the same mix of calls and values: the hypothesis
strategy :func:`sequences` (the fast test; it shrinks a failure) and the seeded
:class:`RandomSequences` (the slow test's many thousands, where hypothesis's generation would
take longer than replaying them).  :func:`situations` names which of the cases the fuzzing is
meant to reach a sequence contains, so that a test can show they were all reached.
"""

from __future__ import annotations

import json
import math
import os
import random
import selectors
import struct
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import fmpy
from fmi_fuzz_driver import SAME
from hypothesis import strategies as st

DRIVER = Path(__file__).with_name("fmi_fuzz_driver.py")
ALLOWED = {0, 1, 2, 3}  # OK, Warning, Discard, Error; never Fatal (4) or Pending (5)
BATCH_TIMEOUT_S = 120.0

NASTY = [math.nan, math.inf, -math.inf, 1e300, -1e300, -0.0, 0.0, 5e-324, 2.2250738585072014e-308,
         1e-310, -5e-324]
STEP_SIZES = [0.005, 0.005, 0.005, 0.01, 0.001, 0.0, -0.005, math.nan, math.inf, -math.inf,
              1e-300, 5e-324, 1e-12, 1e300, 1e6, 0.0049999999]
TIME_OFFSETS = [0.0, 0.0, 0.0, 0.0, 1e-3, -1e-3, math.nan, math.inf, -math.inf, 1e300, -0.0,
                5e-324]
LEGAL_INIT = [["setup", 0.0], ["enter"], ["exit"]]


def values() -> st.SearchStrategy[float]:
    """Reals a host may send: ordinary, extreme and non-finite."""
    return st.one_of(st.sampled_from(NASTY), st.floats(-100.0, 100.0),
                     st.floats(allow_nan=True, allow_infinity=True))


def sequences(n_vars: int) -> st.SearchStrategy[list[list[Any]]]:
    """Sequences of FMI calls for an FMU with ``n_vars`` real variables.

    Parameters
    ----------
    n_vars : int
        The number of real variables (value references ``0 .. n_vars - 1`` exist).

    Returns
    -------
    SearchStrategy
        Lists of calls in the driver's format, half of them after a legal initialization.
    """
    ref = st.one_of(st.integers(0, n_vars - 1), st.integers(0, n_vars - 1),
                    st.integers(n_vars, 2**32 - 1))
    refs = st.lists(ref, max_size=4)
    set_real = refs.flatmap(lambda r: st.tuples(st.just(r), st.lists(
        values(), min_size=len(r), max_size=len(r)))).map(lambda t: ["set", t[0], t[1]])
    other = refs.flatmap(lambda r: st.sampled_from([
        ["geti", r], ["getb", r], ["gets", r],
        ["seti", r, [7] * len(r)], ["setb", r, [True] * len(r)], ["sets", r, ["x"] * len(r)],
    ]))
    step = st.tuples(st.sampled_from(TIME_OFFSETS),
                     st.one_of(st.sampled_from(STEP_SIZES), st.floats(1e-6, 0.05))
                     ).map(lambda t: ["step", t[0], t[1]])
    call = st.one_of(
        step, step, set_real, set_real, refs.map(lambda r: ["get", r]), other,
        st.sampled_from([["enter"], ["exit"], ["terminate"], ["reset"], ["save"],
                         ["restore"], ["serialize"]]),
        st.one_of(st.sampled_from(NASTY), st.floats(-10.0, 10.0)).map(lambda t: ["setup", t]),
    )
    return st.builds(lambda head, rest: head + rest,
                     st.sampled_from([[], LEGAL_INIT]), st.lists(call, max_size=25))


class RandomSequences:
    """Call sequences like those of :func:`sequences`, from a seeded :class:`random.Random`.

    The same calls in the same proportions (two parts in eight each doStep and fmi2SetReal,
    one each fmi2GetReal, the other types' accessors, the lifecycle calls and
    fmi2SetupExperiment), half of the sequences after a legal initialization, with the same
    lists of odd values; the free floats are drawn from every double (random bit patterns,
    log-uniform magnitudes down to the denormals), value references are known two times in
    three, and a sequence has 0 to 25 calls after its head, evenly (hypothesis prefers short
    lists: a third of its sequences have none).

    Parameters
    ----------
    n_vars : int
        The number of real variables (value references ``0 .. n_vars - 1`` exist).
    seed : int
        The seed; the same seed gives the same sequences.
    """

    MAX_CALLS = 25
    LIFECYCLE = (("enter",), ("exit",), ("terminate",), ("reset",), ("save",), ("restore",),
                 ("serialize",))
    OTHER = ("geti", "getb", "gets", "seti", "setb", "sets")
    OTHER_VALUE: ClassVar[dict[str, Any]] = {"seti": 7, "setb": True, "sets": "x"}

    def __init__(self, n_vars: int, seed: int) -> None:
        self.n_vars = n_vars
        self.rng = random.Random(seed)
        self._unknown = (n_vars, n_vars + 1, 2**31 - 1, 2**31, 2**32 - 1)
        self._calls = (self._step, self._step, self._set, self._set, self._get, self._other,
                       self._lifecycle, self._setup)

    def __call__(self, count: int) -> list[list[list[Any]]]:
        """``count`` new sequences."""
        return [self.sequence() for _ in range(count)]

    def sequence(self) -> list[list[Any]]:
        """One new sequence, in the driver's format."""
        rng = self.rng
        head = [list(c) for c in LEGAL_INIT] if rng.random() < 0.5 else []
        calls = self._calls
        return head + [rng.choice(calls)() for _ in range(rng.randint(0, self.MAX_CALLS))]

    def any_float(self) -> float:
        """Any double: NaN (with payloads), infinities, denormals, huge and tiny ones."""
        rng = self.rng
        kind = rng.randrange(4)
        if kind == 0:
            return struct.unpack("<d", rng.getrandbits(64).to_bytes(8, "little"))[0]
        if kind == 1:
            return rng.choice((-1.0, 1.0)) * 2.0 ** rng.uniform(-1074.0, 1023.99)
        if kind == 2:
            return rng.choice(NASTY)
        return float(rng.randint(-3, 3)) * rng.choice((1.0, 0.5, 1e-3, 1e3))

    def value(self) -> float:
        """Like :func:`values`: a third each odd, ordinary and any double."""
        rng = self.rng
        kind = rng.randrange(3)
        if kind == 0:
            return rng.choice(NASTY)
        if kind == 1:
            return rng.uniform(-100.0, 100.0)
        return self.any_float()

    def refs(self) -> list[int]:
        """Zero to four value references, a third of them unknown."""
        rng, n = self.rng, self.n_vars
        out = []
        for _ in range(rng.randint(0, 4)):
            if rng.randrange(3):
                out.append(rng.randrange(n))
            elif rng.random() < 0.5:
                out.append(rng.choice(self._unknown))
            else:
                out.append(rng.randrange(n, 2**32))
        return out

    def _step(self) -> list[Any]:
        rng = self.rng
        h = rng.choice(STEP_SIZES) if rng.random() < 0.5 else rng.uniform(1e-6, 0.05)
        return ["step", rng.choice(TIME_OFFSETS), h]

    def _set(self) -> list[Any]:
        r = self.refs()
        return ["set", r, [self.value() for _ in r]]

    def _get(self) -> list[Any]:
        return ["get", self.refs()]

    def _other(self) -> list[Any]:
        name, r = self.rng.choice(self.OTHER), self.refs()
        return [name, r, [self.OTHER_VALUE[name]] * len(r)] if name in self.OTHER_VALUE \
            else [name, r]

    def _lifecycle(self) -> list[Any]:
        return list(self.rng.choice(self.LIFECYCLE))

    def _setup(self) -> list[Any]:
        rng = self.rng
        return ["setup", rng.choice(NASTY) if rng.random() < 0.5 else rng.uniform(-10.0, 10.0)]


SITUATIONS = (
    "doStep before initialization", "doStep after terminate", "setReal after terminate",
    "unknown value reference", "parameter set during stepping", "step size zero",
    "step size negative", "step size tiny", "step size huge", "step size NaN",
    "step size inf", "mismatched current time", "NaN set", "+inf set", "-inf set",
    "1e300 set", "-0.0 set", "denormal set", "setup with odd start", "save and restore",
    "reset while stepping")


def situations(calls: list[list[Any]], n_vars: int, parameters: set[int]) -> set[str]:
    """Which of :data:`SITUATIONS` a sequence contains (its states as in expected_refusals)."""
    phase = "instantiated"
    saved: list[str] = []
    found = set()
    for call in calls:
        name = call[0]
        if name == "enter":
            phase = "initialization" if phase == "instantiated" else phase
        elif name == "exit":
            phase = "stepping" if phase == "initialization" else phase
        elif name == "terminate":
            phase = "terminated"
        elif name == "reset":
            if phase == "stepping":
                found.add("reset while stepping")
            phase = "instantiated"
        elif name == "save":
            saved.append(phase)
        elif name == "restore" and saved:
            found.add("save and restore")
            phase = saved[-1]
        elif name == "setup" and not (math.isfinite(call[1]) and abs(call[1]) < 1e6):
            found.add("setup with odd start")
        elif name == "step":
            offset, h = call[1], call[2]
            if phase in ("instantiated", "initialization"):
                found.add("doStep before initialization")
            elif phase == "terminated":
                found.add("doStep after terminate")
            elif phase == "stepping":
                found.update(_step_situations(offset, h))
        elif name == "set":
            refs, vals = call[1], call[2]
            if phase == "terminated":
                found.add("setReal after terminate")
            if phase == "stepping" and parameters.intersection(refs):
                found.add("parameter set during stepping")
            found.update(_value_situations(vals))
        if name in ("set", "get") and any(vr >= n_vars for vr in call[1]):
            found.add("unknown value reference")
    return found


def _step_situations(offset: float, h: float) -> set[str]:
    found = set()
    if h == 0.0:
        found.add("step size zero")
    elif h < 0.0:
        found.add("step size negative")
    elif math.isnan(h):
        found.add("step size NaN")
    elif math.isinf(h):
        found.add("step size inf")
    elif h < 1e-9:
        found.add("step size tiny")
    elif h >= 1e3:
        found.add("step size huge")
    if offset != 0.0 or math.isnan(offset):
        found.add("mismatched current time")
    return found


def _value_situations(vals: list[float]) -> set[str]:
    found = set()
    for x in vals:
        if math.isnan(x):
            found.add("NaN set")
        elif x == math.inf:
            found.add("+inf set")
        elif x == -math.inf:
            found.add("-inf set")
        elif abs(x) >= 1e300:
            found.add("1e300 set")
        elif x == 0.0 and math.copysign(1.0, x) < 0.0:
            found.add("-0.0 set")
        elif 0.0 < abs(x) < 2.2250738585072014e-308:
            found.add("denormal set")
    return found


def n_real_variables(fmu: Path) -> int:
    """The number of variables of an FMU (all of ours are Real)."""
    return len(fmpy.read_model_description(str(fmu)).modelVariables)


def parameter_references(fmu: Path) -> set[int]:
    """The value references of an FMU's parameters."""
    md = fmpy.read_model_description(str(fmu))
    return {v.valueReference for v in md.modelVariables if v.causality == "parameter"}


@dataclass
class Crash:
    """A child that died or hung: how, and on which sequence when narrowed down."""

    how: str
    sequence: list[Any] | None = None
    stderr: str = ""
    note: str = ""

    def __str__(self) -> str:
        seq = json.dumps(self.sequence) if self.sequence is not None else "(not narrowed)"
        note = f"\n{self.note}" if self.note else ""
        return (f"child {self.how}; sequence: {seq}{note}\n"
                f"child stderr tail:\n{self.stderr[-2000:]}")


@dataclass
class FuzzChild:
    """A driver process for one FMU, replaced after ``sequences_per_child`` sequences."""

    fmu: Path
    sequences_per_child: int = 2000
    sequences_run: int = 0
    children_started: int = 0
    _proc: subprocess.Popen | None = None
    _served: int = 0
    _stderr: Any = None
    fresh: Any = None
    crashes: list[Crash] = field(default_factory=list)

    def _start(self) -> subprocess.Popen:
        self._stderr = tempfile.TemporaryFile()  # noqa: SIM115 - lives as long as the child
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
        self.children_started += 1
        self._served = 0
        return subprocess.Popen([sys.executable, str(DRIVER), str(self.fmu)],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                stderr=self._stderr, env=env, text=True)

    def _exchange(self, proc: subprocess.Popen, seqs: list[Any]) -> tuple[Any, str]:
        """Send one batch; return (reply, "") or (None, how the child failed)."""
        try:
            proc.stdin.write(json.dumps({"sequences": seqs, "fresh_canonical": True}) + "\n")
            proc.stdin.flush()
        except BrokenPipeError:
            pass
        with selectors.DefaultSelector() as sel:
            sel.register(proc.stdout, selectors.EVENT_READ)
            if not sel.select(BATCH_TIMEOUT_S):
                proc.kill()
                proc.wait()
                return None, f"hung for more than {BATCH_TIMEOUT_S} s"
        line = proc.stdout.readline()
        if not line:
            code = proc.wait()
            how = f"killed by signal {-code}" if code < 0 else f"exited with code {code}"
            return None, how
        return json.loads(line), ""

    def _stderr_text(self) -> str:
        if self._stderr is None:
            return ""
        self._stderr.seek(0)
        return self._stderr.read().decode("utf-8", "replace")

    def run(self, seqs: list[Any]) -> tuple[list[Any] | None, Crash | None]:
        """Replay a batch; on a crash, narrow it down to one sequence.

        Parameters
        ----------
        seqs : list
            Call sequences in the driver's format.

        Returns
        -------
        tuple
            ``(results, None)``, or ``(None, crash)`` naming the sequence that killed a child.
        """
        if self._proc is None or self._served >= self.sequences_per_child:
            self.close()
            self._proc = self._start()
        reply, how = self._exchange(self._proc, seqs)
        if reply is not None:
            self._served += len(seqs)
            self.sequences_run += len(seqs)
            self.fresh = reply["fresh"]
            return reply["results"], None
        stderr = self._stderr_text()
        self._proc = None
        crash = self._narrow(seqs) or Crash(how, None, stderr)
        self.crashes.append(crash)
        return None, crash

    def _narrow(self, seqs: list[Any]) -> Crash | None:
        """The sequence of a batch that kills a child, in two more children at most.

        A fresh child replays the batch one sequence per message until it dies; the sequence
        it died on is replayed alone in another.  If that one survives, the crash is reported
        on the sequence with the ones before it; if the first child survives the whole batch,
        it is not narrowed down (None).
        """
        proc = self._start()
        for k, seq in enumerate(seqs):
            reply, how = self._exchange(proc, [seq])
            if reply is None:
                break
        else:
            proc.stdin.close()
            proc.wait()
            return None
        stderr = self._stderr_text()
        proc = self._start()
        reply, alone = self._exchange(proc, [seq])
        if reply is None:
            return Crash(alone, seq, self._stderr_text())
        proc.stdin.close()
        proc.wait()
        return Crash(how, seq, stderr, note=f"alone it runs; it kills a child only after the {k} "
                                             f"sequences before it: {json.dumps(seqs[:k])}")

    def close(self) -> None:
        """Let the current child finish; a non-zero exit is recorded as a crash."""
        if self._proc is not None:
            self._proc.stdin.close()
            code = self._proc.wait()
            if code != 0:
                self.crashes.append(Crash(f"exited with code {code} at shutdown", None,
                                          self._stderr_text()))
            self._proc = None


def expected_refusals(calls: list[list[Any]], n_vars: int) -> dict[int, str]:
    """Calls that must be refused (status >= Discard) or must log an error, by index.

    A small model of the FMI 2.0 co-simulation states follows the sequence; it names what
    each such call did wrong, as a value ``"refuse: ..."`` or ``"log: ..."``.
    """
    phase = "instantiated"
    saved: list[str] = []
    must: dict[int, str] = {}
    for k, call in enumerate(calls):
        name = call[0]
        if name == "enter":
            phase = "initialization" if phase == "instantiated" else phase
        elif name == "exit":
            phase = "stepping" if phase == "initialization" else phase
        elif name == "terminate":
            phase = "terminated"
        elif name == "reset":
            phase = "instantiated"
        elif name == "save":
            saved.append(phase)
        elif name == "restore" and saved:
            phase = saved[-1]
        elif name == "step":
            h = call[2]
            if phase != "stepping":
                must[k] = f"refuse: doStep in state {phase}"
            elif not 0.0 < h < math.inf:
                must[k] = f"refuse: step size {h!r}"
            elif not math.isfinite(call[1]):
                must[k] = f"refuse: current time offset {call[1]!r}"
        elif name in ("set", "get") and any(vr >= n_vars for vr in call[1]):
            must[k] = "log: unknown value reference"
        elif name in ("geti", "getb", "gets", "seti", "setb", "sets") and call[1]:
            must[k] = "log: no variable of this type"
    return must


def check_result(calls: list[list[Any]], result: dict[str, Any], fresh: dict[str, Any],
                 n_vars: int) -> list[str]:
    """Every problem with one replayed sequence (empty when the FMU behaved).

    Parameters
    ----------
    calls : list
        The sequence as sent.
    result : dict
        The driver's result for it (its ``canonical`` may be :data:`SAME`: equal to
        ``fresh``, compared in the child).
    fresh : dict
        The canonical run of a fresh instance in the same child.
    n_vars : int
        The number of variables of the FMU.

    Returns
    -------
    list of str
        One line per violated property.
    """
    problems = []
    must = expected_refusals(calls, n_vars)
    for k, (call, (status, logged, message)) in enumerate(zip(calls, result["calls"])):
        rule = must.get(k, "")
        if status == 0 and not rule:
            continue  # the common case: nothing to check
        where = f"call {k} {json.dumps(call)}"
        if status not in ALLOWED:
            problems.append(f"{where}: status {status} ({message})")
        if status >= 2 and not (any(s >= 3 for s in logged) and message):
            problems.append(f"{where}: refused with status {status} but logged no error")
        if rule.startswith("refuse") and status < 2:
            problems.append(f"{where}: accepted, should be refused ({rule})")
        if rule and not any(s >= 3 for s in logged):
            problems.append(f"{where}: logged no error ({rule})")
    if result["reset"] != 0:
        problems.append(f"fmi2Reset after the sequence returned {result['reset']}")
    if result["canonical"] != SAME and result["canonical"] != fresh:
        problems.append("after fmi2Reset the FMU differs from a fresh instance")
    return problems
