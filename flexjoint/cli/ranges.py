"""The command line's text forms of a parameter range (``--vary``) and a spec (``--spec``).

They only read the text; what a range or a spec may be is checked by
:class:`~flexjoint.studies.sweep.Variation` and :class:`~flexjoint.studies.sweep.Spec`.
"""

from __future__ import annotations

import re

from flexjoint.errors import UserError
from flexjoint.studies.sweep import Spec, Variation

__all__ = ["parse_spec", "parse_vary"]

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_VARY = re.compile(rf"^\s*([A-Za-z_][\w]*\.[\w.\[\]]+)\s*=\s*(abs:)?({_NUMBER}):({_NUMBER})\s*$")
_VALUES = re.compile(
    rf"^\s*([A-Za-z_][\w]*\.[\w.\[\]]+)\s*=\s*(abs:)?({_NUMBER}(?:\s*,\s*{_NUMBER})*)\s*$")
_SPEC = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(<=|>=|<|>)\s*(\S+)\s*$")


def parse_vary(text: str) -> Variation:
    """Read ``--vary NAME=LOW:HIGH`` (factors) or ``NAME=abs:LOW:HIGH`` (SI values), or a list
    of values instead of the range (``NAME=abs:1,2,4``: only these are drawn).

    Raises
    ------
    UserError
        A malformed range, ``LOW > HIGH``, or a factor that is not positive.
    """
    match = _VARY.match(text)
    listed = None if match else _VALUES.match(text)
    if not match and not listed:
        raise UserError(f"--vary {text}: expected INSTANCE.VARIABLE=LOW:HIGH (factors of the "
                        "nominal value), INSTANCE.VARIABLE=abs:LOW:HIGH (SI values) or a list "
                        "of values, INSTANCE.VARIABLE=abs:V1,V2,..., e.g. plant.K=0.7:1.3")
    try:
        if listed:
            values = [float(v) for v in listed.group(3).split(",")]
            return Variation.listed(listed.group(1), values, relative=not listed.group(2))
        name, absolute, low, high = match.group(1), match.group(2), *map(float,
                                                                       match.group(3, 4))
        return Variation(name, low, high, relative=not absolute)
    except UserError as exc:
        raise UserError(f"--vary {exc}") from None


def parse_spec(text: str) -> Spec:
    """Read ``--spec METRIC<=BOUND`` (or ``>=``, ``<``, ``>``).

    Raises
    ------
    UserError
        A malformed requirement, an unknown metric or a bound that is not a finite number.
    """
    match = _SPEC.match(text)
    if not match:
        raise UserError(f"--spec {text}: expected METRIC<=BOUND (or >=, <, >), "
                        "e.g. settling_time_s<=0.5")
    metric, op, bound = match.groups()
    try:
        value = float(bound)
    except ValueError:
        raise UserError(f"--spec {text}: the bound '{bound}' is not a number") from None
    try:
        return Spec(metric, op, value)
    except UserError as exc:
        raise UserError(f"--spec {exc}") from None
