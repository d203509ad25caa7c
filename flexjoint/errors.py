"""The one exception type for bad user input: the CLI prints it and exits with status 2."""

from __future__ import annotations

__all__ = ["UserError"]


class UserError(Exception):
    """Bad input from the user; the message names the file, the key or line, and the fix."""
