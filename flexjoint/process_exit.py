"""Ending a process that hosted pythonfmu FMUs without pythonfmu's faulty native teardown.

pythonfmu 0.7.0's export library (the binary of every FMU it builds, ours included) keeps its
interpreter state in a static ``std::shared_ptr`` and resets that pointer again from an ELF
destructor.  At process exit glibc runs the C++ exit handlers, which destroy the pointer and
free its block, before the ELF destructors: the reset then works on freed memory.  valgrind
shows the invalid read in ``finalizePythonInterpreter`` in every Python process that loaded
such an FMU (``fmpy.simulate_fmu`` alone is enough); now and then glibc notices the damage
and aborts the finished process (``corrupted double-linked list``, exit status 134).

A process that has done its work can end with :func:`exit_now`: Python's own teardown runs
(``atexit`` callbacks, which also remove temporary folders and stop logging, and the flush of
the standard streams), then ``os._exit`` skips the C-level exit handlers, the faulty one among
them.  The ``flexjoint`` command, the sweep's worker processes, the benchmarks and the test
session end this way.
"""

from __future__ import annotations

import atexit
import os
import sys
import traceback
from collections.abc import Callable
from typing import NoReturn

__all__ = ["exit_now", "run_then_exit"]


def exit_now(status: int) -> NoReturn:
    """Run Python's exit callbacks, flush stdout and stderr, and end with ``status``."""
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):  # closed, or replaced by None
            pass
    os._exit(status)


def run_then_exit(main: Callable[[], int | None]) -> NoReturn:
    """Call ``main`` and end the process with its status through :func:`exit_now`.

    ``None`` is status 0; ``SystemExit`` gives its code as ``sys.exit`` would (a message is
    printed to stderr with status 1); any other exception prints its traceback, status 1.
    """
    try:
        status = main()
    except SystemExit as exc:
        status = _system_exit_status(exc.code)
    except BaseException:  # noqa: BLE001 - reported as the interpreter would, then status 1
        traceback.print_exc()
        status = 1
    exit_now(0 if status is None else status)


def _system_exit_status(code: object) -> int:
    """The exit status ``sys.exit(code)`` gives, printing a non-integer code as it does."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    print(code, file=sys.stderr)
    return 1
