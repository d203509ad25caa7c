"""The control laws of the controller cores for many lanes at once, as numpy arrays.

:class:`PidLanes` is :class:`flexjoint.fmu.controller.pid.PidLaw` and :class:`FuzzyPidLanes`
is :class:`flexjoint.fmu.controller.fuzzy_pid.FuzzyPidLaw` for ``N`` lanes, each lane with
its own parameters and state: the same operations on the same values in the same order
(elementwise numpy arithmetic is the IEEE arithmetic of Python floats), so a lane's command
equals the scalar law's bit for bit, up to numpy's ``exp`` in the fuzzy sets NB and PB, which
may differ from ``math.exp`` in the last bit.  The rate filter's gain is the core's own
(:func:`~flexjoint.fmu.controller.pid.rate_filter_gain`); the fuzzy engine reads the core's
table of consequents (``fuzzy._CELLS``) and sums Table 1's rules in the core's order.

Every array operation here acts on each lane alone (no reduction across lanes, no BLAS), so
a lane's result does not depend on which other lanes share the batch.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from flexjoint.fmu.controller import fuzzy
from flexjoint.fmu.controller.pid import rate_filter_gain

__all__ = ["FuzzyPidLanes", "PidLanes", "infer_lanes"]

_LIMIT = fuzzy._LIMIT
_GAUSS_K = fuzzy._GAUSS_K

# _CELLS[k + 3][i]: for floor(rate) = k and deviation set i, the dKp centres of the row's
# four rules (in the order of the rate's sets), then the dKi, then the dKd centres.  As an
# array indexed by rate set b, output q and (k + 3) * 7 + i, for np.take on the last axis.
_CONSEQUENTS = np.ascontiguousarray(
    np.array(fuzzy._CELLS, dtype=float).reshape(49, 3, 4).transpose(2, 1, 0))


_END_SHIFTS = np.array([[3.0], [-3.0]])  # the centres of NB and PB, negated
_SET_SHIFTS = np.array([[-9.0], [3.0], [4.0], [9.0]])  # NB (clipped to 0), the triangles, PB (6)


def _columns(params: Sequence[Mapping[str, float]], name: str) -> np.ndarray:
    return np.array([float(p[name]) for p in params])


def infer_lanes(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """:func:`flexjoint.fmu.controller.fuzzy.infer` for every lane.

    Parameters
    ----------
    x, y : ndarray (N,)
        Deviations and rates, clipped to [-3, 3] here; not NaN.

    Returns
    -------
    ndarray (3, N)
        ``y_Kp``, ``y_Ki``, ``y_Kd`` of each lane: the centre averages of eq. (22), summed
        rule by rule in :func:`~flexjoint.fmu.controller.fuzzy.infer`'s order.
    """
    return _infer(np.stack([x, y]))


def _infer(inputs: np.ndarray) -> np.ndarray:
    """:func:`infer_lanes` of ``inputs`` (2, N): the deviations, then the rates.

    The memberships are :func:`fuzzy._memberships`' (NB, the triangles at ``floor(v)`` and
    ``floor(v) + 1``, PB), with the same operations; a triangle that is not there has the
    membership 0.0 and, as its set, the nearest end set (its rules then add exactly nothing,
    as the core's absent set does).  The rules are summed in the core's order: deviation set,
    then rate set.
    """
    n = inputs.shape[1]
    v = np.clip(inputs, -_LIMIT, _LIMIT)
    k = np.floor(v)
    mu = np.empty((2, 4, n))
    ends = mu[:, 0::3]
    np.add(v[:, None, :], _END_SHIFTS, out=ends)  # v + 3 and v - 3 (v + -3, the same bits)
    np.exp((-ends) * ends * _GAUSS_K, out=ends)  # -(v + 3) * (v + 3) * K, as the core
    np.subtract(1.0, v - k, out=mu[:, 1])
    mu[:, 1][np.abs(k) > 2.0] = 0.0  # no triangle centred at k outside -2..2
    np.subtract(1.0, (k + 1.0) - v, out=mu[:, 2])
    mu[:, 2][k > 1.0] = 0.0  # nor at k + 1
    # the consequent table's column of each deviation set: (floor(rate) + 3) * 7 + set, the
    # sets NB, floor(x) + 3 and floor(x) + 4 (each within 0..6), PB (small whole numbers)
    column = np.add(k[0], _SET_SHIFTS)
    np.clip(column, 0.0, 6.0, out=column)
    column += (k[1] + 3.0) * 7.0
    consequents = np.take(_CONSEQUENTS, column.astype(np.intp), axis=-1)  # (b, q, a, N)
    weights = np.minimum(mu[0][:, None, :], mu[1][None, :, :])  # (a, b, N): min(mu_x, mu_y)
    # rule by rule, deviation set then rate set, as the core's running sums: for more than
    # one lane einsum adds the products over (a, b) in that order for each lane and output
    numerators = np.einsum("abn,bqan->qn", weights, consequents)
    total = np.add.reduce(weights.reshape(16, n), axis=0)
    return numerators / total


class PidLanes:
    """:class:`~flexjoint.fmu.controller.pid.PidLaw` for ``N`` lanes.

    Parameters
    ----------
    params : sequence of mappings
        Each lane's parameters, named as in the FMU (``Kp0``, ``Ki0``, ``Kd0``, ``k_sync``,
        ``u_max``, ``tau_de``).
    h : float
        The communication step (s).
    """

    def __init__(self, params: Sequence[Mapping[str, float]], h: float) -> None:
        self.n = len(params)
        self.h = h
        self.gains0 = np.stack([_columns(params, name) for name in ("Kp0", "Ki0", "Kd0")])
        self.k_sync = _columns(params, "k_sync")
        self.u_max = _columns(params, "u_max")
        self.minus_u_max = -self.u_max
        tau = _columns(params, "tau_de")
        self.filtered = tau > 0.0
        self.all_filtered = bool(self.filtered.all())
        self.alpha = np.array([rate_filter_gain(h, t) if t > 0.0 else 1.0 for t in tau])
        self.gains = self.gains0  # (3, N): Kp, Ki, Kd in force over the last step
        self.increments = np.zeros((3, self.n))  # dKp, dKi, dKd of the last step
        self.reset()

    def reset(self) -> None:
        """Back to the state before the first step (``PidState()`` in every lane)."""
        self.integral = np.zeros(self.n)
        self.e_prev = np.zeros(self.n)
        self.de_filt = np.zeros(self.n)
        self.started = False

    def _rate(self, e: np.ndarray) -> np.ndarray:
        """:func:`~flexjoint.fmu.controller.pid.error_rate` in every lane."""
        if not self.started:
            return np.zeros(self.n)
        raw = (e - self.e_prev) / self.h
        filtered = self.de_filt + self.alpha * (raw - self.de_filt)
        return filtered if self.all_filtered else np.where(self.filtered, filtered, raw)

    def _schedule(self, e: np.ndarray, de: np.ndarray) -> np.ndarray:
        """The gains in force this step, (3, N)."""
        return self.gains0

    def step(self, omega_ref: np.ndarray, omega2: np.ndarray, omega1: np.ndarray
             ) -> np.ndarray:
        """One step of every lane: the command (N,) held over the next ``h``.

        ``omega2`` and ``omega1`` are the speeds the controller sees (noise included).  The
        operations are :func:`~flexjoint.fmu.controller.pid.pid_law`'s; its conditional
        expressions are ``minimum`` and ``maximum`` here, which give the same values (a NaN
        included).
        """
        e = omega_ref - omega2
        de = self._rate(e)
        gains = self.gains = self._schedule(e, de)
        rest = gains[0] * e
        rest += gains[2] * de
        rest -= self.k_sync * (omega1 - omega2)
        old = self.integral
        new = gains[1] * e
        new *= self.h
        new += old
        u = rest + new
        if (np.abs(u) > self.u_max).any():  # anti-windup: integrate only up to the limit
            high = (u > self.u_max) & (e > 0.0)
            low = (u < self.minus_u_max) & (e < 0.0)
            cut = np.maximum(np.minimum(self.u_max - rest, new), old)
            new = np.where(high, cut, new)
            cut = np.minimum(np.maximum(self.minus_u_max - rest, new), old)
            new = np.where(low, cut, new)
            u = rest + new
            np.minimum(u, self.u_max, out=u)
            np.maximum(u, self.minus_u_max, out=u)
        self.integral, self.e_prev, self.de_filt, self.started = new, e, de, True
        return u

    def unfinite(self, u: np.ndarray) -> np.ndarray:
        """Lanes whose command or state is not finite after the step: the controller FMUs
        refuse such a step (they add the command, the state and the gains, in that order)."""
        total = u + self.integral
        total += self.e_prev
        total += self.de_filt
        for row in (*self.increments, *self.gains):
            total += row
        return ~np.isfinite(total)


class FuzzyPidLanes(PidLanes):
    """:class:`~flexjoint.fmu.controller.fuzzy_pid.FuzzyPidLaw` for ``N`` lanes: Table 1's
    schedule of the gains, then the PID of :class:`PidLanes`.

    Parameters
    ----------
    params : sequence of mappings
        Each lane's parameters, named as in the FMU (those of :class:`PidLanes` and ``q_e``,
        ``q_de``, ``s_Kp``, ``s_Ki``, ``s_Kd``).
    h : float
        The communication step (s).
    """

    def __init__(self, params: Sequence[Mapping[str, float]], h: float) -> None:
        super().__init__(params, h)
        self.q_e = _columns(params, "q_e")
        self.q_de = _columns(params, "q_de")
        self.minus_q_e, self.minus_q_de = -self.q_e, -self.q_de
        self.scales = np.stack([_columns(params, name) for name in ("s_Kp", "s_Ki", "s_Kd")])

    def _schedule(self, e: np.ndarray, de: np.ndarray) -> np.ndarray:
        """:meth:`FuzzyPidLaw.gains` on ``(-e, -de)``: ``K = max(0, K0 + s_K * y_K)``."""
        inputs = np.empty((2, self.n))
        np.multiply(self.minus_q_e, e, out=inputs[0])  # q_e * d with d = -e: the same bits
        np.multiply(self.minus_q_de, de, out=inputs[1])  # as -(q_e * e) and (-q_e) * e
        self.increments = self.scales * _infer(inputs)
        gains = self.gains0 + self.increments
        return np.where(gains > 0.0, gains, 0.0)
