"""Crash-safe outputs: write under a temporary name, then rename; never over the user's files.

A reader sees either the complete previous file or the complete new one, never a truncated
one; a failed write leaves nothing behind.  Every command that writes a folder does it
through :func:`write_folder_atomically`, which marks the folder as the tool's own and
refuses one that holds anything else.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from flexjoint.errors import UserError

__all__ = ["MARKER", "check_output_folder", "remove_stale_staging", "write_atomically",
           "write_folder_atomically", "write_text_atomically"]

T = TypeVar("T")

MARKER = ".flexjoint-outputs.json"
"""The file in an output folder that lists what the tool wrote there (its own outputs)."""
_INNER_STAGING = ".flexjoint.partial-"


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


def write_folder_atomically(folder: str | Path, write: Callable[[Path], T], *,
                            overwrite: bool = False) -> T:
    """Call ``write(staging)`` on a staging folder, then put what it wrote into ``folder``.

    The folder is the tool's own when it is new, empty, or holds only what an earlier write
    listed in its marker file (:data:`MARKER`).  An own folder is replaced whole by one
    rename, so a reader sees the complete previous folder, the complete new one, or (with no
    previous one) nothing, and no old output survives in it.  A folder that holds anything
    else (a file of the user's) is refused, unless ``overwrite``.  Where the folder cannot be
    replaced whole (it holds the user's files, or it is the current folder), each new file is
    renamed into place, the outputs of the earlier write that are not written again are
    removed, the marker is written last, and nothing else is touched.  A file the tool did
    not write is never replaced or deleted, with ``overwrite`` or without.  A failed or
    interrupted write removes its staging folder; one left by a killed process has a
    dot-prefixed name holding its PID, and the next write of the folder removes it
    (:func:`remove_stale_staging`).

    Parameters
    ----------
    folder : path-like
        The folder to produce; its parent is created when missing.
    write : callable
        Writes every file into the folder it is given; its result is returned.
    overwrite : bool
        Write beside files the tool did not write (never over them).

    Returns
    -------
    object
        What ``write`` returned.

    Raises
    ------
    UserError
        ``folder`` holds files the tool did not write (and ``overwrite`` is off), or the
        write would replace one of them; nothing is written.
    """
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_staging(folder)
    check_output_folder(folder, overwrite)
    previous = _own_outputs(folder)
    foreign = _foreign_files(folder, previous)
    beside = not (foreign or _is_current_folder(folder))
    staging = _staging_folder(folder, beside)
    try:
        result = write(staging)
        written = _files_below(staging)
        clash = sorted(set(written) & set(foreign))
        if clash:
            raise UserError(f"{folder}: the write would replace files flexjoint did not write "
                            f"({_listing(clash)}); write to a new folder")
        (staging / MARKER).write_text(json.dumps({"files": written}, indent=1) + "\n")
        if beside:
            _swap_in(staging, folder)
        else:
            _move_in(staging, folder, written, previous)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return result


def check_output_folder(folder: str | Path, overwrite: bool = False) -> None:
    """Refuse an output folder that holds files the tool did not write (unless ``overwrite``).

    The check :func:`write_folder_atomically` makes, for a command to make it before it
    runs: a new folder, an empty one and the tool's own pass.

    Raises
    ------
    UserError
        Naming the folder and the files in it that the tool did not write.
    """
    folder = Path(folder)
    if overwrite or (not folder.exists() and not folder.is_symlink()):
        return
    if not folder.is_dir():
        raise UserError(f"{folder}: not a folder; name a folder to write the outputs into")
    foreign = _foreign_files(folder, _own_outputs(folder))
    if foreign:
        raise UserError(f"{folder}: the folder holds files flexjoint did not write "
                        f"({_listing(foreign)}); write to a new folder, or allow writing "
                        "beside them (--overwrite)")


def _own_outputs(folder: Path) -> list[str]:
    """The files an earlier write listed in the folder's marker (empty without one)."""
    try:
        listed = json.loads((folder / MARKER).read_text(encoding="utf-8"))["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return []
    return [name for name in listed if isinstance(name, str)]


def _foreign_files(folder: Path, own: list[str]) -> list[str]:
    """The files below ``folder`` that no earlier write of the tool listed as its own."""
    if not folder.is_dir():
        return []
    allowed = {*own, MARKER}
    return [name for name in _files_below(folder) if name not in allowed]


def _files_below(folder: Path) -> list[str]:
    """Every file below ``folder`` (paths relative to it), staging folders left out."""
    found = []
    for path in sorted(folder.rglob("*")):
        relative = path.relative_to(folder)
        if relative.parts[0].startswith(_INNER_STAGING) or not (path.is_file() or
                                                                 path.is_symlink()):
            continue
        found.append(relative.as_posix())
    return found


def _listing(names: list[str], shown: int = 5) -> str:
    more = f", and {len(names) - shown} more" if len(names) > shown else ""
    return ", ".join(names[:shown]) + more


def _is_current_folder(folder: Path) -> bool:
    try:
        return folder.exists() and os.path.samefile(folder, Path.cwd())
    except OSError:
        return False


def _staging_folder(folder: Path, beside: bool) -> Path:
    """A new staging folder: beside ``folder`` (to be swapped in whole) or inside it."""
    if beside:
        staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}.partial-{os.getpid()}-",
                                        dir=folder.parent))
    else:
        staging = Path(tempfile.mkdtemp(prefix=f"{_INNER_STAGING}{os.getpid()}-", dir=folder))
    staging.chmod(0o777 & ~_umask())  # mkdtemp makes it private; the results are not
    return staging


def _move_in(staging: Path, folder: Path, written: list[str], previous: list[str]) -> None:
    """Rename each new file into ``folder``, drop the earlier outputs not written again, and
    write the marker last; remove the staging folder."""
    for name in written:
        target = folder / name
        target.parent.mkdir(parents=True, exist_ok=True)
        os.replace(staging / name, target)
    for name in set(previous) - set(written):
        (folder / name).unlink(missing_ok=True)
    os.replace(staging / MARKER, folder / MARKER)
    shutil.rmtree(staging, ignore_errors=True)


def remove_stale_staging(folder: str | Path) -> list[Path]:
    """Remove the staging folders of ``folder`` left by processes that no longer run.

    Those of a live process (another write of the same folder going on) are kept.

    Returns
    -------
    list of Path
        The folders removed.
    """
    folder = Path(folder)
    candidates = [(path, f".{folder.name}.{kind}-") for kind in ("partial", "old")
                  for path in folder.parent.glob(f".{folder.name}.{kind}-*-*")]
    if folder.is_dir():
        candidates += [(path, _INNER_STAGING) for path in folder.glob(f"{_INNER_STAGING}*-*")]
    removed = []
    for path, prefix in candidates:
        pid = path.name[len(prefix):].split("-", 1)[0]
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
