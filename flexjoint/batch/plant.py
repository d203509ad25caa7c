"""The plant core for many lanes at once: the common step as one numpy product, events per lane.

:class:`PlantLanes` holds ``N`` plants, each its own
:class:`~flexjoint.fmu.plant.core.PlantIntegrator` (its own parameters, matrices and
cache).  A step of the core (:meth:`PlantIntegrator.step`) first decides each joint's
friction mode, then applies one matrix per (stuck pattern, step size) to ``z = [x, e_a,
tau_d2, F1, F2]``: the state at the end of the step and the stick-slip guards at both ends.
Only a step in which a guard crosses zero or comes within reach of it pays for event
location.  Here that common step is taken by every lane at once, with the core's own
numbers:

* the modes are decided for all lanes as the core decides them (a moving joint slides its
  way; a joint at rest sticks unless the torque on it, the core's torque rows applied to
  ``z``, exceeds its friction); after a step in which every joint slid and no guard came
  near, each keeps its sign, so the modes (and the friction in ``z``) are those of the step
  before;
* each lane's matrix is the core's (:meth:`PlantIntegrator._step_matrix` over ``h``, worked
  out by :func:`flexjoint.batch.events.step_matrices` with the core's operations, once per
  lane and stuck pattern, for all the lanes that need it at once, and kept), and one
  stacked matrix product applies every lane's to its ``z``: numpy hands each lane to the
  same BLAS routine, with the same shapes, as the core's ``dot``, so each lane's rows are
  the core's to the bit;
* the core's test (:meth:`PlantIntegrator._needs_event_search`, a guard crossed or within
  reach) is made for all lanes at once, with the same comparisons;
* the lanes that need an event search take the step with events together
  (:func:`flexjoint.batch.events.step_with_events`: the core's event location for all of
  them at once, the same numbers); when they are few (below :data:`GROUP_MIN`), and for a
  lane whose result is not finite or whose step is longer than its integrator takes without
  a search, each lane's own integrator takes the step (:meth:`~PlantIntegrator.step`, from
  the lane's state): the very code of the plant FMU.

So each lane is the core's step, bit for bit.  Nothing is summed across lanes, so a lane's
result does not depend on the other lanes in the batch.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from flexjoint.batch.events import balance_spreads, exact_matrices, step_matrices, step_with_events
from flexjoint.fmu.plant import core
from flexjoint.fmu.plant.core import PlantIntegrator, build_model

__all__ = ["GROUP_MIN", "PlantLanes", "finite_sum", "needs_search"]

GROUP_MIN = 6
"""The fewest lanes whose event steps :func:`~flexjoint.batch.events.step_with_events` takes
together; fewer are stepped by their integrators one by one (the same numbers: each stage of
a stacked event step is a few dozen numpy calls whatever the number of lanes, and up to
about five lanes the core's scalar steps cost no more)."""

_JOINTS = (0, 1)


def _pair(first: int, second: int) -> slice:
    """The rows ``first`` and ``second`` of the core's step matrix as a slice (a view)."""
    return slice(first, second + 1, second - first)


# rows of the core's step matrix, per joint: guard quantities of a sliding and a stuck joint
_SLIDING = {"start": _pair(core._OMEGA_0, core._OMEGA_0 + 1), "end": _pair(*core._OMEGA),
            "slope_start": _pair(core._RATE_0, core._RATE_0 + 1),
            "slope_end": _pair(core._RATE_END, core._RATE_END + 1)}
_STUCK = {"start": _pair(core._TORQUE_0, core._TORQUE_0 + 1),
          "end": _pair(core._TORQUE_END, core._TORQUE_END + 1),
          "slope_start": _pair(core._TORQUE_RATE_0, core._TORQUE_RATE_0 + 1),
          "slope_end": _pair(core._TORQUE_RATE_END, core._TORQUE_RATE_END + 1)}


class PlantLanes:
    """``N`` plants stepped together; see the module docstring.

    Parameters
    ----------
    params : sequence of mappings
        Each lane's plant parameters (SI, defaults filled in), already valid
        (:func:`flexjoint.fmu.plant.parameters.validate`).
    h : float
        The communication step (s) of every step.

    Attributes
    ----------
    lanes : int
        The number of plants given; ``n``, the lanes stepped, is 2 for a single plant (the
        same twice: numpy would add a stack of one in another order).
    z : ndarray (n, 9)
        Row ``l`` is lane ``l``'s ``z``: the state ``x`` (columns 0-4), then the inputs of
        the last step.
    discarded : dict
        Lane -> why its integrator discarded a step (the state is then left as it was).
    event_steps : list of int
        Since the last :meth:`reset`: lane-steps taken with events together
        (:func:`~flexjoint.batch.events.step_with_events`), and by the lanes' integrators.
    """

    def __init__(self, params: Sequence[Mapping[str, float]], h: float) -> None:
        self.lanes = len(params)
        if self.lanes == 1:  # numpy sums a stack of one in another order: the lane twice
            params = [params[0]] * 2
        self.n = n = len(params)
        self.h = h
        self.integrators = [PlantIntegrator(build_model(p)) for p in params]
        self.friction = np.array([i.model.friction for i in self.integrators])  # (N, 2)
        self.minus_friction = -self.friction
        self.frictional = self.friction > 0.0
        self.all_frictional = bool(self.frictional.all())
        self.free = ~self.frictional
        self.alone = np.array([h > getattr(i, "_trusted_span", math.inf)
                               for i in self.integrators])
        self.any_alone = bool(self.alone.any())
        self.torque = np.array([i._torque_z for i in self.integrators])  # (N, 2, 9)
        self.q = np.zeros((n, 23, 9))  # lane l's step matrix of its current stuck pattern
        ab = np.array([i._ab for i in self.integrators])  # (N, 5, 9)
        self.mode_ab = np.empty((n, 4, 5, 9))  # [A | B] of each stuck pattern, as the core
        for pattern in range(4):  # zeroes a stuck joint's angle and speed rows
            keep = np.ones(5, dtype=bool)
            for j in _JOINTS:
                if pattern & (1 << j):
                    keep[core._THETA[j]] = keep[core._OMEGA[j]] = False
            self.mode_ab[:, pattern] = np.where(keep[None, :, None], ab, 0.0)
        self._spread: np.ndarray | None = None  # (n, 4): whether the core balances it
        self._steps = np.empty((n, 4, 23, 9))  # each lane's step matrix of each pattern
        self._scans = np.empty((n, 4, 5, 9))  # and its scan matrix over h / _SCAN_POINTS
        self._known = np.zeros((2, n, 4), dtype=bool)  # which of the two are worked out
        self._series: np.ndarray | None = None  # (n, 4, 4 * _SERIES_TERMS, 9), when asked
        self._serves = np.zeros((n, 4), dtype=bool)
        self._series_known = np.zeros((n, 4), dtype=bool)
        self._z = np.zeros((n, 9, 1))
        self._rows = np.empty((n, 23, 1))
        self.reset()

    def reset(self) -> None:
        """Every lane at rest (its integrator's :meth:`reset`)."""
        for integrator in self.integrators:
            integrator.reset()
        self._z[:] = 0.0
        self.z = self._z[:, :, 0]
        self.pattern = np.full(self.n, -1)
        self.sliding = False  # every joint of every lane slides (pattern 0 everywhere)
        self._steady = False  # and slid over the whole last step, no guard near
        self.discarded: dict[int, str] = {}
        self.event_steps = [0, 0]  # lane-steps with events taken together, and one by one

    def step(self, e_a: np.ndarray, tau_d2: np.ndarray, live: np.ndarray | None = None
             ) -> np.ndarray:
        """Advance every lane by ``h`` with its ``e_a`` and ``tau_d2`` held.

        Parameters
        ----------
        e_a, tau_d2 : ndarray (N,) or (1,)
            The held inputs (one value for all lanes when of shape (1,)).
        live : ndarray of bool (N,), optional
            Lanes still running; the others are not stepped (their state stays).

        Returns
        -------
        ndarray of int
            The lanes whose step was discarded now (state left as it was; the reason in
            :attr:`discarded`).
        """
        z = self.z
        z[:, 5] = e_a
        z[:, 6] = tau_d2
        if self._steady:  # every joint slid over the last step, no guard near: its modes
            modes = self._last_modes  # (and their friction in z) hold
        else:
            omega = z[:, _SLIDING["end"]]  # omega1, omega2 (a view)
            if self.sliding and (omega != 0.0).all():
                modes = np.where(omega > 0.0, 1.0, -1.0)
            else:
                modes = self._modes(omega)
            np.multiply(self.minus_friction, modes, out=z[:, 7:9])
        rows = np.matmul(self.q, self._z, out=self._rows)[:, :, 0]
        search = needs_search(rows, modes, self.friction, self.frictional, self.h,
                              self.sliding)
        alone = ~finite_sum(rows[:, :5])
        if self.any_alone:
            alone |= self.alone
        if live is not None:
            search &= live
            alone &= live
        search &= ~alone
        grouped = np.flatnonzero(search) if search.any() else None
        lanes = np.flatnonzero(alone).tolist() if alone.any() else []
        if grouped is not None and len(grouped) < GROUP_MIN:  # cheaper one by one
            lanes += grouped.tolist()
            grouped = None
        # a sliding joint whose guard stays away from zero keeps its sign: the next step's
        # modes are these (the core decides them anew from the speeds, with this result)
        self._steady, self._last_modes = self.sliding and grouped is None and not lanes, modes
        if grouped is not None:
            ends, refused = step_with_events(self, grouped, z[grouped], modes[grouped],
                                             rows[grouped], self.h)
            lanes += grouped[refused].tolist()
            self.event_steps[0] += len(grouped)
        before = z[lanes, :5].tolist() if lanes else []
        if live is None:
            z[:, :5] = rows[:, :5]
        else:
            np.copyto(z[:, :5], rows[:, :5], where=live[:, None])
        if grouped is not None:
            z[grouped] = ends
        refused = []
        self.event_steps[1] += len(lanes)
        for lane, x in zip(lanes, before):
            integrator = self.integrators[lane]
            integrator.load_state(x)
            if integrator.step(float(z[lane, 5]), float(z[lane, 6]), self.h) is not False:
                z[lane] = integrator.z
            else:
                z[lane, :5] = x
                self.discarded[lane] = integrator.discarded
                refused.append(lane)
        return np.array(refused, dtype=np.intp)

    def spreads(self, lanes: np.ndarray, patterns: np.ndarray) -> np.ndarray:
        """Whether the core balances each lane's stuck pattern whatever the step (its
        balancing spreads the states beyond ``PLAIN_SPREAD``): its integrator's
        ``_scaling``, worked out for every lane and pattern at once when first asked
        (:func:`~flexjoint.batch.events.balance_spreads`)."""
        if self._spread is None:
            augmented = np.zeros((self.n * 4, 9, 9))
            augmented[:, :5, :] = self.mode_ab.reshape(self.n * 4, 5, 9)
            self._spread = balance_spreads(augmented).reshape(self.n, 4)
        return self._spread[lanes, patterns]

    def step_matrices(self, lanes: np.ndarray, patterns: np.ndarray) -> np.ndarray:
        """Each lane's step matrix over ``h`` in its stuck pattern (L, 23, 9): its
        integrator's ``_step_matrix(h)``, worked out once per lane and pattern, for all
        lanes at once (:func:`~flexjoint.batch.events.step_matrices`)."""
        return self._kept(0, lanes, patterns, self.h)

    def scan_matrices(self, lanes: np.ndarray, patterns: np.ndarray) -> np.ndarray:
        """Each lane's scan matrix over ``h / _SCAN_POINTS`` in its stuck pattern (L, 5, 9):
        the core's ``_exact_matrices`` over the scan's interval (its ``_scan_cache``),
        worked out once per lane and pattern, for all lanes at once."""
        return self._kept(1, lanes, patterns, self.h / core._SCAN_POINTS)

    def series(self, lanes: np.ndarray, patterns: np.ndarray, ends: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """Each lane's guard series in its stuck pattern over half the scan's interval,
        ``h / (2 _SCAN_POINTS)`` (:func:`flexjoint.fmu.plant.core.guard_series`, the core's
        ``_series_at``), applied to its ``ends`` (L, 9, m): the coefficients (L, 4 *
        _SERIES_TERMS, m) where the series serves (the rest undefined), and whether they
        serve (L,).  The terms are worked out once per lane and pattern, for all lanes at
        once, and kept."""
        if self._series is None:
            self._series = np.empty((self.n, 4, 4 * core._SERIES_TERMS, 9))
        missing = np.flatnonzero(~self._series_known[lanes, patterns])
        if missing.size:
            new = lanes[missing], patterns[missing]
            terms, serves = core.guard_series(self.mode_ab[new], self.torque[new[0]],
                                              self.h / (2 * core._SCAN_POINTS))
            self._series[new], self._serves[new] = terms, serves
            self._series_known[new] = True
        serves = self._serves[lanes, patterns]
        coefficients = np.empty((len(lanes), 4 * core._SERIES_TERMS, ends.shape[2]))
        for pattern in np.unique(patterns[serves]).tolist():
            rows = np.flatnonzero(serves & (patterns == pattern))
            coefficients[rows] = np.matmul(self._series[lanes[rows], pattern], ends[rows])
        return coefficients, serves

    def _kept(self, kind: int, lanes: np.ndarray, patterns: np.ndarray, t: float
              ) -> np.ndarray:
        """The step (``kind`` 0) or scan (1) matrices of ``lanes`` in ``patterns``, those
        not yet kept worked out over ``t``."""
        store = self._scans if kind else self._steps
        missing = np.flatnonzero(~self._known[kind, lanes, patterns])
        if missing.size:
            new_lanes, new_patterns = lanes[missing], patterns[missing]
            times = np.full(len(missing), t)
            if kind:
                store[new_lanes, new_patterns] = exact_matrices(self, new_lanes, new_patterns,
                                                                times)[0]
            else:
                store[new_lanes, new_patterns] = step_matrices(self, new_lanes, new_patterns,
                                                               times)
            self._known[kind, new_lanes, new_patterns] = True
        return store[lanes, patterns]

    def _modes(self, omega: np.ndarray) -> np.ndarray:
        """Each joint's friction mode (N, 2), the inputs of the step in
        ``z``: the core's ``_resolve_modes`` (a moving joint slides its way, a joint at rest
        sticks unless the torque on it exceeds its friction; one without friction slides,
        mode 1).  A lane whose stuck pattern changed gets the core's matrix of the new one
        (:meth:`step_matrices`)."""
        moving = omega != 0.0
        modes = np.where(omega > 0.0, 1.0, -1.0)
        if not moving.all():
            torque = np.matmul(self.torque, self._z)[:, :, 0]
            at_rest = np.where(np.abs(torque) <= self.friction, 0.0,
                               np.where(torque > 0.0, 1.0, -1.0))
            modes = np.where(moving, modes, at_rest)
        if not self.all_frictional:
            modes = np.where(self.free, 1.0, modes)
        stuck = modes == 0.0
        pattern = stuck[:, 0] + 2 * stuck[:, 1]
        changed = np.flatnonzero(pattern != self.pattern)
        if changed.size:
            self.q[changed] = self.step_matrices(changed, pattern[changed])
        self.pattern = pattern
        self.sliding = self.all_frictional and not pattern.any()
        return modes


def needs_search(rows: np.ndarray, modes: np.ndarray, friction: np.ndarray,
                 frictional: np.ndarray, t: float | np.ndarray, sliding: bool = False
                 ) -> np.ndarray:
    """The lanes for which :meth:`PlantIntegrator._needs_event_search` holds, with its
    comparisons: a sliding joint's ``g1 = m omega(t) <= 0`` or a stuck one's ``f - |torque|
    < 0`` at either end, or the smaller guard below its larger slope times ``t``.

    Parameters
    ----------
    rows : ndarray (L, 23)
        Each lane's step matrix applied to its ``z``.
    modes, friction, frictional : ndarray (L, 2)
        Each joint's mode (+-1 sliding, 0 stuck), friction torque and whether it has any.
    t : float or ndarray (L, 1)
        The time the rows reach.
    sliding : bool
        True: every joint has friction and slides (the tests for a stuck or frictionless
        one are left out).

    Returns
    -------
    ndarray of bool (L,)
    """
    stuck = None if sliding else modes == 0.0
    if stuck is None or not stuck.any():
        g0, g1 = modes * rows[:, _SLIDING["start"]], modes * rows[:, _SLIDING["end"]]
        a, b = rows[:, _SLIDING["slope_start"]], rows[:, _SLIDING["slope_end"]]
        crossed = g1 <= 0.0
    else:
        g0 = np.where(stuck, friction - np.abs(rows[:, _STUCK["start"]]),
                      modes * rows[:, _SLIDING["start"]])
        g1 = np.where(stuck, friction - np.abs(rows[:, _STUCK["end"]]),
                      modes * rows[:, _SLIDING["end"]])
        a = np.where(stuck, rows[:, _STUCK["slope_start"]], rows[:, _SLIDING["slope_start"]])
        b = np.where(stuck, rows[:, _STUCK["slope_end"]], rows[:, _SLIDING["slope_end"]])
        crossed = np.where(stuck, (g1 < 0.0) | (g0 < 0.0), g1 <= 0.0)
    slope = np.maximum(np.abs(a), np.abs(b))
    slope *= t
    near = np.minimum(g0, g1) < slope
    near |= crossed
    if not sliding:
        near &= frictional
    return near[:, 0] | near[:, 1]


def finite_sum(x: np.ndarray) -> np.ndarray:
    """Whether ``x[:, 0] + x[:, 1] + ...`` (added left to right, as the core's finiteness
    check adds the state) is finite, for each row."""
    total = x[:, 0].copy()
    for column in range(1, x.shape[1]):
        total += x[:, column]
    return np.isfinite(total)
