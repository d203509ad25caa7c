"""Ending a process without pythonfmu's faulty native teardown (flexjoint.process_exit)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _python(code: str, *args: str, prefix: tuple[str, ...] = (), **env: str
            ) -> subprocess.CompletedProcess:
    environment = {**os.environ, "PYTHONPATH": str(ROOT), **env}
    return subprocess.run([*prefix, sys.executable, "-c", code, *args], check=False,
                          capture_output=True,
                          text=True, timeout=600, env=environment)


EXIT_WITH = """
import atexit, sys
from flexjoint.process_exit import run_then_exit
atexit.register(lambda: print("atexit ran", file=sys.stderr))
def main():
    print("buffered, no newline", end="")
    {body}
run_then_exit(main)
"""


@pytest.mark.parametrize(("body", "status", "stderr_has"), [
    ("return 3", 3, "atexit ran"),
    ("return None", 0, "atexit ran"),
    ("raise SystemExit('bad input')", 1, "bad input"),
    ("raise SystemExit(2)", 2, "atexit ran"),
    ("raise RuntimeError('boom')", 1, "RuntimeError: boom"),
    ("raise KeyboardInterrupt", 130, "atexit ran"),
    ("return 'not a number'", 1, "not a number"),
], ids=["status", "none-is-0", "exit-message", "exit-code", "exception", "interrupt",
        "non-integer"])
def test_run_then_exit_keeps_status_output_and_atexit(body: str, status: int,
                                                      stderr_has: str) -> None:
    """The status of main, SystemExit or an exception as Python would give it; Python's exit
    callbacks run and buffered output is flushed, though os._exit ends the process."""
    done = _python(EXIT_WITH.format(body=body))
    assert done.returncode == status, done.stderr
    assert done.stdout == "buffered, no newline"
    assert stderr_has in done.stderr
    assert "atexit ran" in done.stderr


SIMULATE = """
import sys
from fmpy import simulate_fmu
simulate_fmu(sys.argv[1], stop_time=0.05, step_size=0.005)
if sys.argv[2] == "exit_now":
    from flexjoint.process_exit import exit_now
    exit_now(0)
"""


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind")
def test_exit_now_skips_the_use_after_free_in_pythonfmu_teardown(fmu_dir: Path,
                                                                 tmp_path: Path) -> None:
    """Under valgrind, a plain exit after fmpy ran one of our FMUs reads freed memory in
    pythonfmu's ``finalizePythonInterpreter``; :func:`exit_now` does not get there.

    If the plain exit is clean, pythonfmu has fixed its teardown: the workaround can go.
    """
    fmu = str(fmu_dir / "PID.fmu")
    reports = {}
    for how in ("plain", "exit_now"):
        log = tmp_path / f"{how}.log"
        done = _python(SIMULATE, fmu, how, PYTHONMALLOC="malloc",
                       prefix=("valgrind", f"--log-file={log}"))
        assert done.returncode == 0, done.stderr
        reports[how] = log.read_text()
    invalid = "Invalid read"
    plain = [b for b in reports["plain"].split("\n==") if "finalizePythonInterpreter" in b]
    assert plain, "a plain exit is clean: pythonfmu fixed its teardown, drop process_exit"
    assert invalid in reports["plain"]
    assert "finalizePythonInterpreter" not in reports["exit_now"]
