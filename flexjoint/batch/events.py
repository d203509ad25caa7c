"""Steps with stick-slip events for many lanes at once: the plant core's event location as arrays.

A step in which a friction guard crosses zero, or comes within reach of it, is where the
plant core spends its time: :meth:`PlantIntegrator._step_once` scans the step at
``_SCAN_POINTS`` points, locates the first crossing by Illinois root finding on the guard
that crossed (the bracket's ends the scan's states, the guards at the iterations from the
exact solution's Taylor series, :func:`~flexjoint.fmu.plant.core.guard_series`), moves the
state there (the exact solution), decides the modes anew and goes on with the rest of the
step.  :func:`step_with_events` does exactly that for every lane of a batch that needs it at
once: the same loop, the same scan, the same iterations with the same arithmetic, each lane
with its own bracket, the matrix exponentials of all lanes in one stacked evaluation
(:func:`expm_lanes`).  Numpy hands each lane's products to the same BLAS and LAPACK
routines, with the same shapes, as the core, so each lane's result is the core's to the bit
(``tests/test_batch.py`` holds the two equal).

What the core caches, the batch keeps per lane and stuck pattern
(:class:`~flexjoint.batch.plant.PlantLanes`): the step matrix over ``h``
(:func:`step_matrices`), the scan matrix over ``h / _SCAN_POINTS``, the guard series and
whether the mode's balancing spreads the states (:func:`balance_spreads`), each computed
once, for all the lanes that need it at once, with the core's operations.  The state at the
located event is the core's product at the crossed end of its bracket (the one the root
finding computed where a mode's series does not serve).

A lane whose step the core would discard (a result that is not finite, more than
``_MAX_EVENTS_PER_STEP`` events) is handed back, and its integrator takes the step itself,
so its reason is the core's.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.linalg import _umath_linalg
from numpy.linalg._linalg import _raise_linalgerror_singular

from flexjoint.fmu.plant import core, expm

if TYPE_CHECKING:
    from flexjoint.batch.plant import PlantLanes

__all__ = ["balance_spreads", "exact_matrices", "expm_lanes", "step_and_scan_matrices",
           "step_matrices", "step_with_events"]

_OMEGA = list(core._OMEGA)
_EYE4 = np.eye(4)
_OMEGA_ROWS = np.eye(9)[_OMEGA]
# the coefficients of the Pade approximant's four sums of a6, a4, a2 (the inner sums of U
# and V, then their outer ones), and b1 I, b0 I (9 x 9)
_COEFFICIENTS = np.array([[expm._B13[k] for k in row] for row in
                          ((13, 11, 9), (12, 10, 8), (7, 5, 3), (6, 4, 2))])[:, :, None, None, None]
_IDENTS = np.array([expm._B13[1] * np.eye(9), expm._B13[0] * np.eye(9)])[:, None]
_FEW_BRACKETS = 40  # up to this many brackets, the root finding's updates are plain floats
_FEW = 16  # up to this many norms, the squarings are the core's own function's, one by one


def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`numpy.linalg.solve` of stacks of square systems (L, n, n) of floats: its
    gufunc, called as ``solve`` calls it (the same LAPACK routine), without the checks of
    the arguments' types."""
    with np.errstate(call=_raise_linalgerror_singular, invalid="call", over="ignore",
                     divide="ignore", under="ignore"):
        return _umath_linalg.solve(a, b, signature="dd->d")


def expm_lanes(matrices: np.ndarray, counts: np.ndarray | None = None) -> np.ndarray:
    """:func:`flexjoint.fmu.plant.expm.expm` (without a given scaling) of each matrix of a
    stack (L, n, n).

    The plain scaling and squaring of the core, each matrix with its own number of
    squarings; a matrix that needs more than ``PLAIN_SQUARINGS`` takes the core's function
    itself (balanced).
    """
    if counts is None:  # the squarings of each 1-norm, the sum over rows as expm sums it
        counts = _squarings(np.max(np.sum(np.abs(matrices), axis=1), axis=1))
    special = counts > expm.PLAIN_SQUARINGS
    if not special.any():
        return _expm_plain(matrices, counts)
    result = np.empty_like(matrices)
    for lane in np.flatnonzero(special).tolist():
        result[lane] = expm.expm(matrices[lane])
    plain = np.flatnonzero(~special)
    if plain.size:
        result[plain] = _expm_plain(matrices[plain], counts[plain])
    return result


def _expm_plain(matrices: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """The core's plain ``expm`` of each matrix of a stack (L, n, n), ``counts`` (each at
    most ``PLAIN_SQUARINGS``) its squarings: scaled by ``2**-count``, the Pade approximant,
    squared ``count`` times (those with more squarings than the fewest, together)."""
    levels = counts.tolist()
    most = max(levels, default=0)
    if most:
        matrices = matrices / (2.0 ** counts)[:, None, None]
    u, v = _pade13_parts(matrices)
    square = _solve(v - u, v + u)
    if not most:  # the common case inside a step: no scaling, no squaring
        return square
    fewest = min(levels)
    for _ in range(fewest):
        square = np.matmul(square, square)
    for k in range(fewest, most):
        more = np.nonzero(counts > k)[0]
        part = square[more]
        square[more] = np.matmul(part, part)
    return square


def _squarings(norms: np.ndarray) -> np.ndarray:
    """:func:`expm.squarings` of each norm (the core's own function where ``log2`` is within
    rounding of a whole number, so that ``ceil`` cannot differ; for a few norms, that
    function for each)."""
    if len(norms) <= _FEW:
        return np.array([expm.squarings(norm) for norm in norms.tolist()], dtype=int)
    if not (norms > expm._THETA13).any():
        return np.zeros(len(norms), dtype=int)
    with np.errstate(divide="ignore"):
        powers = np.log2(norms / expm._THETA13)
    counts = np.where(norms > expm._THETA13, np.ceil(powers), 0.0).astype(int)
    close = np.flatnonzero(np.abs(powers - np.round(powers)) < 1e-9)
    for lane in close.tolist():
        counts[lane] = expm.squarings(float(norms[lane]))
    return counts


def _pade13_parts(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``expm._pade13_parts`` of each matrix of a stack: the same products and sums, in the
    same order, the sums of U's and V's alike taken together (one numpy call for both)."""
    n = a.shape[-1]
    idents = _IDENTS if n == 9 else np.array(
        [expm._B13[1] * np.eye(n), expm._B13[0] * np.eye(n)])[:, None]
    powers = np.empty((3, *a.shape))  # a6, a4, a2
    a2 = np.matmul(a, a, out=powers[2])
    a4 = np.matmul(a2, a2, out=powers[1])
    a6 = np.matmul(a4, a2, out=powers[0])
    terms = _COEFFICIENTS * powers  # (4, 3, L, n, n): b_k a6, b_k a4, b_k a2 of each sum
    inner = np.add(terms[:2, 0], terms[:2, 1])  # b13 a6 + b11 a4 + b9 a2, left to right;
    inner += terms[:2, 2]  # and b12 a6 + b10 a4 + b8 a2
    both = np.matmul(a6, inner)  # a6 (...) + b7 a6 + b5 a4 + b3 a2 + b1 I: U's factor;
    both += terms[2:, 0]  # a6 (...) + b6 a6 + b4 a4 + b2 a2 + b0 I: V
    both += terms[2:, 1]
    both += terms[2:, 2]
    both += idents
    return np.matmul(a, both[0]), both[1]


def balance_spreads(augmented: np.ndarray) -> np.ndarray:
    """Whether :func:`expm.balance` of each matrix of a stack (L, n, n) spreads its coupled
    indices beyond ``PLAIN_SPREAD`` (``scaling_range(balance(a)[1], a) > PLAIN_SPREAD``, the
    second value of the core's ``_scaling``).

    The balancing's sweeps with its very operations, for all matrices at once: the sums of a
    row and of a column added left to right (as ``sum`` adds plain floats), the same powers
    of two, each matrix stopping after the first sweep that changes nothing, as ``balance``
    stops.  The last step of ``balance`` scales only indices whose row is zero off the
    diagonal, which are not coupled, so the spread does not depend on it.
    """
    count, n, _ = augmented.shape
    rows = np.abs(augmented)  # rows[l, i, k]; columns[l, k, i] is the same matrix transposed
    diagonal = np.arange(n)
    rows[:, diagonal, diagonal] = 0.0
    columns = np.ascontiguousarray(rows.transpose(0, 2, 1))
    d = np.ones((count, n))
    bound = rows.any(axis=2)  # a nonzero row off the diagonal
    coupled = bound & columns.any(axis=2)
    sweeping = np.ones(count, dtype=bool)
    for _ in range(expm._BALANCE_SWEEPS):
        changed = np.zeros(count, dtype=bool)
        for i in range(n):
            active = sweeping & bound[:, i]
            if not active.any():
                continue
            column = _sum_left_to_right(columns[:, i])
            row = _sum_left_to_right(rows[:, i])
            active &= column != 0.0
            f, c, r = np.ones(count), column.copy(), row.copy()
            up = active & (c < r / 2.0)
            while up.any():
                c[up], r[up], f[up] = c[up] * 2.0, r[up] / 2.0, f[up] * 2.0
                up &= c < r / 2.0
            down = active & (c >= 2.0 * r)
            while down.any():
                c[down], r[down], f[down] = c[down] / 2.0, r[down] * 2.0, f[down] / 2.0
                down &= c >= 2.0 * r
            scaled = np.flatnonzero(active & (c + r < 0.95 * (column + row)))
            if scaled.size:
                factor = f[scaled][:, None]
                rows[scaled, :, i] *= factor  # the column, then the row, as balance does
                columns[scaled, i, :] *= factor
                rows[scaled, i, :] /= factor
                columns[scaled, :, i] /= factor
                d[scaled, i] *= f[scaled]
                changed[scaled] = True
        sweeping &= changed
        if not sweeping.any():
            break
    with np.errstate(invalid="ignore"):
        spread = (np.max(np.where(coupled, d, -np.inf), axis=1)
                  / np.min(np.where(coupled, d, np.inf), axis=1))
    return np.where(coupled.any(axis=1), spread, 1.0) > expm.PLAIN_SPREAD


def _sum_left_to_right(values: np.ndarray) -> np.ndarray:
    """``values[:, 0] + values[:, 1] + ...`` for each row of (L, n)."""
    total = values[:, 0].copy()
    for k in range(1, values.shape[1]):
        total += values[:, k]
    return total


def exact_matrices(plants: PlantLanes, lanes: np.ndarray, patterns: np.ndarray,
                   t: np.ndarray, ab: np.ndarray | None = None,
                   spread: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`PlantIntegrator._exact_matrices` of each lane's stuck pattern over its ``t``:
    ``[Phi | Gamma]`` (L, 5, 9) and ``[A | B]`` (L, 5, 9).

    The plain exponentials of all lanes at once, a stuck joint's speed row then set to the
    identity's, as the core sets it; a lane whose mode the core balances (its balancing
    spreads the states far, or the matrix needs many squarings) takes its integrator's own
    :meth:`_exact_matrices`.  ``ab`` and ``spread``, when given, are the lanes'
    ``plants.mode_ab[lanes, patterns]`` and ``plants.spreads(lanes, patterns)``.
    """
    if ab is None:
        ab = plants.mode_ab[lanes, patterns]
    if spread is None:
        spread = plants.spreads(lanes, patterns)
    count = len(lanes)
    augmented = np.zeros((count, 9, 9))
    np.multiply(ab, t[:, None, None], out=augmented[:, :5, :])
    norms = np.maximum.reduce(np.add.reduce(np.abs(augmented[:, :5, :]), axis=1),
                              axis=1)  # np.max(np.sum(...)): rows 5-8 are 0
    counts = _squarings(norms)
    balanced = (counts > expm.PLAIN_SQUARINGS) | spread
    if not balanced.any():
        pg = _expm_plain(augmented, counts)[:, :5, :]
        plain = None
    else:
        pg = np.empty((count, 5, 9))
        plain = np.flatnonzero(~balanced)
        if plain.size:
            pg[plain] = _expm_plain(augmented[plain], counts[plain])[:, :5, :]
    if patterns.any():
        for j, omega in enumerate(_OMEGA):
            held = patterns & (1 << j) != 0
            if plain is not None:
                held &= ~balanced
            if held.any():
                pg[held, omega, :] = 0.0
                pg[held, omega, omega] = 1.0
    if plain is not None:
        for k in np.flatnonzero(balanced).tolist():
            pattern = int(patterns[k])
            integrator = plants.integrators[int(lanes[k])]
            pg[k] = integrator._exact_matrices(bool(pattern & 1), bool(pattern & 2),
                                               float(t[k]))[0]
    return pg, ab


def step_matrices(plants: PlantLanes, lanes: np.ndarray, patterns: np.ndarray,
                  t: np.ndarray) -> np.ndarray:
    """:meth:`PlantIntegrator._step_matrix` of each lane's stuck pattern over its ``t``
    (L, 23, 9): the core's products of its exact matrices, stacked."""
    pg, ab = exact_matrices(plants, lanes, patterns, t)
    return _step_rows(plants, lanes, pg, ab)


def step_and_scan_matrices(plants: PlantLanes, lanes: np.ndarray, patterns: np.ndarray,
                           t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`step_matrices` over ``t`` and the scan's ``[Phi | Gamma]`` over
    ``t / _SCAN_POINTS`` (the core's ``_first_event``), the exponentials of both together."""
    count = len(lanes)
    pg, ab = exact_matrices(plants, np.concatenate([lanes, lanes]),
                            np.concatenate([patterns, patterns]),
                            np.concatenate([t, t / core._SCAN_POINTS]))
    return _step_rows(plants, lanes, pg[:count], ab[:count]), pg[count:]


def _step_rows(plants: PlantLanes, lanes: np.ndarray, pg: np.ndarray, ab: np.ndarray
               ) -> np.ndarray:
    """The step matrices (L, 23, 9) of :meth:`PlantIntegrator._step_matrix` from each lane's
    exact matrices ``[Phi | Gamma]`` and ``[A | B]``."""
    count = len(lanes)
    z_end = np.zeros((count, 9, 9))
    z_end[:, :5] = pg
    z_end[:, 5:, 5:] = _EYE4
    tz = plants.torque[lanes]
    omega_rate = ab[:, _OMEGA, :]
    torque_rate = np.matmul(tz[:, :, :5], ab)
    return np.concatenate([
        z_end, omega_rate, np.matmul(tz, z_end), torque_rate,
        np.matmul(omega_rate, z_end), np.matmul(torque_rate, z_end), tz,
        np.broadcast_to(_OMEGA_ROWS, (count, 2, 9)),
    ], axis=1)


class _Lanes:
    """The lanes of one event step: their plants' data, state, modes and time left."""

    def __init__(self, plants: PlantLanes, lanes: np.ndarray, z: np.ndarray,
                 modes: np.ndarray) -> None:
        self.plants = plants
        self.index = lanes
        self.torque_z = plants.torque[lanes]  # (L, 2, 9)
        self.friction = plants.friction[lanes]
        self.frictional = plants.frictional[lanes]
        self.z = z.copy()  # (L, 9)
        self.modes = modes.copy()  # (L, 2)

    def patterns(self, rows: np.ndarray) -> np.ndarray:
        """Each lane's stuck pattern (joint I stuck: 1, joint II stuck: 2)."""
        stuck = self.modes[rows] == 0.0
        return stuck[:, 0] + 2 * stuck[:, 1]

    def resolve(self, rows: np.ndarray, e_a: np.ndarray, tau_d2: np.ndarray) -> None:
        """:meth:`_resolve_modes` for the lanes ``rows``: inputs into ``z``, modes anew."""
        z = self.z
        z[rows, 5] = e_a[rows]
        z[rows, 6] = tau_d2[rows]
        omega = z[rows][:, _OMEGA]
        torque = np.matmul(self.torque_z[rows], z[rows][:, :, None])[:, :, 0]
        at_rest = np.where(np.abs(torque) <= self.friction[rows], 0.0,
                           np.where(torque > 0.0, 1.0, -1.0))
        modes = np.where(omega != 0.0, np.where(omega > 0.0, 1.0, -1.0), at_rest)
        self.modes[rows] = np.where(self.frictional[rows], modes, 1.0)
        z[rows, 7:9] = self.plants.minus_friction[self.index[rows]] * self.modes[rows]

    def step_matrix(self, rows: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_step_matrix` (uncached) of each lane's mode over its ``t``: (L, 23, 9),
        and the scan's matrix over ``t / _SCAN_POINTS`` (L, 5, 9)."""
        return step_and_scan_matrices(self.plants, self.index[rows], self.patterns(rows), t)


class _Fixed:
    """Lanes of an event step in their current modes, with what stays fixed while the scan
    and the root finding move along the step: the modes, the matrices ``[A | B]``, whether
    the core balances them, the inputs' part of the torques."""

    def __init__(self, group: _Lanes, rows: np.ndarray) -> None:
        plants = group.plants
        self.plants = plants
        self.lanes = group.index[rows]
        self.patterns = group.patterns(rows)
        self.z = group.z[rows]  # (L, 9), a copy
        self.modes = group.modes[rows]
        self.sliding = self.modes != 0.0
        self.all_sliding = bool(self.sliding.all())
        self.frictional = group.frictional[rows]
        self.all_frictional = bool(self.frictional.all())
        self.friction = group.friction[rows]
        self._ab: np.ndarray | None = None
        self._spread: np.ndarray | None = None
        if not self.all_sliding:  # the core's torques: tz[:, :5] @ x + tz[:, 5:] @ z[5:]
            tz = group.torque_z[rows]
            self.tz_state = tz[:, :, :5]
            self.tz_inputs = np.matmul(tz[:, :, 5:], self.z[:, 5:, None])[:, :, 0]

    def mode_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """The lanes' ``plants.mode_ab[lanes, patterns]`` and
        ``plants.spreads(lanes, patterns)``, looked up when first asked."""
        if self._ab is None:
            self._ab = self.plants.mode_ab[self.lanes, self.patterns]
            self._spread = self.plants.spreads(self.lanes, self.patterns)
        return self._ab, self._spread

    def guards(self, sub: np.ndarray | slice, x: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """The core's ``_joint_guards`` of the lanes ``sub`` at state ``x``: whether a guard
        has crossed (L,) and each joint's guard (L, 2; inf without friction)."""
        torque = None
        if not self.all_sliding:
            torque = np.matmul(self.tz_state[sub], x[:, :, None])[:, :, 0]
            torque += self.tz_inputs[sub]
        return self._judge(sub, x[:, 1::2], torque)

    def series_guards(self, sub: np.ndarray, values: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        """The core's ``_signal_guards`` of the lanes ``sub``: :meth:`guards` from the
        speeds and torques ``values`` (L, 4)."""
        return self._judge(sub, values[:, :2], None if self.all_sliding else values[:, 2:])

    def _judge(self, sub: np.ndarray | slice, omega: np.ndarray, torque: np.ndarray | None
               ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`guards` from the joints' speeds and (unless all slide) torques (L, 2)."""
        speed = self.modes[sub] * omega
        if torque is None:
            crossed, guards = speed <= 0.0, speed
        else:
            torque = np.abs(torque)
            friction, sliding = self.friction[sub], self.sliding[sub]
            crossed = np.where(sliding, speed <= 0.0, torque > friction)
            guards = np.where(sliding, speed, friction - torque)
        if not self.all_frictional:
            frictional = self.frictional[sub]
            guards = np.where(frictional, guards, np.inf)
            crossed &= frictional
        return crossed.any(axis=1), guards

    def crossed(self, sub: np.ndarray | slice, x: np.ndarray) -> np.ndarray:
        """:meth:`_crossed` of the lanes ``sub`` at state ``x``: a sliding joint's speed
        reached or passed zero, a stuck one's torque exceeds its friction."""
        out = self.modes[sub] * x[:, 1::2] <= 0.0
        if not self.all_sliding:
            torque = np.matmul(self.tz_state[sub], x[:, :, None])[:, :, 0]
            torque += self.tz_inputs[sub]
            out = np.where(self.sliding[sub], out, np.abs(torque) > self.friction[sub])
        if not self.all_frictional:
            out &= self.frictional[sub]
        return out.any(axis=1)


def step_with_events(plants: PlantLanes, lanes: np.ndarray, z: np.ndarray, modes: np.ndarray,
                     rows: np.ndarray, h: float) -> tuple[np.ndarray, list[int]]:
    """One step of ``h`` with event location for the lanes ``lanes`` of ``plants``.

    Parameters
    ----------
    plants : PlantLanes
        The batch's plants.
    lanes : ndarray of int
        The lanes stepped here (their step needs an event search).
    z : ndarray (L, 9)
        Their ``z`` with the step's inputs and friction of ``modes`` set.
    modes : ndarray (L, 2)
        Their modes at the start of the step.
    rows : ndarray (L, 23)
        Their step matrices applied to ``z`` (the end of the step if no event).
    h : float
        The step.

    Returns
    -------
    tuple
        The lanes' ``z`` at the end of the step (L, 9), and the positions (into ``lanes``)
        of those the core must step itself (it discards their step).
    """
    from flexjoint.batch.plant import finite_sum, needs_search

    group = _Lanes(plants, lanes, z, modes)
    count = len(lanes)
    e_a, tau_d2 = z[:, 5].copy(), z[:, 6].copy()
    before = z[:, :5].copy()
    t_left = np.full(count, h)
    todo = np.arange(count)
    ends = rows
    scans = None  # the scan matrices of the rest of the step, after an event
    refused: list[int] = []
    for iteration in range(core._MAX_EVENTS_PER_STEP):
        if iteration:
            group.resolve(todo, e_a, tau_d2)
            q, scans = group.step_matrix(todo, t_left[todo])
            ends = np.matmul(q, group.z[todo][:, :, None])[:, :, 0]
        if iteration:
            search = needs_search(ends, group.modes[todo], group.friction[todo],
                                  group.frictional[todo], t_left[todo][:, None])
            where = np.flatnonzero(search) if search.any() else None
        else:  # the lanes are here because their step needs the search
            where = todo
        t_event = np.full(len(todo), np.nan)
        x_event = np.empty((len(todo), 5))
        if where is not None:
            t_event[where], x_event[where] = _first_event(
                group, todo[where], t_left[todo[where]], h,
                None if scans is None else scans[where])
        no_event = np.isnan(t_event)
        if no_event.any():
            finished = todo[no_event]
            finite = finite_sum(ends[no_event, :5])
            group.z[finished[finite]] = ends[no_event][finite, :9]
            refused += finished[~finite].tolist()
        moving = todo[~no_event]
        if not moving.size:
            todo = moving
            break
        times = t_event[~no_event]
        group.z[moving, :5] = x_event[~no_event]  # the core's _propagate(t_event)
        _snap_stopped_joints(group, moving)
        t_left[moving] -= times
        done = moving[t_left[moving] <= 0.0]
        if done.size:
            finite = finite_sum(group.z[done, :5])
            refused += done[~finite].tolist()
        todo = moving[t_left[moving] > 0.0]
        if not todo.size:
            break
    refused += todo.tolist()  # more events than the core takes in a step
    group.z[refused, :5] = before[refused]
    return group.z, sorted(refused)


def _first_event(group: _Lanes, rows: np.ndarray, t: np.ndarray, h: float,
                 scans: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`_first_event`: the time of each lane's first mode change within ``(0, t]``,
    NaN where there is none, and the state (5,) there (the product the core's
    :meth:`_propagate` gives at that time; undefined where there is none).  ``scans``, when
    given, are the lanes' scan matrices over ``t / _SCAN_POINTS``.

    The scan's points are the core's products, one after the other; whether a guard has
    crossed is then asked at all of them at once (the first point that has one is the
    core's, which stops there: the points after it change nothing).
    """
    fixed = _Fixed(group, rows)
    count = len(rows)
    dt = t / core._SCAN_POINTS
    whole = t == h
    if scans is not None:
        pg = scans
    elif whole.all():  # a whole step: the scan matrix over h / 8 of each lane's mode, kept
        pg = fixed.plants.scan_matrices(fixed.lanes, fixed.patterns)
    else:
        pg = np.empty((count, 5, 9))
        if whole.any():
            pg[whole] = fixed.plants.scan_matrices(fixed.lanes[whole], fixed.patterns[whole])
        rest = np.flatnonzero(~whole)
        pg[rest] = exact_matrices(fixed.plants, fixed.lanes[rest], fixed.patterns[rest],
                                  dt[rest])[0]
    z = fixed.z.copy()
    points = np.empty((count, core._SCAN_POINTS, 5))
    for k in range(core._SCAN_POINTS):
        x = np.matmul(pg, z[:, :, None])[:, :, 0]
        z[:, :5] = x
        points[:, k] = x
    with np.errstate(over="ignore", invalid="ignore"):  # points past a lane's end of range
        hit = fixed.crossed(np.repeat(np.arange(count), core._SCAN_POINTS),
                            points.reshape(-1, 5)).reshape(count, core._SCAN_POINTS)
    out = np.full(count, np.nan)
    x = np.empty((count, 5))
    found = np.flatnonzero(hit.any(axis=1))
    if found.size:
        k = np.argmax(hit[found], axis=1)  # the first crossed point, from 0
        x_hi = points[found, k]
        x_lo = np.where((k > 0)[:, None], points[found, k - 1], fixed.z[found, :5])
        out[found], x[found] = _bisect(fixed, found, k * dt[found], (k + 1) * dt[found],
                                       x_lo, x_hi)
    return out, x


def _bisect(fixed: _Fixed, rows: np.ndarray, lo: np.ndarray, hi: np.ndarray,
            x_lo: np.ndarray, x_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`_bisect` for each lane's bracket: Illinois on the guard of the joint that
    crossed, the estimate kept half the tolerance inside the bracket, the same iterations
    and arithmetic, until each bracket is below ``_ROOT_TOL``; the crossed ends and the
    states there (the core's ``_propagate`` of the end, which ``_step_once`` takes).

    ``rows`` index the lanes of ``fixed``; ``x_lo`` and ``x_hi`` are the scan's states at
    the ends.  The guards at the estimates come from each lane's guard series where it
    serves, else from the exact solution (:class:`_Estimates`).  The brackets still open
    are kept together, in order (a lane's values do not depend on which others are open).
    """
    count = len(rows)
    g_lo = fixed.guards(rows, x_lo)[1]  # (L, 2): each joint's
    g_hi = fixed.guards(rows, x_hi)[1]
    estimates = _Estimates(fixed, rows, lo, hi, x_lo, x_hi)
    if count <= _FEW_BRACKETS:
        ends, states = _bisect_few(estimates, lo.tolist(), hi.tolist(), g_lo.tolist(),
                                   g_hi.tolist(), x_hi)
    else:
        ends, states = _bisect_many(estimates, lo, hi, g_lo, g_hi, x_hi)
    return ends, estimates.finish(ends, states)


class _Estimates:
    """The guards at the root finding's estimates for a set of brackets: from the guard
    series about the nearer end of each first bracket where the lane's series serves (the
    core's ``_series_at`` and ``guard_values``), else from the exact solution; the exact
    states at the crossed ends once the brackets are closed."""

    def __init__(self, fixed: _Fixed, rows: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 x_lo: np.ndarray, x_hi: np.ndarray) -> None:
        self.fixed, self.rows = fixed, rows
        self.lanes, self.patterns = fixed.lanes[rows], fixed.patterns[rows]
        self.z = fixed.z[rows][:, :, None]
        self.starts, self.stops = lo.copy(), hi.copy()
        self.span = fixed.plants.h / (2 * core._SCAN_POINTS)
        ends = np.repeat(self.z, 2, axis=2)  # (L, 9, 2): the bracket's ends
        ends[:, :5, 0], ends[:, :5, 1] = x_lo, x_hi
        coefficients, self.serves = fixed.plants.series(self.lanes, self.patterns, ends)
        self.all_serve = bool(self.serves.all())
        self.coefficients = coefficients.transpose(0, 2, 1).reshape(
            len(rows), 2, 4, core._SERIES_TERMS)
        self.ab, self.spread = fixed.mode_matrices()

    def at(self, positions: np.ndarray, c: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Whether a guard has crossed and each joint's guard at estimate ``c`` of each
        bracket ``positions`` (into the brackets), and the exact states there where the
        series does not serve (None when it serves all)."""
        if self.all_serve:
            return (*self._series_guards(positions, c), None)
        serves = self.serves[positions]
        if not serves.any():
            return self._exact_guards(positions, c)
        crossed, g = np.empty(len(positions), dtype=bool), np.empty((len(positions), 2))
        x = np.empty((len(positions), 5))  # the exact states where the series does not serve
        crossed[serves], g[serves] = self._series_guards(positions[serves], c[serves])
        rest = ~serves
        crossed[rest], g[rest], x[rest] = self._exact_guards(positions[rest], c[rest])
        return crossed, g, x

    def _series_guards(self, positions: np.ndarray, c: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
        starts, stops = self.starts[positions], self.stops[positions]
        near = c - starts > stops - c  # False: about the start, the core's near = 0
        u = (c - np.where(near, stops, starts)) / self.span
        values = core.guard_values(self.coefficients[positions, near.astype(np.intp)], u)
        return self.fixed.series_guards(self.rows[positions], values)

    def _exact_guards(self, positions: np.ndarray, c: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rows = self.rows[positions]
        pg = exact_matrices(self.fixed.plants, self.lanes[positions], self.patterns[positions],
                            c, self.ab[rows], self.spread[rows])[0]
        x = np.matmul(pg, self.z[positions])[:, :, 0]  # the core's _propagate(c)
        return (*self.fixed.guards(rows, x), x)

    def finish(self, ends: np.ndarray, states: np.ndarray) -> np.ndarray:
        """The states at the crossed ends: the exact ones the iterations left in ``states``
        where the series does not serve, the core's ``_propagate`` of the end elsewhere."""
        serving = np.flatnonzero(self.serves)
        if serving.size:
            rows = self.rows[serving]
            pg = exact_matrices(self.fixed.plants, self.lanes[serving], self.patterns[serving],
                                ends[serving], self.ab[rows], self.spread[rows])[0]
            states[serving] = np.matmul(pg, self.z[serving])[:, :, 0]
        return states


def _bisect_many(estimates: _Estimates, lo: np.ndarray, hi: np.ndarray, g_lo: np.ndarray,
                 g_hi: np.ndarray, x_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The iterations of :func:`_bisect` for many brackets, as arrays."""
    count = len(lo)
    ends, states = np.empty(count), np.empty((count, 5))
    side = np.zeros(count)
    nudges = np.full(count, core._NUDGES)
    open_ = np.arange(count)
    for _ in range(core._BISECTIONS):
        width = hi - lo
        closed = width <= core._ROOT_TOL
        if closed.any():
            ends[open_[closed]], states[open_[closed]] = hi[closed], x_hi[closed]
            keep = ~closed
            open_, lo, hi, g_lo, g_hi, side, nudges, x_hi, width = (
                a[keep] for a in (open_, lo, hi, g_lo, g_hi, side, nudges, x_hi, width))
            if not open_.size:
                return ends, states
        brackets = np.arange(len(open_))
        active = np.where(g_hi[:, 0] <= g_hi[:, 1], 0, 1)  # the core's active_guard
        c, nudged = _estimates(lo, hi, width, g_lo[brackets, active],
                               g_hi[brackets, active], nudges > 0)
        nudges -= nudged
        crossed, g, x = estimates.at(open_, c)
        # a crossed estimate is the new hi (lo's active guard halved if lo stayed twice),
        # any other the new lo (likewise hi's)
        halve = crossed & (side == -1.0)
        g_lo[brackets[halve], active[halve]] *= 0.5
        halve = ~crossed & (side == 1.0)
        g_hi[brackets[halve], active[halve]] *= 0.5
        g_lo = np.where(crossed[:, None], g_lo, g)
        g_hi = np.where(crossed[:, None], g, g_hi)
        hi = np.where(crossed, c, hi)
        lo = np.where(crossed, lo, c)
        if x is not None:
            x_hi = np.where(crossed[:, None], x, x_hi)
        side = np.where(crossed, -1.0, 1.0)
    ends[open_], states[open_] = hi, x_hi
    return ends, states


def _estimates(lo: np.ndarray, hi: np.ndarray, width: np.ndarray, follow_lo: np.ndarray,
               follow_hi: np.ndarray, may_nudge: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`flexjoint.fmu.plant.core.illinois_estimate` of each bracket, its comparisons in
    its order: the estimates, and which are nudges."""
    margin = 0.5 * core._ROOT_TOL
    with np.errstate(divide="ignore", invalid="ignore"):
        secant = hi - follow_hi * width / (follow_hi - follow_lo)
    secant[follow_hi == follow_lo] = np.nan  # the core's: no root
    inside = (lo < secant) & (secant < hi)
    low, high = lo + margin, hi - margin
    nudge_low = ~inside & may_nudge & (secant <= lo)
    nudge_high = ~inside & may_nudge & ~nudge_low & (secant >= hi)
    c = np.select([inside & (secant < low), inside & (secant > high), inside,
                   nudge_low, nudge_high],
                  [low, high, secant, low, high], lo + 0.5 * width)
    return c, nudge_low | nudge_high


def _bisect_few(estimates: _Estimates, lo: list[float], hi: list[float],
                g_lo: list[list[float]], g_hi: list[list[float]], x_hi: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """The iterations of :func:`_bisect` for a few brackets, their ends and guard values
    as plain floats: each lane's estimate and update are the core's own lines, the guards
    of the lanes still open worked out together."""
    count = len(lo)
    states = x_hi.copy()
    side = [0] * count
    nudges = [core._NUDGES] * count
    open_ = list(range(count))
    for _ in range(core._BISECTIONS):
        open_ = [k for k in open_ if hi[k] - lo[k] > core._ROOT_TOL]
        if not open_:
            break
        active = [core.active_guard(g_hi[k]) for k in open_]
        c = []
        for k, a in zip(open_, active):
            estimate, nudged = core.illinois_estimate(lo[k], hi[k], g_lo[k][a], g_hi[k][a],
                                                      nudges[k] > 0)
            nudges[k] -= nudged
            c.append(estimate)
        crossed, g, x = estimates.at(np.array(open_), np.array(c))
        for position, (k, c_k, a, hit, values) in enumerate(zip(open_, c, active,
                                                                crossed.tolist(), g.tolist())):
            lo[k], hi[k], g_lo[k], g_hi[k], side[k] = core.illinois_update(
                lo[k], hi[k], g_lo[k], g_hi[k], side[k], c_k, values, hit, a)
            if hit and x is not None:
                states[k] = x[position]
    return np.array(hi), states


def _snap_stopped_joints(group: _Lanes, rows: np.ndarray) -> None:
    """:meth:`_snap_stopped_joints`: a sliding joint that reached or crossed zero stops."""
    z = group.z
    modes = group.modes[rows]
    for j, column in enumerate(_OMEGA):
        stop = (group.frictional[rows, j] & (modes[:, j] != 0.0)
                & (z[rows, column] * modes[:, j] <= 0.0))
        z[rows[stop], column] = 0.0
