"""The one exception type for bad user input: the CLI prints it and exits with status 2."""

from __future__ import annotations

__all__ = ["MAX_STEPS", "UserError"]

MAX_STEPS = 10_000_000
"""The most communication steps one run of a command may have: its rows are held in memory
(a longer run is refused as bad input instead of running out of memory)."""


class UserError(Exception):
    """Bad input from the user; the message names the file, the key or line, and the fix."""
