"""Independent references for the plant: eqs. (1)-(10) written again, solved two other ways.

* :func:`linear_reference`: the linear plant (``f1 = f2 = 0``) by ``mpmath.expm`` of the
  augmented matrix ``[[A, B], [0, 0]] h`` in extended precision (enough digits for the
  stiffness of the set), iterated in that precision;
* :func:`friction_reference`: the plant with Coulomb friction and stiction by scipy's
  ``solve_ivp`` (DOP853, or Radau where the stretch is stiff, at tight tolerances) with the
  stick-slip events as terminal events, the friction mode switched at each.

Neither uses the plant core: only its parameter defaults, and the equations as the model page
states them (eq. 1: ``J = J1/i_m**2 + J0 + Jr``; eq. 4: ``L di/dt = e_a - R i - Ke i_m w1``;
eq. 8 with the C1 term ``C1 w1 / (J i_m**2)``; eq. 9).  Both return the state at the end of
every step, one row per step, columns ``theta1, omega1, theta2, omega2, i_d``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import mpmath as mp
import numpy as np
from flexjoint.fmu.plant.parameters import DEFAULTS
from scipy.integrate import solve_ivp

__all__ = [
    "digits",
    "finite",
    "friction_reference",
    "linear_reference",
    "log_uniform_set",
    "parameters",
    "relative_errors",
    "stick_slip_inputs",
    "voltage_step",
]

EPS = 2.0**-52


def parameters(overrides: Mapping[str, float] | None = None) -> dict[str, float]:
    """All fourteen parameters: the defaults, updated by ``overrides``."""
    p = {name: par.value for name, par in DEFAULTS.items()}
    p.update(overrides or {})
    return p


def _joint_one(p: Mapping[str, object]):
    """``J i_m**2`` (eq. 1 times i_m**2), in the arithmetic of the values given."""
    return (p["J1"] / p["i_m"] ** 2 + p["J0"] + p["Jr"]) * p["i_m"] ** 2


def _augmented(p: Mapping[str, object], zero, one):
    """Rows of ``[A | B]`` for ``z = [x, e_a, tau_d2]`` (eqs. 4, 8, 9), as nested lists."""
    j1, j2, ell = _joint_one(p), p["J2"], p["L"]
    k, i_m = p["K"], p["i_m"]
    return [
        [zero, one, zero, zero, zero, zero, zero],
        [-k / j1, -p["C1"] / j1, k / j1, zero, p["Km"] * i_m / j1, zero, zero],
        [zero, zero, zero, one, zero, zero, zero],
        [k / j2, zero, -k / j2, -p["C2"] / j2, zero, zero, one / j2],
        [zero, -p["Ke"] * i_m / ell, zero, zero, -p["R"] / ell, one / ell, zero],
    ]


def linear_reference(p: Mapping[str, float], e_a: Sequence[float], tau_d2: Sequence[float],
                     h: float) -> np.ndarray:
    """The linear plant from rest, inputs held over each step of ``h`` s, in mpmath.

    Parameters
    ----------
    p : mapping
        All parameters (``f1``, ``f2`` are ignored: the linear system of eq. 10).
    e_a, tau_d2 : sequence of float
        The inputs held over each step.
    h : float
        The step (s).

    Returns
    -------
    ndarray, shape (len(e_a), 5)
        The state at the end of each step, rounded to float64.
    """
    rows = _augmented({n: mp.mpf(v) for n, v in p.items()}, mp.mpf(0), mp.mpf(1))
    norm = max(sum(abs(rows[i][j]) for i in range(5)) for j in range(7)) * abs(mp.mpf(h))
    digits = 30 + 2 * max(1, int(mp.log10(norm + 1)))  # the slow modes' digits survive
    with mp.workdps(digits):
        q = {n: mp.mpf(v) for n, v in p.items()}
        rows = _augmented(q, mp.mpf(0), mp.mpf(1))
        m = mp.zeros(7, 7)
        for i in range(5):
            for j in range(7):
                m[i, j] = rows[i][j] * mp.mpf(h)
        step = mp.expm(m)
        z = mp.matrix(7, 1)
        out = np.empty((len(e_a), 5))
        for k, (u, tau) in enumerate(zip(e_a, tau_d2)):
            z[5], z[6] = mp.mpf(u), mp.mpf(tau)
            z = step * z
            out[k] = [float(z[i]) for i in range(5)]
    return out


def relative_errors(x: np.ndarray, ref: np.ndarray, p: Mapping[str, float],
                    e_a: Sequence[float]) -> np.ndarray:
    """Per state, the largest error over the run relative to the state's largest magnitude.

    The armature current is the difference of two voltages over ``R`` (eq. 4:
    ``(e_a - Ke i_m w1)/R`` once it settles), so float64 resolves it only to a few units in
    the last place of those voltages: its error counts against the larger of its own
    magnitude and that resolution, ``16 eps (|e_a| + Ke i_m |w1|) / R`` (the model page states
    it).  Every other state counts against its magnitude alone.
    """
    scale = np.max(np.abs(ref), axis=0)
    voltages = np.abs(np.asarray(e_a, dtype=float)) + p["Ke"] * p["i_m"] * np.abs(ref[:, 1])
    resolution = 16 * EPS * float(np.max(voltages)) / p["R"]
    scale[4] = max(scale[4], resolution / 1e-6)
    with np.errstate(invalid="ignore", divide="ignore"):
        errors = np.max(np.abs(x - ref), axis=0) / scale
    return np.where(scale > 0, errors, np.max(np.abs(x - ref), axis=0))


# --- the plant with friction: event-driven -------------------------------------------------

def _torques(p: Mapping[str, float], x: np.ndarray, tau: float) -> tuple[float, float]:
    """The torques on joints I and II other than Coulomb friction (eqs. 6-9)."""
    spring = p["K"] * (x[0] - x[2])
    return (p["Km"] * p["i_m"] * x[4] - spring - p["C1"] * x[1],
            spring - p["C2"] * x[3] + tau)


def _rhs_matrix(p: Mapping[str, float], modes: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """``A`` and the affine term's input matrix of one friction mode (0: stuck)."""
    a = np.array(_augmented(p, 0.0, 1.0), dtype=float)
    for j, mode in enumerate(modes):
        if mode == 0:
            a[2 * j, :] = 0.0
            a[2 * j + 1, :] = 0.0
    return a[:, :5], a[:, 5:]


def _decide(p: Mapping[str, float], x: np.ndarray, tau: float, modes: list[int]) -> list[int]:
    """Friction modes at a state: a moving joint slides its way; one at rest sticks unless
    the torque on it exceeds its friction, then it slides the torque's way."""
    torques = _torques(p, x, tau)
    new = []
    for j in (0, 1):
        f, omega = (p["f1"], p["f2"])[j], x[2 * j + 1]
        if f <= 0.0:
            new.append(1)
        elif omega != 0.0:
            new.append(1 if omega > 0 else -1)
        else:
            new.append(0 if abs(torques[j]) <= f else (1 if torques[j] > 0 else -1))
    return new


def friction_reference(p: Mapping[str, float], e_a: Sequence[float], tau_d2: Sequence[float],
                       h: float, rtol: float = 1e-12) -> tuple[np.ndarray, int]:
    """The plant with stick-slip friction from rest, by ``solve_ivp`` with terminal events.

    In each friction mode the equations are linear; an event ends the integration where a
    sliding joint's speed reaches 0 (it stops: stuck if the torque on it is within its
    friction, else it slides on the other way) or where the torque on a stuck joint reaches
    its friction (it breaks away the torque's way).  Steps with the same inputs are
    integrated as one stretch, sampled at each step's end.

    Returns
    -------
    states : ndarray, shape (len(e_a), 5)
        The state at the end of each step.
    events : int
        How many mode changes the run had.
    """
    top = max(abs(v) for v in e_a) or 1.0
    speed = top / (p["Ke"] * p["i_m"])
    duration = h * len(e_a)
    atol = 1e-3 * rtol * np.array([speed * duration, speed, speed * duration, speed, top / p["R"]])
    x = np.zeros(5)
    modes = [0 if f > 0 else 1 for f in (p["f1"], p["f2"])]
    out = np.empty((len(e_a), 5))
    events = 0
    k = 0
    while k < len(e_a):
        u, tau = e_a[k], tau_d2[k]
        last = k
        while last + 1 < len(e_a) and (e_a[last + 1], tau_d2[last + 1]) == (u, tau):
            last += 1
        ends = [(j + 1) * h for j in range(k, last + 1)]
        t, done = k * h, k
        modes = _decide(p, x, tau, modes)
        while done <= last:
            a, b = _rhs_matrix(p, modes)
            constant = b @ np.array([u, tau])
            constant[1] -= p["f1"] * modes[0] / _joint_one(p) if p["f1"] > 0 else 0.0
            constant[3] -= p["f2"] * modes[1] / p["J2"] if p["f2"] > 0 else 0.0
            guards = _guards(p, modes, tau)
            sample = [te for te in ends[done - k:] if te > t]
            stiff = float(np.max(np.abs(np.linalg.eigvals(a)))) * (ends[-1] - t) > 50.0
            solver = {"method": "Radau", "jac": lambda _t, _y, a=a: a} if stiff else {
                "method": "DOP853"}
            sol = solve_ivp(lambda _t, y, a=a, c=constant: a @ y + c, (t, ends[-1]), x,
                            rtol=rtol, atol=atol, t_eval=sample, events=guards or None,
                            **solver)
            samples = np.asarray(sol.y, dtype=float).reshape(5, -1)
            for j in (0, 1):
                if modes[j] == 0:  # held exactly (the solver's algebra leaves 1e-31 or so)
                    samples[2 * j], samples[2 * j + 1] = x[2 * j], 0.0
            for column in samples.T:
                out[done] = column
                done += 1
            if sol.status != 1:
                x = out[last]
                break
            hit = next(i for i, te in enumerate(sol.t_events) if len(te))
            t, x = float(sol.t_events[hit][0]), np.array(sol.y_events[hit][0])
            j = guards[hit].joint
            events += 1
            if modes[j] != 0:  # it stopped: stick, or slide on the other way
                x[2 * j + 1] = 0.0
                modes = _decide(p, x, tau, modes)
            else:  # it breaks away, the torque's way
                modes[j] = 1 if _torques(p, x, tau)[j] > 0 else -1
            if done <= last and ends[done - k] - t <= 1e-15 * max(1.0, t):
                out[done] = x  # an event at a step's end
                done += 1
        x = out[last].copy()
        k = last + 1
    return out, events


class _Guard:
    """A terminal event of ``solve_ivp``: a sliding joint stops, or a stuck one breaks away."""

    terminal = True

    def __init__(self, fn, joint: int, direction: float) -> None:
        self.fn, self.joint, self.direction = fn, joint, direction

    def __call__(self, t: float, y: np.ndarray) -> float:
        return self.fn(y)


def _guards(p: Mapping[str, float], modes: Sequence[int], tau: float) -> list[_Guard]:
    guards = []
    for j, f in enumerate((p["f1"], p["f2"])):
        if f <= 0.0:
            continue
        if modes[j] != 0:
            sign = float(modes[j])
            guards.append(_Guard(lambda y, j=j, s=sign: s * y[2 * j + 1], j, -1.0))
        else:
            guards.append(_Guard(lambda y, j=j, f=f: abs(_torques(p, y, tau)[j]) - f, j, 1.0))
    return guards


def voltage_step(steps: int, voltage: float) -> tuple[list[float], list[float]]:
    """A constant voltage from rest, no disturbance (the open-loop test of 22 V)."""
    return [voltage] * steps, [0.0] * steps


def stick_slip_inputs(p: Mapping[str, float], steps: int) -> tuple[list[float], list[float]]:
    """Inputs that make both joints stick and slip, whatever the parameters.

    In voltage units of the breakaway voltage ``f1 R / (Km i_m)`` (and torque units of
    ``f2``): 3x breakaway over the first third (both joints break away), 0.4x over the
    second (they slow down and stick), -3x over the last (they reverse); a disturbance of
    2 ``f2`` against joint II from the middle of the second third.
    """
    breakaway = p["f1"] * p["R"] / (p["Km"] * p["i_m"])
    third = steps // 3
    volts = [3.0 * breakaway] * third + [0.4 * breakaway] * third
    volts += [-3.0 * breakaway] * (steps - 2 * third)
    taus = [0.0] * (third + third // 2) + [-2.0 * p["f2"]] * (steps - third - third // 2)
    return volts, taus


def log_uniform_set(rng: np.random.Generator, names: Sequence[str], most: int,
                    decades: float) -> dict[str, float]:
    """A few of ``names`` (1 to ``most``), each its default times 10**U(-decades, decades)."""
    count = int(rng.integers(1, most + 1))
    chosen = rng.choice(list(names), size=count, replace=False)
    return {str(n): DEFAULTS[str(n)].value * 10.0 ** rng.uniform(-decades, decades)
            for n in chosen}


def finite(values: np.ndarray) -> bool:
    """Every value finite."""
    return bool(np.all(np.isfinite(values)))


def digits(x: float) -> int:
    """Decimal digits of a magnitude (for messages)."""
    return math.floor(math.log10(abs(x))) if x else 0
