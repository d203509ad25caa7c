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
import threading
import traceback
from collections.abc import Callable
from typing import NoReturn

__all__ = ["exit_at_interpreter_exit", "exit_now", "run_then_exit"]


def exit_now(status: int) -> NoReturn:
    """Wait for the other non-daemon threads, run Python's exit callbacks, flush stdout and
    stderr, and end with ``status`` (as the interpreter would, less the C exit handlers)."""
    for thread in threading.enumerate():
        if thread is not threading.current_thread() and not thread.daemon:
            thread.join()
    atexit._run_exitfuncs()
    _flush_and_exit(status)


def exit_at_interpreter_exit(status: Callable[[], int | None]) -> None:
    """End the process with ``status()`` once the interpreter's own exit has run this far.

    For a host that cannot end itself (the test session, ended by pytest's own code):
    registered early, the callback runs after the ``atexit`` callbacks registered later, and
    by then Python has joined its threads.  ``None`` from ``status`` leaves the normal exit.
    """
    def end() -> None:
        code = status()
        if code is not None:
            _flush_and_exit(code)

    atexit.register(end)


def _flush_and_exit(status: int) -> NoReturn:
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):  # closed, or replaced by None
            pass
    os._exit(status)


def run_then_exit(main: Callable[[], object]) -> NoReturn:
    """Call ``main`` and end the process with its status through :func:`exit_now`.

    The status is what ``sys.exit`` would make of ``main``'s return value or of the code of
    a ``SystemExit`` it raises (``None`` is 0, another non-integer is printed to stderr and
    is 1); ``KeyboardInterrupt`` is 130, as a shell reports an interrupted command; any other
    exception prints its traceback and is 1.
    """
    try:
        status = _system_exit_status(main())
    except SystemExit as exc:
        status = _system_exit_status(exc.code)
    except KeyboardInterrupt:
        status = 130
    except BaseException:  # noqa: BLE001 - reported as the interpreter would, then status 1
        traceback.print_exc()
        status = 1
    exit_now(status)


def _system_exit_status(code: object) -> int:
    """The exit status ``sys.exit(code)`` gives, printing a non-integer code as it does."""
    if code is None:
        return 0
    if isinstance(code, int) and not isinstance(code, bool):
        return code & 0xFF
    print(code, file=sys.stderr)
    return 1
