"""Crash-safe files: write under a temporary name beside the target, then rename.

A reader sees either the complete previous file or the complete new one, never a truncated
one; a failed write leaves nothing behind.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

__all__ = ["write_atomically", "write_text_atomically"]


def write_atomically(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(partial)`` on a temporary name beside ``path``, then rename it to ``path``.

    Parameters
    ----------
    path : path-like
        The file to produce; its folder is created when missing.
    write : callable
        Writes the whole file at the path it is given.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.partial")
    try:
        write(partial)
        os.replace(partial, path)
    finally:
        partial.unlink(missing_ok=True)
    return path


def write_text_atomically(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return write_atomically(path, lambda partial: partial.write_text(text, encoding="utf-8"))
