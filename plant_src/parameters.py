"""Default parameters of the flexible-joint plant, each with its unit and source.

This is the one file of plant defaults: the FMU, the build, the master, the
identification and the tests read it.  K, C1, C2, f1 and f2 are the values the paper
identified in section 3.  The paper gives no motor or inertia data (Table A1 only
names them), so the others are representative values of a 24 V maxon RE 25 class
motor and of small mass blocks (docs/model.md lists them with their sources).

It also states the plant's range of validity (:func:`range_problems`): the parameter sets
whose exact step float64 arithmetic cannot carry to its accuracy are refused like impossible
ones, by the FMUs and by every tool, with the same message.

Only the Python standard library is used: this module runs inside the plant FMU.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import NamedTuple

__all__ = ["DEFAULTS", "MAX_RATE", "MAX_SPRING_FREQUENCY", "NON_NEGATIVE", "STRICTLY_POSITIVE",
           "Parameter", "fastest_rate", "joint_one_inertia", "range_problems",
           "spring_frequency", "validate"]


class Parameter(NamedTuple):
    """One plant parameter: default value (SI), unit, meaning and where the value comes from."""

    value: float
    unit: str
    description: str
    source: str


_MOTOR = "representative maxon RE 25 class motor (the paper gives no datasheet values)"
_BLOCKS = "representative small mass block (the paper's CAD values are not given)"
_IDENT = "identified in the paper, section 3"

DEFAULTS: dict[str, Parameter] = {
    "J0": Parameter(1.03e-6, "kg.m2", "Moment of inertia of the DC motor shaft", _MOTOR),
    "Jr": Parameter(1.0e-7, "kg.m2", "Moment of inertia of the harmonic reducer", _MOTOR),
    "J1": Parameter(1.0e-4, "kg.m2", "Moment of inertia of joint I", _BLOCKS),
    "J2": Parameter(2.0e-5, "kg.m2", "Moment of inertia of joint II", _BLOCKS),
    "i_m": Parameter(19.0, "1", "Reduction ratio of the harmonic reducer", _MOTOR),
    "R": Parameter(2.32, "Ohm", "Armature resistance of the DC motor", _MOTOR),
    "L": Parameter(0.24e-3, "H", "Armature inductance of the DC motor", _MOTOR),
    "Ke": Parameter(0.02346, "V.s/rad", "Back EMF constant of the DC motor", _MOTOR),
    "Km": Parameter(0.0234, "N.m/A", "Motor torque constant", _MOTOR),
    "K": Parameter(0.00183, "N.m/rad", "Torsional stiffness of the joint connecting shaft", _IDENT),
    "C1": Parameter(
        1.0e-4, "N.m.s/rad", "Viscous friction coefficient of joint I (connecting shaft)", _IDENT
    ),
    "C2": Parameter(5.65e-6, "N.m.s/rad", "Viscous friction coefficient of joint II", _IDENT),
    "f1": Parameter(0.16813, "N.m", "Coulomb (static) friction torque of joint I", _IDENT),
    "f2": Parameter(0.00142, "N.m", "Coulomb (static) friction torque of joint II", _IDENT),
}

STRICTLY_POSITIVE = ("J0", "Jr", "J1", "J2", "i_m", "R", "L", "Ke", "Km")
"""Parameters that must be > 0: inertias, ratio, resistance, inductance, motor constants."""

NON_NEGATIVE = ("K", "C1", "C2", "f1", "f2")
"""Parameters that must be >= 0: stiffness, viscous and Coulomb friction."""


MAX_SPRING_FREQUENCY = 1e5
"""rad/s: the highest natural frequency of the torsion spring, ``sqrt(K (1/J_I + 1/J2))``.

The spring's torque is ``K (theta1 - theta2)``, and float64 angles resolve that twist only
to about 1e-16 of the angles themselves: their rounding shakes the spring's mode, and the
speeds' error grows with the angle turned, by about 3e-14 of the speed per radian with the
defaults (9.75 rad/s), 1e-12 per radian at 1e3 to 1e4 rad/s and 8e-12 per radian at this
bound (1e-6 after 1e5 rad).  A stiffer spring is, for this model, a rigid joint: at the
bound, with the default inertias (``K = 1.92e5 N.m/rad``), 1 N.m twists it by 5e-6 rad."""

MAX_RATE = 1e100
"""1/s: the fastest rate of eq. (10) (:func:`fastest_rate`).  The exact step squares its
matrix exponential about ``log2(rate * h)`` times and carries the slow modes' increments
scaled by ``2**-squarings``; with this bound and steps up to 1e5 s that scale stays above
1e-106, so slow rates down to 1e-200 1/s remain normal floats.  (A fast mode settled within
the step costs no accuracy below it: an armature of 1e-250 H is exact to 1e-15 at 5 ms.)"""


def joint_one_inertia(p: Mapping[str, float]) -> float:
    """``J i_m**2`` (kg.m2): the inertia of joint I with the motor, on the joint side (eq. 1)."""
    return p["J1"] + (p["J0"] + p["Jr"]) * p["i_m"] * p["i_m"]


def spring_frequency(p: Mapping[str, float]) -> float:
    """The torsion spring's natural frequency ``sqrt(K (1/J_I + 1/J2))`` (rad/s), eqs. (8)-(9).

    The frequency at which joints I and II swing against each other, the motor's damping
    left out: no mode of the plant, friction modes included, turns the spring faster.
    """
    return math.sqrt(p["K"] * (1.0 / joint_one_inertia(p) + 1.0 / p["J2"]))


def fastest_rate(p: Mapping[str, float]) -> float:
    """The fastest rate of eq. (10) (1/s): the largest of ``R/L`` (the armature, eq. 4),
    ``C1/J_I`` and ``C2/J2`` (the viscous terms, eqs. 8-9), the spring's natural frequency
    and ``sqrt(Km Ke i_m**2 / (L J_I))`` (armature and inertia swinging, eqs. 4 and 8).

    Up to a small factor the largest eigenvalue of A, however the units scale its entries.
    """
    j_one = joint_one_inertia(p)
    electromechanical = p["Km"] * p["i_m"] * (p["Ke"] * p["i_m"]) / (p["L"] * j_one)
    rates = (p["R"] / p["L"], p["C1"] / j_one, p["C2"] / p["J2"], spring_frequency(p),
             math.sqrt(electromechanical))
    return math.inf if any(math.isnan(r) for r in rates) else max(rates)


def _coefficients(p: Mapping[str, float]) -> tuple[float, ...]:
    """The entries of A and B of eq. (10), as :func:`~.core.build_model` forms them."""
    j_one = joint_one_inertia(p)
    return (p["K"] / j_one, p["C1"] / j_one, p["Km"] * p["i_m"] / j_one, p["K"] / p["J2"],
            p["C2"] / p["J2"], p["Ke"] * p["i_m"] / p["L"], p["R"] / p["L"], 1.0 / p["L"],
            1.0 / p["J2"], 1.0 / j_one)


def _largest_coefficient(p: Mapping[str, float]) -> float:
    values = _coefficients(p)
    return math.inf if not all(map(math.isfinite, values)) else max(map(abs, values))


class _Bound(NamedTuple):
    """One bound of the range of validity: ``quantity(p) <= limit``."""

    quantity: Callable[[Mapping[str, float]], float]
    limit: float
    names: tuple[str, ...]  # the parameters the quantity depends on
    describe: Callable[[float, float], str]  # (quantity, limit) -> why the set is refused


_INERTIAS = ("J0", "Jr", "J1", "i_m")
_SEE = "docs/model.md, 'Range of validity'"
_BOUNDS = (
    _Bound(_largest_coefficient, 1e300, ("L", "J2", "K", "C1", "C2", "Ke", "Km", "R",
                                         *_INERTIAS),
           lambda q, limit: f"a coefficient of eq. (10) is {q:.3g} (SI), above {limit:.0e}, "
                            "where float64 overflows"),
    _Bound(spring_frequency, MAX_SPRING_FREQUENCY, ("K", "J2", *_INERTIAS),
           lambda q, limit: (
               f"the spring's natural frequency sqrt(K*(1/J_I + 1/J2)), J_I = J1 + "
               f"(J0 + Jr)*i_m**2, is {q:.3g} rad/s, above {limit:.0e} rad/s, where float64 "
               f"angles cannot resolve the spring's twist theta1 - theta2 (a stiffer spring "
               f"is a rigid joint; {_SEE})")),
    _Bound(fastest_rate, MAX_RATE, ("L", "R", "C1", "C2", "J2", "Ke", "Km", "K", *_INERTIAS),
           lambda q, limit: (
               f"the fastest rate of eq. (10) (the largest of R/L, C1/J_I, C2/J2, "
               f"sqrt(Km*Ke*i_m**2/(L*J_I)) and the spring's frequency) is {q:.3g} 1/s, "
               f"above {limit:.0e} 1/s, where the exact step's squarings leave float64's "
               f"range ({_SEE})")),
)


def range_problems(values: Mapping[str, float]) -> list[str]:
    """Return the bounds of the plant's range of validity that a parameter set breaks.

    Parameters
    ----------
    values : mapping
        Parameter name to value (SI); missing ones take their defaults.  Each value must
        already be valid on its own (:func:`validate` checks that first).

    Returns
    -------
    list of str
        One line per broken bound, empty inside the range.  Each line starts with the
        parameter farthest from its default among those the bound depends on, and says
        the value that parameter would need with the others as given.
    """
    p = {name: par.value for name, par in DEFAULTS.items()}
    p.update(values)
    problems = []
    for bound in _BOUNDS:
        q = _evaluate(bound.quantity, p)
        if q <= bound.limit:
            continue
        problems.append(_bound_message(bound, p, q))
        break  # the later bounds assume the earlier ones hold
    return problems


def _evaluate(quantity: Callable[[Mapping[str, float]], float], p: Mapping[str, float]) -> float:
    try:
        q = quantity(p)
    except (OverflowError, ZeroDivisionError):
        return math.inf
    return math.inf if math.isnan(q) else q


def _bound_message(bound: _Bound, p: dict[str, float], q: float) -> str:
    """The line for a broken bound, naming the parameter farthest off its default."""
    def off(name: str) -> float:
        value, default = p[name], DEFAULTS[name].value
        return abs(math.log(value / default)) if value > 0.0 else math.inf

    suspects = sorted((n for n in bound.names if p[n] != DEFAULTS[n].value), key=off,
                      reverse=True)
    why = bound.describe(q, bound.limit)
    for name in suspects:
        edge = _edge(bound, p, name)
        if edge is not None:
            side = "at most" if edge < p[name] else "at least"
            unit = "" if DEFAULTS[name].unit == "1" else f" {DEFAULTS[name].unit}"
            return (f"{name} = {p[name]!r} must be {side} {edge:.3g}{unit} with the other "
                    f"parameters as given: {why}")
    name = suspects[0] if suspects else bound.names[0]
    return f"{name} = {p[name]!r} is outside the plant's range of validity: {why}"


def _edge(bound: _Bound, p: dict[str, float], name: str) -> float | None:
    """The value of ``name`` between its value and its default where the bound is met with
    equality (kept on the side that meets it), or None when its default does not meet it."""
    trial = dict(p)

    def meets(value: float) -> bool:
        trial[name] = value
        return _evaluate(bound.quantity, trial) <= bound.limit

    good, bad = DEFAULTS[name].value, p[name]
    if not meets(good) or bad <= 0.0:
        return None
    lo, hi = math.log(good), math.log(bad)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if meets(math.exp(mid)):
            lo = mid
        else:
            hi = mid
    return math.exp(lo)


def validate(values: dict[str, float]) -> list[str]:
    """Return every problem with a set of plant parameters, one readable line each.

    Parameters
    ----------
    values : dict
        Parameter name to value (SI units), the defaults standing for missing ones.
        Unknown names are reported too.

    Returns
    -------
    list of str
        Empty when the parameters describe a physical plant inside the range of validity
        (:func:`range_problems`); each line starts with the parameter it names.
    """
    problems = [f"unknown plant parameter '{name}'" for name in values if name not in DEFAULTS]
    for name, value in values.items():
        if name not in DEFAULTS:
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            problems.append(f"{name} = {value!r} is not a finite number")
        elif name in STRICTLY_POSITIVE and value <= 0:
            problems.append(f"{name} = {value!r} must be > 0 ({DEFAULTS[name].description})")
        elif name in NON_NEGATIVE and value < 0:
            problems.append(f"{name} = {value!r} must be >= 0 ({DEFAULTS[name].description})")
    return problems or range_problems(values)
