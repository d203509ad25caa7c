"""A small progress bar on stderr for long work (build, runs, fits, sweeps).

It draws only when stderr is a terminal, so logs and CI output stay clean; elsewhere it
prints one line per finished item.
"""

from __future__ import annotations

import sys
import time
from typing import Self

__all__ = ["Progress"]


class Progress:
    """Count ``total`` items of work, showing done/total, elapsed time and time left."""

    def __init__(self, total: int, label: str, stream=None) -> None:
        """Start counting; nothing is drawn until the first item is done."""
        self.total = max(1, total)
        self.label = label
        self.done = 0
        self.stream = stream if stream is not None else sys.stderr
        self.start = time.monotonic()
        self.interactive = bool(getattr(self.stream, "isatty", lambda: False)())

    def advance(self, note: str = "", count: int = 1) -> None:
        """Mark ``count`` more items done and redraw."""
        self.done = min(self.total, self.done + count)
        elapsed = time.monotonic() - self.start
        left = elapsed / self.done * (self.total - self.done) if self.done else 0.0
        if self.interactive:
            width = 30
            filled = round(width * self.done / self.total)
            bar = "#" * filled + "-" * (width - filled)
            self.stream.write(f"\r{self.label} [{bar}] {self.done}/{self.total} "
                              f"{elapsed:5.1f}s, {left:5.1f}s left {note[:40]:<40}")
        elif note:
            self.stream.write(f"{self.label}: {self.done}/{self.total} {note}\n")
        self.stream.flush()

    def finish(self, done: int, note: str = "") -> None:
        """End at ``done`` items: the true size of work whose ``total`` was an estimate."""
        self.total = max(1, done)
        self.done = 0
        self.advance(note or f"{done} done", count=done)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.interactive:
            self.stream.write("\n")
            self.stream.flush()
