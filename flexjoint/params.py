"""Parameter files: TOML with one table per FMU model name.

Example::

    [FlexibleJointPlant]
    K = 0.00183
    f1 = 0.16813

    [FuzzyPID]
    Kp0 = 0.5

The build, the scenarios, the identification's output and the tuner's output all use this
one format.  The loader keeps every table and refuses a value outside any table;
``flexjoint build --params`` refuses a table that names no FMU (so a fit's report goes into
comments).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path

from flexjoint.errors import UserError

__all__ = ["ParameterSet", "check_parameter_table", "format_toml", "load_parameter_file"]

ParameterSet = dict[str, dict[str, float]]
"""Model name -> parameter name -> value (SI)."""


def read_toml(path: str | Path, what: str) -> dict:
    """Parse a TOML file; raise :class:`UserError` naming the file (a ``what`` file) on failure."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{path}: no such {what} file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read the {what} file ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{path}: not valid TOML ({exc})") from None


def load_parameter_file(path: str | Path) -> ParameterSet:
    """Read a parameter file; raise :class:`UserError` naming the file when it cannot be read.

    A value outside any table (``K = 0.002`` above the first ``[Model]``) is refused: it
    would otherwise be ignored without a word.
    """
    data = read_toml(path, "parameter")
    loose = [f"{path}: {key}: {value!r} is outside any table (write it under [MODEL], e.g. "
             f"[FlexibleJointPlant])" for key, value in data.items() if not isinstance(value, dict)]
    if loose:
        raise UserError("; ".join(loose))
    return data


def check_parameter_table(
    source: str,
    model_name: str,
    table: Mapping[str, object],
    known: Mapping[str, float],
    validate: Callable[[dict[str, float]], list[str]] | None = None,
) -> dict[str, float]:
    """Check one model's table against its known parameters; return the values as floats.

    Parameters
    ----------
    source : str
        The file name, for messages.
    model_name : str
        The table's name (an FMU model name).
    table : mapping
        Parameter name to value as read.
    known : mapping
        The model's parameters and their defaults.
    validate : callable, optional
        Physical checks on the merged parameter set, returning a list of problems.

    Raises
    ------
    UserError
        One line naming, for every problem, the file, the key ``[model].name`` and what is
        wrong.
    """
    values: dict[str, float] = {}
    problems = []
    for key, value in table.items():
        where = f"{source}: [{model_name}].{key}"
        if key not in known:
            problems.append(f"{where}: unknown parameter (known: {', '.join(sorted(known))})")
        elif isinstance(value, bool) or not isinstance(value, (int, float)):
            problems.append(f"{where}: {value!r} is not a number")
        elif not math.isfinite(value):
            problems.append(f"{where}: {value!r} is not finite")
        else:
            values[key] = float(value)
    if validate is not None and not problems:
        for problem in validate({**known, **values}):
            key = problem.split(" ", 1)[0]
            problems.append(f"{source}: [{model_name}].{key}: {problem}")
    if problems:
        raise UserError("; ".join(problems))  # every problem at once, each naming its key
    return values


def format_toml(tables: Mapping[str, Mapping[str, object]], header: str = "") -> str:
    """Write tables of numbers and strings as TOML text (the subset this project uses)."""
    lines = [f"# {line}" for line in header.splitlines()]
    for name, table in tables.items():
        lines.append(f"\n[{name}]")
        for key, value in table.items():
            if isinstance(value, str):
                lines.append(f"{key} = {value!r}".replace("'", '"'))
            elif isinstance(value, bool):
                lines.append(f"{key} = {str(value).lower()}")
            else:
                lines.append(f"{key} = {float(value)!r}")
    return "\n".join(lines).lstrip("\n") + "\n"
