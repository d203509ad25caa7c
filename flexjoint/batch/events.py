"""Steps with stick-slip events for many lanes at once: the plant core's event location as arrays.

A step in which a friction guard crosses zero, or comes within reach of it, is where the
plant core spends its time: :meth:`PlantIntegrator._step_once` scans the step at
``_SCAN_POINTS`` points, locates the first crossing by Illinois root finding on the exact
solution (a matrix exponential per iteration), moves the state there, decides the modes
anew and goes on with the rest of the step.  :func:`step_with_events` does exactly that for
every lane of a batch that needs it at once: the same loop, the same scan, the same
iterations with the same arithmetic, each lane with its own bracket, the matrix exponentials
of all lanes in one stacked evaluation (:func:`expm_lanes`).  Numpy hands each lane's
products to the same BLAS and LAPACK routines, with the same shapes, as the core, so each
lane's result is the core's to the bit (``tests/test_batch.py`` holds the two equal); the
core's caches (the scan matrices) are read and filled as the core would.

A lane whose step the core would discard (a result that is not finite, more than
``_MAX_EVENTS_PER_STEP`` events) is handed back, and its integrator takes the step itself,
so its reason is the core's.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from flexjoint.fmu.plant import core, expm

if TYPE_CHECKING:
    from flexjoint.batch.plant import PlantLanes

__all__ = ["expm_lanes", "step_with_events"]

_OMEGA = list(core._OMEGA)


def expm_lanes(matrices: np.ndarray, counts: np.ndarray | None = None) -> np.ndarray:
    """:func:`flexjoint.fmu.plant.expm.expm` (without a given scaling) of each matrix of a
    stack (L, n, n).

    The plain scaling and squaring of the core, each matrix with its own number of
    squarings; a matrix that needs more than ``PLAIN_SQUARINGS`` takes the core's function
    itself (balanced).
    """
    if counts is None:  # the squarings of each 1-norm, the sum over rows as expm sums it
        counts = _squarings(np.max(np.sum(np.abs(matrices), axis=1), axis=1))
    most = int(counts.max(initial=0))
    if most == 0:  # the common case inside a step: no scaling, no squaring
        u, v = _pade13_parts(matrices)
        return np.linalg.solve(v - u, v + u)
    result = np.empty_like(matrices)
    special = counts > expm.PLAIN_SQUARINGS
    for lane in np.flatnonzero(special).tolist():
        result[lane] = expm.expm(matrices[lane])
    plain = np.flatnonzero(~special) if special.any() else slice(None)
    if not special.all():
        counts = counts[plain]
        scaled = matrices[plain] / (2.0 ** counts)[:, None, None]
        u, v = _pade13_parts(scaled)
        square = np.linalg.solve(v - u, v + u)
        for k in range(int(counts.max(initial=0))):
            more = counts > k
            if more.all():
                square = square @ square
            else:
                square[more] = square[more] @ square[more]
        result[plain] = square
    return result


def _squarings(norms: np.ndarray) -> np.ndarray:
    """:func:`expm.squarings` of each norm (the core's own function where ``log2`` is within
    rounding of a whole number, so that ``ceil`` cannot differ)."""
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
    """``expm._pade13_parts`` of each matrix of a stack: the same products and sums."""
    b = expm._B13
    ident = np.eye(a.shape[-1])
    a2 = a @ a
    a4 = a2 @ a2
    a6 = a4 @ a2
    u = a @ (a6 @ (b[13] * a6 + b[11] * a4 + b[9] * a2)
             + b[7] * a6 + b[5] * a4 + b[3] * a2 + b[1] * ident)
    v = (a6 @ (b[12] * a6 + b[10] * a4 + b[8] * a2)
         + b[6] * a6 + b[4] * a4 + b[2] * a2 + b[0] * ident)
    return u, v


class _Lanes:
    """The lanes of one event step: their plants' data, state, modes and time left."""

    def __init__(self, plants: PlantLanes, lanes: np.ndarray, z: np.ndarray,
                 modes: np.ndarray) -> None:
        self.plants = plants
        self.index = lanes
        self.integrators = [plants.integrators[lane] for lane in lanes.tolist()]
        self.torque_z = plants.torque[lanes]  # (L, 2, 9)
        self.friction = plants.friction[lanes]
        self.frictional = plants.frictional[lanes]
        self.z = z.copy()  # (L, 9)
        self.modes = modes.copy()  # (L, 2)

    def patterns(self, rows: np.ndarray) -> np.ndarray:
        """Each lane's stuck pattern (joint I stuck: 1, joint II stuck: 2)."""
        stuck = self.modes[rows] == 0.0
        return stuck[:, 0] + 2 * stuck[:, 1]

    def exact(self, rows: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_exact_matrices` of each lane's mode over its ``t``: ``[Phi | Gamma]``
        (5 x 9) and ``[A | B]``.

        The plain exponentials of all lanes at once, a stuck joint's speed row then set to
        the identity's, as the core sets it; a lane whose mode the core balances (its
        balancing spreads the states far, or the matrix needs many squarings) takes its
        integrator's own :meth:`_exact_matrices`.
        """
        patterns = self.patterns(rows)
        lanes = self.index[rows]
        ab = self.plants.mode_ab[lanes, patterns]
        augmented = np.zeros((len(rows), 9, 9))
        np.multiply(ab, t[:, None, None], out=augmented[:, :5, :])
        norms = np.max(np.sum(np.abs(augmented), axis=1), axis=1)
        counts = _squarings(norms)
        balanced = (counts > expm.PLAIN_SQUARINGS) | self.plants.spreads(lanes, patterns)
        if not balanced.any():
            pg = expm_lanes(augmented, counts)[:, :5, :]
            plain = None
        else:
            pg = np.empty((len(rows), 5, 9))
            plain = np.flatnonzero(~balanced)
            if plain.size:
                pg[plain] = expm_lanes(augmented[plain], counts[plain])[:, :5, :]
        for j, omega in enumerate(_OMEGA):
            held = patterns & (1 << j) != 0
            if plain is not None:
                held &= ~balanced
            if held.any():
                pg[held, omega, :] = 0.0
                pg[held, omega, omega] = 1.0
        if plain is not None:
            stuck = self.modes[rows] == 0.0
            for k in np.flatnonzero(balanced).tolist():
                integrator = self.integrators[rows[k]]
                pg[k] = integrator._exact_matrices(bool(stuck[k, 0]), bool(stuck[k, 1]),
                                                   float(t[k]))[0]
        return pg, ab

    def propagate(self, rows: np.ndarray, t: np.ndarray, z: np.ndarray | None = None
                  ) -> np.ndarray:
        """Each lane's state after ``t`` in its current mode, from its ``z`` (or ``z``)."""
        pg, _ = self.exact(rows, t)
        start = self.z[rows] if z is None else z
        return np.matmul(pg, start[:, :, None])[:, :, 0]

    def torques(self, rows: np.ndarray, x: np.ndarray, z: np.ndarray | None = None
                ) -> np.ndarray:
        """The torque on each joint at state ``x`` (inputs from ``z``), as ``_crossed``."""
        tz = self.torque_z[rows]
        inputs = (self.z[rows] if z is None else z)[:, 5:, None]
        return (np.matmul(tz[:, :, :5], x[:, :, None]) + np.matmul(tz[:, :, 5:], inputs)
                )[:, :, 0]

    def crossed(self, rows: np.ndarray, x: np.ndarray, z: np.ndarray | None = None
                ) -> np.ndarray:
        """:meth:`_crossed`: a sliding joint's speed reached or passed zero, a stuck one's
        torque exceeds its friction."""
        modes = self.modes[rows]
        sliding = modes != 0.0
        out = sliding & (modes * x[:, _OMEGA] <= 0.0)
        if not sliding.all():
            out |= ~sliding & (np.abs(self.torques(rows, x, z)) > self.friction[rows])
        return (out & self.frictional[rows]).any(axis=1)

    def guards(self, rows: np.ndarray, x: np.ndarray, z: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_crossed` and :meth:`_guard_floor` (the smallest guard of the joints with
        friction) at state ``x``, the torques worked out once for both."""
        modes = self.modes[rows]
        sliding = modes != 0.0
        speed = modes * x[:, _OMEGA]
        frictional = self.frictional[rows]
        if sliding.all():
            crossed = speed <= 0.0
            values = speed
        else:
            torque = np.abs(self.torques(rows, x, z))
            friction = self.friction[rows]
            crossed = np.where(sliding, speed <= 0.0, torque > friction)
            values = np.where(sliding, speed, friction - torque)
        values = np.where(frictional, values, np.inf)
        return (crossed & frictional).any(axis=1), np.minimum(values[:, 0], values[:, 1])

    def guard_floor(self, rows: np.ndarray, x: np.ndarray, z: np.ndarray | None = None
                    ) -> np.ndarray:
        """:meth:`_guard_floor`: the smallest guard of the joints with friction."""
        return self.guards(rows, x, self.z[rows] if z is None else z)[1]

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

    def step_matrix(self, rows: np.ndarray, t: np.ndarray) -> np.ndarray:
        """:meth:`_step_matrix` (uncached) of each lane's mode over its ``t``: (L, 23, 9)."""
        pg, ab = self.exact(rows, t)
        count = len(rows)
        z_end = np.zeros((count, 9, 9))
        z_end[:, :5] = pg
        z_end[:, 5:, 5:] = np.eye(4)
        tz = self.torque_z[rows]
        omega_rate = ab[:, _OMEGA, :]
        torque_rate = np.matmul(tz[:, :, :5], ab)
        return np.concatenate([
            z_end, omega_rate, np.matmul(tz, z_end), torque_rate,
            np.matmul(omega_rate, z_end), np.matmul(torque_rate, z_end), tz,
            np.broadcast_to(np.eye(9)[_OMEGA], (count, 2, 9)),
        ], axis=1)

    def scan_matrices(self, rows: np.ndarray, dt: np.ndarray) -> np.ndarray:
        """The core's scan matrix ``Phi | Gamma`` over ``dt`` of each lane's mode, from its
        integrator's cache (filled, as the core fills it, where missing)."""
        stuck = self.modes[rows] == 0.0
        keys = [(bool(s[0]), bool(s[1]), float(d)) for s, d in zip(stuck, dt)]
        found = [self.integrators[r]._scan_cache.get(key) for r, key in zip(rows, keys)]
        missing = [k for k, pg in enumerate(found) if pg is None]
        if missing:
            computed = self.exact(rows[missing], dt[missing])[0]
            for k, pg in zip(missing, computed):
                cache = self.integrators[rows[k]]._scan_cache
                if len(cache) > 64:
                    cache.clear()
                cache[keys[k]] = found[k] = pg
        return np.array(found)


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
    refused: list[int] = []
    for iteration in range(core._MAX_EVENTS_PER_STEP):
        if iteration:
            group.resolve(todo, e_a, tau_d2)
            ends = np.matmul(group.step_matrix(todo, t_left[todo]),
                             group.z[todo][:, :, None])[:, :, 0]
        search = needs_search(ends, group.modes[todo], group.friction[todo],
                              group.frictional[todo], t_left[todo][:, None])
        t_event = np.full(len(todo), np.nan)
        if search.any():
            where = np.flatnonzero(search)
            t_event[where] = _first_event(group, todo[where], t_left[todo[where]])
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
        group.z[moving, :5] = group.propagate(moving, times)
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


def _first_event(group: _Lanes, rows: np.ndarray, t: np.ndarray) -> np.ndarray:
    """:meth:`_first_event`: the time of each lane's first mode change within ``(0, t]``,
    NaN where there is none."""
    dt = t / core._SCAN_POINTS
    pg = group.scan_matrices(rows, dt)
    z = group.z[rows].copy()
    first = np.zeros(len(rows), dtype=int)
    for k in range(1, core._SCAN_POINTS + 1):
        open_ = np.flatnonzero(first == 0)
        if not open_.size:
            break
        z[open_, :5] = np.matmul(pg[open_], z[open_][:, :, None])[:, :, 0]
        hit = group.crossed(rows[open_], z[open_, :5])
        first[open_[hit]] = k
    out = np.full(len(rows), np.nan)
    found = np.flatnonzero(first > 0)
    if found.size:
        k = first[found]
        out[found] = _bisect(group, rows[found], (k - 1) * dt[found], k * dt[found])
    return out


def _bisect(group: _Lanes, rows: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """:meth:`_bisect` for each lane's bracket: Illinois on the smallest guard, the estimate
    kept half the tolerance inside the bracket, the same iterations and arithmetic, until
    each bracket is below ``_ROOT_TOL``."""
    lo, hi = lo.copy(), hi.copy()
    z = group.z[rows]
    x_lo = z[:, :5].copy()
    later = np.flatnonzero(lo > 0.0)
    if later.size:
        x_lo[later] = group.propagate(rows[later], lo[later], z[later])
    g_lo = group.guard_floor(rows, x_lo, z)
    g_hi = group.guard_floor(rows, group.propagate(rows, hi, z), z)
    side = np.zeros(len(rows), dtype=int)
    active = np.arange(len(rows))
    margin = 0.5 * core._ROOT_TOL
    for _ in range(core._BISECTIONS):
        width = hi[active] - lo[active]
        keep = ~(width <= core._ROOT_TOL)
        if not keep.all():
            active, width = active[keep], width[keep]
        if not active.size:
            break
        a_lo, a_hi, ga, gb = lo[active], hi[active], g_lo[active], g_hi[active]
        with np.errstate(divide="ignore", invalid="ignore"):
            secant = a_hi - gb * width / (gb - ga)
        c = np.where(gb != ga, secant, a_lo + 0.5 * width)
        c = np.where((a_lo < c) & (c < a_hi), c, a_lo + 0.5 * width)
        low, high = a_lo + margin, a_hi - margin  # the midpoint lies between them
        c = np.where(c < low, low, c)
        c = np.where(c > high, high, c)
        za = z[active]
        x = group.propagate(rows[active], c, za)
        crossed, g = group.guards(rows[active], x, za)
        up, down = active[crossed], active[~crossed]
        hi[up], g_hi[up] = c[crossed], g[crossed]
        g_lo[up[side[up] == -1]] *= 0.5
        side[up] = -1
        lo[down], g_lo[down] = c[~crossed], g[~crossed]
        g_hi[down[side[down] == 1]] *= 0.5
        side[down] = 1
    return hi


def _snap_stopped_joints(group: _Lanes, rows: np.ndarray) -> None:
    """:meth:`_snap_stopped_joints`: a sliding joint that reached or crossed zero stops."""
    z = group.z
    modes = group.modes[rows]
    for j, column in enumerate(_OMEGA):
        stop = (group.frictional[rows, j] & (modes[:, j] != 0.0)
                & (z[rows, column] * modes[:, j] <= 0.0))
        z[rows[stop], column] = 0.0
