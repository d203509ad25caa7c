"""Equations and integrator of the flexible-joint plant (the paper's eqs. 1-10).

State ``x = [theta1, omega1, theta2, omega2, i_d]`` (eq. 10), SI units.  Joint I is
written on the joint side of the reducer (``omega0 = i_m * omega1``, eq. 3):

* eq. (1):  ``J = J1 / i_m**2 + J0 + Jr``, the inertia seen by the motor shaft;
* eq. (4):  ``L di/dt = e_a - R i - Ke i_m omega1``;
* eqs. (5)-(8): ``J i_m**2 domega1/dt = Km i_m i - K (theta1 - theta2) - C1 omega1 + F1``;
* eq. (9):  ``J2 domega2/dt = K (theta1 - theta2) - C2 omega2 + tau_d2 + F2``.

Deviation from the paper, on purpose (docs/model.md): eq. (8) and matrix A write the viscous
term of joint I as ``C1 omega1 / (J i_m)``; substituting eq. (7) into eq. (5) gives
``C1 omega1 / (J i_m**2)``, which is dimensionally consistent and used here.

``F1``, ``F2`` are Coulomb friction with stiction (the paper's ``f1``, ``f2``): ``-f sign(omega)``
while a joint slides; while it sticks the friction balances the applied torque up to ``f``.
With ``f1 = f2 = 0`` the plant is exactly the linear system of eq. (10).

Integration is exact: over an interval where the inputs are held (zero-order hold) and no
joint changes its friction mode, the solution is ``x(t) = Phi(t) x0 + Gamma(t) u`` with
``[[Phi, Gamma], [0, I]] = expm([[A, B], [0, 0]] t)``, cached per (stuck pattern, step size),
balanced where the units spread the matrix (:mod:`.expm`).  Mode changes (a joint stopping,
breaking away or reversing) are located inside the step by root finding (Illinois) on the
exact solution, so the trajectory does not depend on the communication step; a step longer
than a period of the plant's fastest swing (:func:`fastest_swing`) is taken in pieces of at
most one, so that the scan for them resolves the swing.  A step whose result is not finite is
discarded, the state left as it was (:meth:`PlantIntegrator.step`).  The parameter sets for
which all this holds in float64 are the range of validity (``parameters.range_problems``).

Only numpy is used: this module runs inside the plant FMU.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .expm import PLAIN_SPREAD, PLAIN_SQUARINGS, balance, expm, scaling_range, squarings
from .parameters import DEFAULTS, joint_one_inertia, spring_frequency

__all__ = [
    "STATE_NAMES",
    "PlantIntegrator",
    "PlantModel",
    "active_guard",
    "build_model",
    "fastest_swing",
    "guard_series",
    "guard_values",
    "illinois_estimate",
    "illinois_update",
    "steady_state_voltage",
]

STATE_NAMES = ("theta1", "omega1", "theta2", "omega2", "i_d")
_OMEGA = (1, 3)  # index of omega1, omega2 in x
_THETA = (0, 2)
_MAX_EVENTS_PER_STEP = 32  # bounds the work of a step; real runs see a handful per run
_SCAN_POINTS = 8  # sub-samples used to find the first mode change inside a step
_MAX_PIECES = 1_000_000  # most pieces of one step (see PlantIntegrator.max_step)
_BISECTIONS = 60  # most root-finding iterations per event
_ROOT_TOL = 1e-15  # s: width of the bracket around an event time
_NUDGES = 2  # most estimates per bracket moved just inside an end the secant rounds onto
_SAME_STEP = 1e-12  # step sizes this close (relative) share one cached discretisation
_SERIES_TERMS = 44  # terms of the guards' Taylor series over half a scan interval
_SERIES_REACH = 6.0  # largest ||A||_1 times the interval it serves: the last term's bound
# 6**44 / 44! is 6e-21, the largest 6**6 / 6! = 65 (the rounding it carries, in ulps)
_SCALINGS: dict[bytes, tuple[np.ndarray, bool]] = {}  # balancings by matrix, across plants

# Rows of the step matrix (:meth:`PlantIntegrator._step_matrix`), each applied to ``z``; a
# block for joints I, II starts at each offset.  Rows 0-8 are ``z`` at the end of the step.
_RATE_0 = 9  # omega' at the start
_TORQUE_END = 11  # torque at the end
_TORQUE_RATE_0 = 13  # torque' at the start
_RATE_END = 15  # omega' at the end
_TORQUE_RATE_END = 17  # torque' at the end
_TORQUE_0 = 19  # torque at the start
_OMEGA_0 = 21  # omega at the start


@dataclass(frozen=True)
class PlantModel:
    """The plant's matrices and friction data, derived once from its parameters.

    Attributes
    ----------
    params : dict
        The parameters (SI), defaults filled in.
    a : ndarray (5, 5)
        State matrix of eq. (10), C1 term as ``-C1 / (J i_m**2)``.
    b : ndarray (5, 4)
        Input matrix for ``u = [e_a, tau_d2, F1, F2]`` (F: signed friction torques).
    torque : ndarray (2, 5)
        Rows giving the non-friction torque on each joint, ``torque @ x`` (+ tau_d2 on joint II).
    friction : tuple of float
        ``(f1, f2)``.
    """

    params: dict[str, float]
    a: np.ndarray
    b: np.ndarray
    torque: np.ndarray
    friction: tuple[float, float]


def build_model(params: Mapping[str, float] | None = None) -> PlantModel:
    """Derive the matrices of eq. (10) from plant parameters (defaults for missing ones).

    The caller checks the values first (``parameters.validate``); this function assumes
    a physical parameter set.
    """
    p = {name: par.value for name, par in DEFAULTS.items()}
    p.update(params or {})
    i_m, k = p["i_m"], p["K"]
    j_motor = p["J1"] / i_m**2 + p["J0"] + p["Jr"]  # eq. (1)
    j_joint1 = j_motor * i_m**2  # joint I inertia seen on the joint side of the reducer
    j2, ell = p["J2"], p["L"]
    a = np.array([
        [0.0, 1.0, 0.0, 0.0, 0.0],
        [-k / j_joint1, -p["C1"] / j_joint1, k / j_joint1, 0.0, p["Km"] * i_m / j_joint1],
        [0.0, 0.0, 0.0, 1.0, 0.0],
        [k / j2, 0.0, -k / j2, -p["C2"] / j2, 0.0],
        [0.0, -p["Ke"] * i_m / ell, 0.0, 0.0, -p["R"] / ell],
    ])  # eqs. (4), (8) with the C1 correction, (9)
    b = np.zeros((5, 4))
    b[4, 0] = 1.0 / ell  # e_a, eq. (4)
    b[3, 1] = 1.0 / j2  # tau_d2, eq. (9)
    b[1, 2] = 1.0 / j_joint1  # F1, eq. (8)
    b[3, 3] = 1.0 / j2  # F2, eq. (9)
    torque = np.array([
        [-k, -p["C1"], k, 0.0, p["Km"] * i_m],  # joint I: drive - spring - viscous, eqs. (6)-(7)
        [k, 0.0, -k, -p["C2"], 0.0],  # joint II: spring - viscous (+ tau_d2), eq. (9)
    ])
    return PlantModel(dict(p), a, b, torque, (p["f1"], p["f2"]))


def fastest_swing(params: Mapping[str, float]) -> float:
    """The fastest frequency (rad/s) at which the plant's state swings, friction aside.

    The larger of the spring's natural frequency (eqs. 8-9) and, when they are underdamped,
    the frequency at which armature current and joint I swing against each other through
    the back EMF (eqs. 4 and 8: ``w**2 = Km Ke i_m**2 / (L J_I)`` against the damping
    ``(R/L + C1/J_I) / 2``).  A guard of the stick-slip (a joint's speed) can cross zero about
    twice per period of this swing, so the event scan needs several points per period.

    Parameters
    ----------
    params : mapping
        Plant parameters (SI), all of them.

    Returns
    -------
    float
    """
    p = params
    j_one = joint_one_inertia(p)
    natural = p["Km"] * p["Ke"] * p["i_m"] * p["i_m"] / (p["L"] * j_one)
    damping = 0.5 * (p["R"] / p["L"] + p["C1"] / j_one)
    armature = math.sqrt(natural - damping * damping) if natural > damping * damping else 0.0
    return max(spring_frequency(p), armature)


def steady_state_voltage(params: Mapping[str, float] | None, omega: float,
                         tau_d2: float = 0.0) -> float:
    """Constant ``e_a`` at which both joints slide at ``omega`` (rad/s) in steady state.

    In steady sliding ``omega1 = omega2 = omega``, ``di/dt = 0`` (eq. 4) and the torques of
    eqs. (8)-(9) balance: ``Km i_m i = (C1 + C2) omega + f1 + f2 - tau_d2`` (friction
    opposing ``omega > 0``), ``i = (e_a - Ke i_m omega) / R``.
    """
    p = build_model(params).params
    sign = 1.0 if omega >= 0 else -1.0
    load = (p["C1"] + p["C2"]) * omega + sign * (p["f1"] + p["f2"]) - tau_d2
    current = load / (p["Km"] * p["i_m"])
    return p["R"] * current + p["Ke"] * p["i_m"] * omega


def illinois_estimate(lo: float, hi: float, g_lo: float, g_hi: float,
                      may_nudge: bool = True) -> tuple[float, bool]:
    """The next estimate of a guard crossing in ``[lo, hi]`` (guard values ``g_lo``,
    ``g_hi`` at the ends), and whether it is a nudge.

    The secant's root, kept half of ``_ROOT_TOL`` inside the bracket.  A secant root that
    rounds onto an end (the end's guard within rounding of zero: the end sits at the
    crossing) is a nudge, with ``may_nudge``: half of ``_ROOT_TOL`` inside that end, which
    closes the bracket.  Otherwise, and where the secant has no root (equal or non-finite
    guard values), the midpoint.
    """
    width = hi - lo
    margin = 0.5 * _ROOT_TOL
    c = hi - g_hi * width / (g_hi - g_lo) if g_hi != g_lo else math.nan
    if lo < c < hi:
        if c < lo + margin:
            c = lo + margin
        elif c > hi - margin:
            c = hi - margin
        return c, False
    if may_nudge and c <= lo:
        return lo + margin, True
    if may_nudge and c >= hi:
        return hi - margin, True
    return lo + 0.5 * width, False


def active_guard(g_hi: list[float]) -> int:
    """The joint whose guard the root finding follows: the lower at the crossed end (joint
    I on a tie), the one that crossed there."""
    return 0 if g_hi[0] <= g_hi[1] else 1


def illinois_update(lo: float, hi: float, g_lo: list[float], g_hi: list[float], side: int,
                    c: float, g: list[float], crossed: bool, active: int
                    ) -> tuple[float, float, list[float], list[float], int]:
    """The bracket after trying ``c`` (the joints' guard values ``g``, ``active`` the one
    the estimate followed): a crossed estimate is the new ``hi``, any other the new ``lo``;
    the active guard's value at an end that stays twice in a row is halved (Illinois).
    ``side`` is -1 or 1 for the end that moved last, 0 at first."""
    if crossed:
        if side == -1:
            g_lo = list(g_lo)
            g_lo[active] *= 0.5
        return lo, c, g_lo, g, -1
    if side == 1:
        g_hi = list(g_hi)
        g_hi[active] *= 0.5
    return c, hi, g, g_hi, 1


def guard_series(ab: np.ndarray, torque_z: np.ndarray, span: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The Taylor series of the guards' signals over ``span`` seconds, for a stack of modes.

    In a mode with ``[A | B]`` (inputs held), ``z(s) = expm(M s) z(0)``, ``M = [[A, B], [0,
    0]]``; the speeds and torques (``R z``, rows ``omega1, omega2, torque1, torque2``) are
    ``sum_k u**k R (M span)**k / k! z(0)`` at ``s = u span``.  The root finding of an event
    evaluates that sum instead of an exponential per iteration (:func:`guard_values`); it
    converges for ``u`` in ``[0, 1]`` to float64's precision when ``||A||_1 span`` is at
    most ``_SERIES_REACH`` (the last term's bound is then ``6**44 / 44!``, 6e-21).

    Parameters
    ----------
    ab : ndarray (L, 5, 9)
        Each mode's ``[A | B]`` (a stuck joint's rows zero).
    torque_z : ndarray (L, 2, 9)
        The rows giving the torques on the joints from ``z``.
    span : float
        The interval the series serves, s.

    Returns
    -------
    tuple
        The terms (L, 4 * _SERIES_TERMS, 9), row ``j * _SERIES_TERMS + k`` the ``k``-th of
        signal ``j`` (applied to ``z(0)``: each signal's coefficients, contiguous), and
        whether the series serves each mode (L,).
    """
    count = len(ab)
    terms = np.empty((count, 4, _SERIES_TERMS, 9))
    term = np.zeros((count, 4, 9))
    term[:, 0, _OMEGA[0]] = 1.0
    term[:, 1, _OMEGA[1]] = 1.0
    term[:, 2:] = torque_z
    terms[:, :, 0] = term
    scaled = ab * span
    for k in range(1, _SERIES_TERMS):  # R M^k span^k / k!: rows 5-8 of M are zero
        term = np.matmul(term[:, :, :5], scaled) / k
        terms[:, :, k] = term
    reach = np.max(np.sum(np.abs(ab[:, :, :5]), axis=1), axis=1) * span
    return terms.reshape(count, 4 * _SERIES_TERMS, 9), reach <= _SERIES_REACH


def guard_values(coefficients: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The speeds and torques ``[omega1, omega2, torque1, torque2]`` at ``s = u span`` from
    the coefficients of :func:`guard_series` (its terms applied to ``z(0)``, (L, 4,
    _SERIES_TERMS)), for each of a stack (``u``: (L,)): (L, 4)."""
    powers = np.empty((len(u), _SERIES_TERMS, 1))
    powers[:, 0, 0] = 1.0
    powers[:, 1:, 0] = u[:, None]
    np.cumprod(powers, axis=1, out=powers)
    return np.matmul(coefficients, powers)[:, :, 0]


class PlantIntegrator:
    """Exact hybrid integrator of the plant: linear part by matrix exponential, stick-slip by events.

    The working vector is ``z = [x (5), e_a, tau_d2, F1, F2]``.  The friction mode of joint
    j is ``modes[j]``: +1 or -1 while it slides that way, 0 while it sticks.  A joint without
    Coulomb friction (``f = 0``) always counts as sliding with zero friction, which leaves
    the linear system of eq. (10).

    One matrix per (stuck pattern, step size), cached, gives in a single product ``z`` at
    the end of the step and the guard values and slopes at both ends; only a step in which
    a guard crosses zero, or comes within reach of zero, pays for event location.  The
    common step is that one product: the new ``z`` is its first rows, and the decisions are
    made on its values as plain floats (numpy is slow on single elements), with the state
    kept as plain floats too (:meth:`state_list`).
    """

    def __init__(self, model: PlantModel) -> None:
        """Create an integrator at rest (all states zero, frictional joints stuck)."""
        self.model = model
        self._cache: dict[tuple[bool, bool, float], np.ndarray] = {}
        self._cached_step = 0.0
        self._scan_cache: dict[tuple[bool, bool, float], np.ndarray] = {}
        self._series_cache: dict[tuple[bool, bool, float], tuple[np.ndarray, bool]] = {}
        self._scalings: dict[tuple[bool, bool], tuple[np.ndarray, bool]] = {}
        self._friction = model.friction
        self._frictional = [j for j in (0, 1) if model.friction[j] > 0.0]
        ab = np.hstack([model.a, model.b])
        self._ab = ab
        self._torque_z = np.hstack([model.torque, np.array([[0, 0, 0, 0], [0, 1.0, 0, 0]])])
        self.z = np.zeros(9)
        self._x = [0.0] * 5  # z[:5] as plain floats, kept equal to it
        self.modes = [0, 0]
        swing = fastest_swing(model.params) if self._frictional else 0.0
        # one period of the fastest swing per piece: the scan then has 8 points per period
        self._event_span = 2.0 * math.pi / swing if swing > 0.0 else math.inf
        # Over a step shorter than an eighth of that period the guards are near straight
        # lines, and their end values and slopes say whether one may cross; over a longer
        # one a guard can dip below zero and come back between the ends: scan it always.
        self._trusted_span = self._event_span / _SCAN_POINTS
        self.max_step = _MAX_PIECES * self._event_span
        """The longest step (s) taken: a step with friction is cut into pieces no longer than
        a period of the fastest swing of the state, at most 1e6 of them (inf without friction)."""
        self.discarded = ""
        """Why the last step that returned False was discarded."""
        self.reset()

    @property
    def x(self) -> np.ndarray:
        """The state ``[theta1, omega1, theta2, omega2, i_d]`` (a copy)."""
        return self.z[:5].copy()

    def reset(self) -> None:
        """Return to rest: zero state, every joint with friction stuck."""
        self.z = np.zeros(9)
        self._x = [0.0] * 5
        self.modes = [0 if f > 0 else 1 for f in self.model.friction]

    def state_list(self) -> list[float]:
        """Return the full internal state as plain floats: ``x``.

        The friction modes need no saving: each step decides them afresh from ``x`` and the
        inputs (a moving joint slides its way; a joint at rest sticks unless the torque on it
        exceeds its friction).
        """
        return list(self._x)

    def load_state(self, values: list[float]) -> None:
        """Restore a state produced by :meth:`state_list`."""
        self.z = np.zeros(9)
        self.z[:5] = values[:5]
        self._sync_x()

    def _sync_x(self) -> None:
        """Copy ``z[:5]``, changed in place, to the plain floats of the state."""
        self._x = self.z[:5].tolist()

    # --- stepping ----------------------------------------------------------------------
    def step(self, e_a: float, tau_d2: float, h: float) -> bool:
        """Advance the state by ``h`` seconds with ``e_a`` and ``tau_d2`` held constant.

        Returns
        -------
        bool
            True; False when the step is discarded, the state left as it was and the reason
            in :attr:`discarded`: its result is not finite (huge inputs held long enough
            overflow float64), friction changed mode more than 32 times within it, or it is
            longer than :attr:`max_step`.
        """
        if h > self._event_span:
            return self._step_in_pieces(e_a, tau_d2, h)
        return self._step_once(e_a, tau_d2, h, h)

    def _step_once(self, e_a: float, tau_d2: float, h: float, whole: float) -> bool:
        """:meth:`step` over at most one event span (a piece of a step of ``whole`` s):
        events located, the result checked."""
        before = self._x
        t_left = h
        for _ in range(_MAX_EVENTS_PER_STEP):
            self._resolve_modes(e_a, tau_d2)
            end = self._step_matrix(t_left, cache=(t_left == h)).dot(self.z)
            r = end.tolist()
            search = t_left > self._trusted_span or self._needs_event_search(r, t_left)
            t_event = self._first_event(t_left, self._series_span(h)) if search else None
            if t_event is None:  # no mode change: the product holds the end of the step
                if not math.isfinite(r[0] + r[1] + r[2] + r[3] + r[4]):  # NaN, inf, overflow
                    return self._discard(before, self._overflow(e_a, tau_d2, whole))
                self.z, self._x = end[:9], r[:5]
                return True
            self.z[:5] = self._propagate(t_event)
            self._snap_stopped_joints()
            self._sync_x()
            t_left -= t_event
            if t_left <= 0.0:
                break
        else:
            within = f"a step of {h!r} s" if h == whole else f"{h!r} s of a step of {whole!r} s"
            return self._discard(before, (
                f"friction changed mode more than {_MAX_EVENTS_PER_STEP} times within {within} "
                "(stick-slip faster than the plant's swing); take shorter steps"))
        if not math.isfinite(sum(self._x)):
            return self._discard(before, self._overflow(e_a, tau_d2, whole))
        return True

    def _snapped(self, h: float) -> float:
        """The cached step where ``h`` is within a master's jitter of it (a master's time
        arithmetic jitters h by an ulp or so), else ``h``."""
        cached = self._cached_step
        if h != cached and abs(h - cached) <= _SAME_STEP * cached:
            return cached
        return h

    def _series_span(self, h: float) -> float:
        """The span of the guard series over a step of ``h``: half the scan's interval, of
        the step as the step matrix takes it (:meth:`_snapped`), so that the root finding
        does not depend on the jitter."""
        return self._snapped(h) / (2 * _SCAN_POINTS)

    def _step_in_pieces(self, e_a: float, tau_d2: float, h: float) -> bool:
        """:meth:`step` over more than one event span: in equal pieces of at most one."""
        pieces = math.ceil(h / self._event_span)
        if pieces > _MAX_PIECES:
            return self._discard(self._x, (
                f"a step of {h!r} s is longer than {self.max_step:.3g} s, the longest in which "
                f"the friction events are located ({_MAX_PIECES} pieces, each a period of the "
                "plant's fastest swing); split it into shorter steps"))
        before = self._x
        piece = h / pieces
        for _ in range(pieces):
            if not self._step_once(e_a, tau_d2, piece, h):
                self.load_state(before)
                return False
        return True

    def _discard(self, before: list[float], reason: str) -> bool:
        """Put the state back to ``before``, keep the reason, and return False."""
        self.load_state(before)
        self.discarded = reason
        return False

    @staticmethod
    def _overflow(e_a: float, tau_d2: float, h: float) -> str:
        return (f"the state is not finite within a step of {h!r} s: e_a = {e_a!r} V and "
                f"tau_d2 = {tau_d2!r} N.m held that long overflow float64")

    def _resolve_modes(self, e_a: float, tau_d2: float) -> None:
        """Set the inputs into ``z`` and decide which joints stick and which slide (and which way)."""
        z, x, modes = self.z, self._x, self.modes
        torques = None
        for j in self._frictional:
            omega = x[_OMEGA[j]]
            if omega != 0.0:
                modes[j] = 1 if omega > 0.0 else -1
                continue
            if torques is None:
                z[5] = e_a
                z[6] = tau_d2
                torques = (self._torque_z @ z).tolist()
            f = self._friction[j]
            modes[j] = 0 if abs(torques[j]) <= f else (1 if torques[j] > 0.0 else -1)
        f1, f2 = self._friction
        z[5:] = (e_a, tau_d2, -f1 * modes[0], -f2 * modes[1])  # one numpy call for the four

    def _snap_stopped_joints(self) -> None:
        """Set the speed of a sliding joint that just reached (or crossed) zero exactly to 0."""
        for j in self._frictional:
            k = _OMEGA[j]
            if self.modes[j] != 0 and self.z[k] * self.modes[j] <= 0.0:
                self.z[k] = 0.0

    def _needs_event_search(self, r: list[float], t: float) -> bool:
        """True when a guard crossed zero over the step, or came within reach of it.

        ``r`` holds the rows of :meth:`_step_matrix` applied to ``z``.  A guard is the speed
        (times its direction) of a sliding joint, or ``f - |torque|`` of a stuck one; it is
        within reach when its smaller end value is below its largest end slope times ``t``.
        Written with comparisons, not ``abs``/``min``/``max`` calls (it runs at every step):
        ``-v if v < 0.0 else v`` differs from ``abs(v)`` only in the sign of a zero, which
        no comparison here sees.
        """
        for j in self._frictional:
            m = self.modes[j]
            if m == 0:
                f = self._friction[j]
                a, b = r[_TORQUE_0 + j], r[_TORQUE_END + j]
                g0 = f - (-a if a < 0.0 else a)
                g1 = f - (-b if b < 0.0 else b)
                if g1 < 0.0 or g0 < 0.0:
                    return True
                a, b = r[_TORQUE_RATE_0 + j], r[_TORQUE_RATE_END + j]
            else:
                g0, g1 = m * r[_OMEGA_0 + j], m * r[_OMEGA[j]]
                if g1 <= 0.0:
                    return True
                a, b = r[_RATE_0 + j], r[_RATE_END + j]
            a = -a if a < 0.0 else a
            b = -b if b < 0.0 else b
            slope = b if b > a else a  # max(|a|, |b|)  # noqa: FURB136
            if (g0 if g0 < g1 else g1) < slope * t:  # min(g1, g0) < ...  # noqa: FURB136
                return True
        return False

    def _step_matrix(self, t: float, cache: bool) -> np.ndarray:
        """Rows: z(t) (9: x(t), then the held inputs), omega' at 0 (2), torque at t (2),
        torque' at 0 (2), omega' at t (2), torque' at t (2), torque at 0 (2), omega at 0 (2);
        linear in ``z`` (the offsets are the module's ``_RATE_0`` ... ``_OMEGA_0``)."""
        if cache:
            t = self._snapped(t)
        key = (self.modes[0] == 0, self.modes[1] == 0, t)
        q = self._cache.get(key) if cache else None
        if q is None:
            pg, ab_mode = self._exact_matrices(key[0], key[1], t)
            z_end = np.vstack([pg, np.hstack([np.zeros((4, 5)), np.eye(4)])])
            omega_rate = ab_mode[list(_OMEGA), :]
            torque_rate = self._torque_z[:, :5] @ ab_mode
            q = np.vstack([
                z_end, omega_rate, self._torque_z @ z_end, torque_rate,
                omega_rate @ z_end, torque_rate @ z_end, self._torque_z,
                np.eye(9)[list(_OMEGA), :],
            ])
            if cache:
                if len(self._cache) > 64:
                    self._cache.clear()
                self._cache[key] = q
                self._cached_step = t
        return q

    def _exact_matrices(self, stuck1: bool, stuck2: bool, t: float) -> tuple[np.ndarray, np.ndarray]:
        """ZOH discretisation of the mode's system over ``t``: ``[Phi | Gamma]`` and ``[A | B]``."""
        ab = self._mode_ab(stuck1, stuck2)
        augmented = np.zeros((9, 9))
        augmented[:5, :] = ab
        scaling, spread = self._scaling(stuck1, stuck2, augmented)
        augmented[:5, :] = ab * t
        balanced = spread or squarings(
            float(np.max(np.sum(np.abs(augmented), axis=0)))) > PLAIN_SQUARINGS
        pg = expm(augmented, scaling if balanced else None)[:5, :]
        # A stuck joint's rows are exactly those of the identity; the exponential's linear
        # solve leaves rounding in them.  In the speed's row that rounding would unstick the
        # joint (a speed of 1e-18 rad/s slides), so it is cleared; in the angle's row it moves
        # the angle by an ulp on the plain path, by more on the balanced one, cleared there.
        for j, stuck in enumerate((stuck1, stuck2)):
            if stuck:
                for row in (_OMEGA[j], _THETA[j]) if balanced else (_OMEGA[j],):
                    pg[row, :] = 0.0
                    pg[row, row] = 1.0
        return pg, ab

    def _mode_ab(self, stuck1: bool, stuck2: bool) -> np.ndarray:
        """The mode's ``[A | B]``: a stuck joint keeps its angle and zero speed exactly (its
        rows zero)."""
        ab = self._ab.copy()
        for j, stuck in enumerate((stuck1, stuck2)):
            if stuck:
                ab[_THETA[j], :] = 0.0
                ab[_OMEGA[j], :] = 0.0
        return ab

    def _scaling(self, stuck1: bool, stuck2: bool, augmented: np.ndarray
                 ) -> tuple[np.ndarray, bool]:
        """The mode's balancing, and whether it spreads the states so far that the plain
        exponential would lose its small entries (:data:`~.expm.PLAIN_SPREAD`).

        The balancing of ``[[A, B], [0, 0]] t`` does not depend on ``t``, so it is worked out
        once per friction mode (``augmented`` is the matrix at ``t = 1``).
        """
        key = (stuck1, stuck2)
        if key not in self._scalings:
            matrix = augmented.tobytes()  # the tuner builds thousands of the same plant
            known = _SCALINGS.get(matrix)
            if known is None:
                d = balance(augmented)[1]
                known = (d, scaling_range(d, augmented) > PLAIN_SPREAD)
                if len(_SCALINGS) >= 256:
                    _SCALINGS.clear()
                _SCALINGS[matrix] = known
            self._scalings[key] = known
        return self._scalings[key]

    def _propagate(self, t: float) -> np.ndarray:
        """State after ``t`` seconds in the current mode, from the current ``z``."""
        pg, _ = self._exact_matrices(self.modes[0] == 0, self.modes[1] == 0, t)
        return pg @ self.z

    # --- events ------------------------------------------------------------------------
    def _crossed(self, x: np.ndarray) -> bool:
        """True when, at state ``x`` (inputs from ``z``), a guard has crossed zero."""
        torques = None
        for j in self._frictional:
            m = self.modes[j]
            if m != 0:
                if m * x[_OMEGA[j]] <= 0.0:
                    return True
                continue
            if torques is None:
                torques = self._torque_z[:, :5] @ x + self._torque_z[:, 5:] @ self.z[5:]
            if abs(torques[j]) > self.model.friction[j]:
                return True
        return False

    def _first_event(self, t: float, span: float) -> float | None:
        """Time of the first mode change within ``(0, t]``, or None when there is none
        (``span``: half the scan's interval over a whole step, at least half of
        ``t / _SCAN_POINTS``)."""
        dt = t / _SCAN_POINTS
        key = (self.modes[0] == 0, self.modes[1] == 0, dt)
        pg = self._scan_cache.get(key)
        if pg is None:
            pg = self._exact_matrices(key[0], key[1], dt)[0]
            if len(self._scan_cache) > 64:
                self._scan_cache.clear()
            self._scan_cache[key] = pg
        z = self.z.copy()
        before = z[:5].copy()
        for k in range(1, _SCAN_POINTS + 1):
            z[:5] = pg @ z
            if self._crossed(z[:5]):
                return self._bisect((k - 1) * dt, k * dt, span, before, z[:5].copy())
            before = z[:5].copy()
        return None

    def _joint_guards(self, x: np.ndarray) -> tuple[list[float], bool]:
        """Each joint's guard at state ``x`` (inf for one without friction) and whether one
        has crossed: a sliding joint's speed times its direction, a stuck one's friction
        less the torque on it (continuous, below zero once crossed)."""
        torques = self._torque_z[:, :5] @ x + self._torque_z[:, 5:] @ self.z[5:]
        return self._signal_guards([x[_OMEGA[0]], x[_OMEGA[1]], *torques.tolist()])

    def _bisect(self, lo: float, hi: float, span: float, x_lo: np.ndarray, x_hi: np.ndarray
                ) -> float:
        """Shrink [lo, hi] around the first guard crossing; return the crossed end ``hi``.

        Illinois (regula falsi, halving the guard value of an end that stays twice) on the
        guard of the joint that crossed at ``hi`` (:func:`active_guard`; the smallest of
        both guards would be flat wherever the other joint's is the smaller, and the secant
        slow), until the bracket is below ``_ROOT_TOL`` seconds; an estimate at which either
        guard has crossed is the new ``hi``.  The estimate is kept half the tolerance inside
        the bracket: once one end sits at the crossing, the next estimate lands just across
        it and closes the bracket.  A secant root that rounds onto an end (whose guard is
        then zero to rounding) is put there too, a nudge; at most ``_NUDGES`` per bracket,
        since a guard that touches zero without crossing would have the nudges crawl.  An
        estimate outside the bracket otherwise (equal or non-finite guard values, no nudge
        left) falls back to the midpoint.  ``x_lo`` and ``x_hi`` are the scan's states at
        the ends (the guards there, and the scan's verdict at ``hi``, are the
        scan's); the guards at the estimates come from the exact solution's Taylor series
        (:func:`guard_series`) about the nearer end (at most ``span``, half the bracket,
        away) where the mode's series serves that span, else from the exact solution.
        """
        g_lo, g_hi = self._joint_guards(x_lo)[0], self._joint_guards(x_hi)[0]
        coefficients = self._series_at(x_lo, x_hi, span)
        ends, side, nudges = (lo, hi), 0, _NUDGES
        for _ in range(_BISECTIONS):
            if hi - lo <= _ROOT_TOL:
                break
            active = active_guard(g_hi)
            c, nudged = illinois_estimate(lo, hi, g_lo[active], g_hi[active], nudges > 0)
            nudges -= nudged
            if coefficients is None:
                g, crossed = self._joint_guards(self._propagate(c))
            else:
                near = 0 if c - ends[0] <= ends[1] - c else 1
                values = guard_values(coefficients[near:near + 1],
                                      np.array([(c - ends[near]) / span]))
                g, crossed = self._signal_guards(values[0].tolist())
            lo, hi, g_lo, g_hi, side = illinois_update(lo, hi, g_lo, g_hi, side, c, g,
                                                       crossed, active)
        return hi

    def _series_at(self, x_lo: np.ndarray, x_hi: np.ndarray, span: float
                   ) -> np.ndarray | None:
        """The guards' series coefficients (2, 4, _SERIES_TERMS) about states ``x_lo`` and
        ``x_hi`` (inputs from ``z``) in the current mode over ``span``; None where the series
        does not serve it."""
        key = (self.modes[0] == 0, self.modes[1] == 0, span)
        known = self._series_cache.get(key)
        if known is None:
            ab = self._mode_ab(key[0], key[1])
            terms, serves = guard_series(ab[None], self._torque_z[None], span)
            known = terms[0], bool(serves[0])
            if len(self._series_cache) > 64:
                self._series_cache.clear()
            self._series_cache[key] = known
        terms, serves = known
        if not serves:
            return None
        z = np.repeat(self.z[:, None], 2, axis=1)
        z[:5, 0], z[:5, 1] = x_lo, x_hi
        return np.ascontiguousarray((terms @ z).T).reshape(2, 4, _SERIES_TERMS)

    def _signal_guards(self, values: list[float]) -> tuple[list[float], bool]:
        """:meth:`_joint_guards` from the speeds and torques ``values`` (``[omega1, omega2,
        torque1, torque2]``: at a state, or from the guard series)."""
        guards, crossed = [math.inf, math.inf], False
        for j in self._frictional:
            m = self.modes[j]
            if m != 0:
                guards[j] = m * values[j]
                crossed = crossed or guards[j] <= 0.0
            else:
                torque = abs(values[2 + j])
                guards[j] = self.model.friction[j] - torque
                crossed = crossed or torque > self.model.friction[j]
        return guards, crossed
