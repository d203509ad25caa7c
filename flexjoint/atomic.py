"""Crash-safe files: write under a temporary name beside the target, then rename.

A reader sees either the complete previous file or the complete new one, never a truncated
one; a failed write leaves nothing behind.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

__all__ = ["remove_stale_staging", "write_atomically", "write_folder_atomically",
           "write_text_atomically"]

T = TypeVar("T")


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


def write_folder_atomically(folder: str | Path, write: Callable[[Path], T]) -> T:
    """Call ``write(staging)`` on a staging folder beside ``folder``, then swap it in.

    A new folder appears by one rename; an existing one is moved aside and replaced, so no
    old file survives in it.  A failed or interrupted write removes the staging folder, so a
    reader sees the complete previous folder, the complete new one, or (with no previous
    one) nothing.  A staging folder left by a killed process has a dot-prefixed name
    holding its PID; the next write of the folder removes it (:func:`remove_stale_staging`).

    Parameters
    ----------
    folder : path-like
        The folder to produce; its parent is created when missing.
    write : callable
        Writes every file into the folder it is given; its result is returned.

    Returns
    -------
    object
        What ``write`` returned.
    """
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_staging(folder)
    staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}.partial-{os.getpid()}-",
                                    dir=folder.parent))
    try:
        staging.chmod(0o777 & ~_umask())  # mkdtemp makes it private; the results are not
        result = write(staging)
        _swap_in(staging, folder)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return result


def remove_stale_staging(folder: str | Path) -> list[Path]:
    """Remove the staging folders of ``folder`` left by processes that no longer run.

    Those of a live process (another write of the same folder going on) are kept.

    Returns
    -------
    list of Path
        The folders removed.
    """
    folder = Path(folder)
    removed = []
    for kind in ("partial", "old"):
        for path in folder.parent.glob(f".{folder.name}.{kind}-*-*"):
            pid = path.name[len(f".{folder.name}.{kind}-"):].split("-", 1)[0]
            if path.is_dir() and pid.isdigit() and not _running(int(pid)):
                shutil.rmtree(path, ignore_errors=True)
                removed.append(path)
    return removed


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _swap_in(staging: Path, folder: Path) -> None:
    """Put the complete new folder in place of the old one."""
    if not folder.exists():
        os.replace(staging, folder)
        return
    old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.old-{os.getpid()}-",
                                dir=folder.parent))
    os.replace(folder, old / folder.name)
    os.replace(staging, folder)
    shutil.rmtree(old, ignore_errors=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
