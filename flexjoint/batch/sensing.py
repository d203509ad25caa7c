"""The encoder core for many lanes at once: each lane's speed estimates, as numpy arrays.

:class:`EncoderLanes` is :class:`flexjoint.fmu.encoder.core.Encoder` for ``N`` lanes, each
lane with its own ``counts_per_rev``, ``gear_ratio``, ``smoothing`` and ``offset``, all
sampled at the same communication points (the ``EncoderSpeed`` FMU samples its input at
every ``doStep``).  The numbers are the scalar encoder's bit for bit:

* the count is the core's :func:`~flexjoint.fmu.encoder.core.encoder_counts` of the lanes'
  angles, the speed its :func:`~flexjoint.fmu.encoder.core.count_speeds` of the last two
  counts, ``q`` the core's :func:`~flexjoint.fmu.encoder.core.per_count` of each lane;
* the estimate is :meth:`Encoder.next_sample`'s sum: from 0.0, the kept speeds oldest
  first, then the new speed, divided by ``min(kept + 1, smoothing)``.  The lanes keep the
  last ``M - 1`` speeds (``M`` the largest smoothing of the batch) in a ring that starts
  at zeros; each lag from ``M - 1`` down to 1 adds its speed, or 0.0 where the lane keeps no
  speed that old (its smoothing is shorter, or fewer speeds exist yet).  Those lags are the
  oldest, so the sum is still 0.0 when they are added, and adding 0.0 to 0.0 is exact;

a sample the FMU refuses (a count beyond :data:`~flexjoint.fmu.encoder.core.MAX_COUNT`, an
estimate that is not finite) is found with the same comparisons and explained by the scalar
:class:`~flexjoint.fmu.encoder.core.Encoder` itself, given the lane's state: the words the FMU
logs.

Every operation acts on each lane alone (no reduction across lanes), so a lane's estimates
do not depend on the other lanes in the batch.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from flexjoint.fmu.encoder.core import (
    MAX_COUNT,
    Encoder,
    count_speeds,
    encoder_counts,
    per_count,
    validate,
)
from flexjoint.fmu.encoder.variables import DEFAULTS

__all__ = ["PARAMETERS", "SENSED", "EncoderLanes", "encoder_values", "scalar_encoder"]

PARAMETERS = ("counts_per_rev", "gear_ratio", "smoothing", "offset")
"""The encoder's parameters, named as in the FMU."""

SENSED = {"omega1": 0, "omega2": 2}
"""The speeds an encoder can measure in place of the true one, each with the column of the
plant's state it samples: ``omega1`` from ``theta1``, ``omega2`` from ``theta2``."""


def encoder_values(params: Mapping[str, float]) -> dict[str, float]:
    """An encoder's :data:`PARAMETERS` from ``params`` (others ignored), the FMU's defaults
    where missing."""
    return {**DEFAULTS, **{k: float(params[k]) for k in PARAMETERS if k in params}}


def scalar_encoder(params: Mapping[str, float]) -> Encoder:
    """The core's scalar :class:`~flexjoint.fmu.encoder.core.Encoder` of ``params`` (named
    as in the FMU, defaults where missing; :func:`encoder_values`), with no sample taken."""
    values = encoder_values(params)
    return Encoder(*(values[k] for k in PARAMETERS))


class EncoderLanes:
    """``N`` encoders sampled together; see the module docstring.

    Parameters
    ----------
    params : sequence of mappings
        Each lane's encoder parameters (:data:`PARAMETERS`, named as in the FMU; missing
        ones take the FMU's defaults); others are ignored.
    h : float
        The time between two samples (s): the communication step.
    name : str
        What the lanes' refusals name (the encoder's instance).

    Raises
    ------
    ValueError
        A lane's parameters that the FMU refuses (:func:`flexjoint.fmu.encoder.core.validate`).
    """

    def __init__(self, params: Sequence[Mapping[str, float]], h: float, name: str = "encoder"
                 ) -> None:
        values = [encoder_values(p) for p in params]
        for lane, lane_values in enumerate(values):
            problems = validate(lane_values)
            if problems:
                raise ValueError(f"{name}, lane {lane}: impossible parameters: "
                                 + "; ".join(problems))
        self.name = name
        self.h = float(h)
        self.n = n = len(values)
        self.params = values
        self.counts_per_rev = np.array([v["counts_per_rev"] for v in values])
        self.gear_ratio = np.array([v["gear_ratio"] for v in values])
        self.offset = np.array([v["offset"] for v in values])
        self.smoothing = np.array([int(v["smoothing"]) for v in values], dtype=np.int64)
        self.quantum = np.array([per_count(v["counts_per_rev"], v["gear_ratio"])
                                 for v in values])
        longest = int(self.smoothing.max()) if n else 1
        self._ring = np.zeros((longest - 1, n))  # the speeds of lags 1 .. M - 1
        # per lag 1 .. M - 1: the lanes that keep a speed that old (None: every lane)
        self._within = [None if bool(np.all(lag < self.smoothing)) else lag < self.smoothing
                        for lag in range(1, longest)]
        self.reset()

    def reset(self) -> None:
        """Back to the start: no sample taken."""
        self._ring[:] = 0.0
        self._head = 0  # the ring's slot of the next speed
        self._taken = 0  # samples taken
        self._last = np.zeros(self.n)  # each lane's last count
        self.estimate = np.zeros(self.n)

    def sample(self, theta: np.ndarray) -> tuple[np.ndarray, dict[int, str]]:
        """Sample every lane's angle; the new estimates, and the lanes the FMU would refuse.

        Parameters
        ----------
        theta : ndarray (N,)
            The joint angle of each lane now, rad.

        Returns
        -------
        estimate : ndarray (N,)
            Each lane's estimate from the counts up to now, rad/s (0 at the first sample);
            0 for a refused lane.
        refused : dict
            Lane -> why its FMU refuses the sample (:meth:`Encoder.next_sample`'s words);
            such a lane's encoder is no longer meaningful.
        """
        theta = np.asarray(theta, dtype=float)
        with np.errstate(over="ignore", invalid="ignore"):
            count = encoder_counts(theta, self.counts_per_rev, self.gear_ratio, self.offset)
            bad = ~((-MAX_COUNT <= count) & (count <= MAX_COUNT))  # NaN too
            if self._taken == 0:
                estimate = np.zeros(self.n)
                speed = None
            else:
                speed = count_speeds(np.stack([self._last, count]), self.quantum, self.h)[0]
                total = np.zeros(self.n)
                ring, slots = self._ring, len(self._ring)
                for lag in range(slots, 0, -1):  # the oldest kept speed first
                    kept = ring[(self._head - lag) % slots]
                    within = self._within[lag - 1]
                    total += kept if within is None else np.where(within, kept, 0.0)
                total += speed
                divisor = np.minimum(self._taken, self.smoothing).astype(float)
                estimate = total / divisor
                bad |= ~np.isfinite(estimate)
        refused = {}
        if bad.any():
            for lane in np.flatnonzero(bad).tolist():
                refused[lane] = self._refusal(lane, float(theta[lane]))
            estimate = np.where(bad, 0.0, estimate)
        if speed is not None and len(self._ring):
            self._ring[self._head % len(self._ring)] = speed
            self._head += 1
        self._last = count
        self._taken += 1
        self.estimate = estimate
        return estimate, refused

    def _refusal(self, lane: int, theta: float) -> str:
        """Why the FMU of ``lane`` refuses a sample of ``theta``: the scalar encoder's words,
        from the lane's state."""
        encoder = scalar_encoder(self.params[lane])
        if self._taken:
            slots = len(self._ring)
            kept = min(self._taken - 1, int(self.smoothing[lane]) - 1)
            speeds = [float(self._ring[(self._head - lag) % slots, lane])
                      for lag in range(kept, 0, -1)]
            encoder.load_state([1.0, float(self._last[lane]), *speeds])
        reason = encoder.next_sample(theta, self.h)[0]
        return reason or "the sample is refused"
