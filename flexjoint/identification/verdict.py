"""Whether the fitted model reproduces the data: the RMS tracking error against the noise.

A model that describes the record leaves residuals that are the record's own noise: encoder
rounding after differencing and smoothing, or whatever noise the sensor adds.  That noise
level is read off the residuals themselves, model-free in the sense that a slow, systematic
error hardly shows in it: the differences of the residuals ``smooth + 1`` to ``smooth + 4``
samples apart, beyond the reach of the moving average (whose window correlates the noise of
neighbouring samples), with a robust scale (the median absolute difference, so that the few
samples of a start-up the model misses do not count as noise), the largest of the four lags
(encoder rounding at a nearly constant speed repeats itself, and one lag may miss it).  For
white noise or encoder rounding, the RMS error of a correct model is that level (within a
few percent over a 10 s record); a model that misses the data leaves an RMS error many times
above it (tens to thousands for a wrong speed convention or smoothing order, about three
for a motor constant 2 % off).

The verdict is "reproduces" when every speed of every record has an RMS error of at most
:data:`LIMIT` times that level (or of the numerical floor, :data:`FLOOR` of the speed's
range, for noise-free data).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from flexjoint.identification.records import Record

__all__ = ["EARLY", "FLOOR", "LIMIT", "SpeedVerdict", "Verdict", "judge", "noise_level"]

LIMIT = 2.0
"""The largest RMS error, as a multiple of the noise level, of a model that reproduces data."""
FLOOR = 1e-6
"""The smallest noise level, as a share of the speed's largest magnitude (noise-free data)."""
EARLY = 0.1
"""The start-up part of a record (s): an error concentrated there points at the measurement
(speed convention, smoothing, start at rest) rather than at the plant's parameters."""
_CONCENTRATED = 0.5
"""Share of the squared error in the start-up above which the error counts as concentrated."""
_LAGS = 4
_MAD_TO_STD = 1.4826


@dataclass(frozen=True)
class SpeedVerdict:
    """One speed of one record: its RMS error against what its noise explains.

    Attributes
    ----------
    source : str
        The record (a file name).
    speed : str
        ``"omega1"`` or ``"omega2"``.
    rms : float
        RMS tracking error, rad/s (the rows after the first, which is rest in both).
    noise : float
        Noise level the residuals show, rad/s (see the module's docstring).
    floor : float
        Numerical floor of the noise level, rad/s.
    start_share : float
        Share of the squared error in the first :data:`EARLY` s.
    """

    source: str
    speed: str
    rms: float
    noise: float
    floor: float
    start_share: float

    @property
    def limit(self) -> float:
        """The largest RMS error the noise explains, rad/s."""
        return LIMIT * max(self.noise, self.floor)

    @property
    def ratio(self) -> float:
        """The RMS error as a multiple of the noise level (or of the floor)."""
        return self.rms / max(self.noise, self.floor)

    @property
    def reproduced(self) -> bool:
        """Whether the RMS error is within :attr:`limit`."""
        return self.rms <= self.limit


@dataclass(frozen=True)
class Verdict:
    """Whether the model reproduces the data, and if not, the likely causes.

    Attributes
    ----------
    speeds : tuple of SpeedVerdict
        Each speed of each record, in the order of the records.
    causes : tuple of str
        When a speed is not reproduced: the likely causes, the likeliest first (from where
        the error sits); empty otherwise.
    """

    speeds: tuple[SpeedVerdict, ...]
    causes: tuple[str, ...]

    @property
    def reproduces(self) -> bool:
        """True when every speed of every record is reproduced within its noise."""
        return all(s.reproduced for s in self.speeds)


def noise_level(residual: np.ndarray, smooth: int) -> float:
    """The noise level a residual shows, robust to a slow systematic error and to outliers.

    Parameters
    ----------
    residual : ndarray (n,)
        One speed's tracking error, rad/s.
    smooth : int
        The moving average order of the data.

    Returns
    -------
    float
        The largest, over the lags ``smooth + 1 .. smooth + 4``, of ``1.4826 median|r[k] -
        r[k - lag]| / sqrt(2)`` (the standard deviation, for Gaussian noise); NaN for fewer
        samples than lags.
    """
    levels = []
    for lag in range(smooth + 1, smooth + 1 + _LAGS):
        if len(residual) <= lag:
            return math.nan
        diff = residual[lag:] - residual[:-lag]
        levels.append(_MAD_TO_STD * float(np.median(np.abs(diff))) / math.sqrt(2.0))
    return max(levels)


def judge(records: Sequence[Record], model_speeds: Sequence[np.ndarray], smooth: int,
          speeds: str = "difference") -> Verdict:
    """Compare each speed's RMS error with the noise its residual shows.

    Parameters
    ----------
    records : sequence of Record
        The data.
    model_speeds : sequence of ndarray (n, 2)
        The fitted model's measured speeds, per record.
    smooth : int
        The moving average order.
    speeds : str
        The speed convention the fit assumed (for the causes' wording).

    Returns
    -------
    Verdict
    """
    found = []
    for record, model in zip(records, model_speeds, strict=True):
        error = (model - record.speeds)[1:]
        early = max(1, round(EARLY / record.step))
        for j, name in enumerate(("omega1", "omega2")):
            r = error[:, j]
            total = float(r @ r)
            share = float(r[:early] @ r[:early]) / total if total > 0 else 0.0
            floor = FLOOR * float(np.max(np.abs(record.speeds[:, j])))
            found.append(SpeedVerdict(record.source, name, float(np.sqrt(np.mean(r**2))),
                                      noise_level(r, smooth), floor, share))
    return Verdict(tuple(found), _causes(found, smooth, speeds))


def _causes(found: list[SpeedVerdict], smooth: int, speeds: str) -> tuple[str, ...]:
    """The likely causes of a poor fit, the likeliest first."""
    poor = [s for s in found if not s.reproduced]
    if not poor:
        return ()
    other = "instantaneous" if speeds == "difference" else "difference"
    meaning = {"difference": "angle changes over the sample period (an encoder rig)",
               "instantaneous": "speeds at the sample instants (a tachometer, a simulator)"}
    at_start = [
        (f"the speed convention: the speeds were read as {speeds}, {meaning[speeds]}; "
         f"if they are {other}, {meaning[other]}, the first samples of a step differ by "
         "about a factor of two"),
        (f"the smoothing order: the model's speeds went through a moving average of order "
         f"{smooth}, as the data's are assumed to have"),
        ("a record not starting at rest: the model starts from rest at the first row, with "
         "the voltage of the second row applied from there"),
    ]
    throughout = [
        ("wrong known parameters (motor constants, resistance, inertias): the unknowns "
         "absorb their error until they cannot"),
    ]
    concentrated = max(poor, key=lambda s: s.ratio).start_share > _CONCENTRATED
    return tuple(at_start + throughout if concentrated else throughout + at_start)
