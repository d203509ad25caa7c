"""Recursive least squares on a regression form of the model: the paper's eqs. (13)-(14).

Eq. (13) writes the output as ``z(k) = h(k)^T kappa + Phi(k)``, linear in the unknowns
``kappa = [K, C1, C2, f1, f2]``; eq. (14) is the sum of squared errors that RLS minimises.
The regression form comes from the model's structure, not from a copy of its equations:
``build_model`` gives ``dx/dt = A x + B u`` whose matrix ``A`` is affine in ``K``, ``C1``,
``C2`` and whose friction inputs are ``F1 = -f1 sign(omega1)``, ``F2 = -f2 sign(omega2)``.
So, for the rows of ``omega1`` (eq. 8) and ``omega2`` (eq. 9),

    domega/dt - A0 x - B_e e_a = sum_p kappa_p (A_p x) - f1 sign(omega1) B_F1 - f2 ... ,

where ``A0`` is ``A`` with the unknowns at zero and ``A_p = A(kappa_p = 1) - A0``, both
taken from ``build_model``.  The measured speeds are smoothed averages, so every term is
taken through the same measurement (mean over a sample period or the value at the sample
instant, as the record's speeds are, then the moving average): the angles are the running
sums of the speeds (less half a sample of speed for instantaneous speeds, the trapezoidal
rule), the current follows from the electrical
row (eq. 4) at quasi-steady state (its pole, ``-R/L``, is far faster than a sample), and
the acceleration is the central difference of the speeds.  The form is exact up to terms of
order ``(omega_n h)**2`` (a few 1e-4 here); the output-error fit removes that bias.
Samples near a stop of either joint (where stiction holds) or near a voltage step (where
the current is not quasi-static) are left out.  Several records stack their equations.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from flexjoint.fmu.encoder.core import moving_mean
from flexjoint.fmu.plant.core import build_model
from flexjoint.identification.model import PRIORS, UNKNOWN
from flexjoint.identification.records import Record

__all__ = ["Regression", "RlsResult", "recursive_least_squares", "regression_form", "rls_estimate"]

_ROWS = (1, 3)  # the omega1 and omega2 rows of x
_SLIDING = 0.05
"""A joint counts as sliding where |speed| exceeds this share of its largest |speed|."""


@dataclass(frozen=True)
class Regression:
    """Eq. (13) stacked: ``z[k, r] = H[k, r] @ kappa + error``, r = joint I, joint II.

    Attributes
    ----------
    z : ndarray (m, 2)
        Left-hand sides of the samples used.
    h : ndarray (m, 2, 5)
        Regressors, columns in the order of ``UNKNOWN``.
    index : ndarray (m,)
        Record rows of the samples used.
    """

    z: np.ndarray
    h: np.ndarray
    index: np.ndarray


@dataclass(frozen=True)
class RlsResult:
    """What RLS found.

    Attributes
    ----------
    estimates : dict
        Parameter name to estimate (SI).
    std_errors : dict
        Standard errors from the final ``P`` and the residual variance.
    samples : int
        Samples (rows of the record) used.
    residual_rms : tuple of float
        RMS equation error of each joint's row, in its units (rad/s2).
    """

    estimates: dict[str, float]
    std_errors: dict[str, float]
    samples: int
    residual_rms: tuple[float, float]


def _structure(known: Mapping[str, float]) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    """``A0``, the ``A_p`` of K, C1, C2, and ``B``, all from ``build_model``."""
    zero = {**known, **{name: 0.0 for name in UNKNOWN}}
    base = build_model(zero)
    slopes = [build_model({**zero, name: 1.0}).a - base.a for name in ("K", "C1", "C2")]
    return base.a, slopes, base.b


def regression_form(record: Record, known: Mapping[str, float], smooth: int,
                    speeds: str = "difference") -> Regression:
    """Build ``z`` and ``h`` of eq. (13) for the samples where the form holds.

    Parameters
    ----------
    record : Record
        The measured speeds and voltage.
    known : mapping
        The known parameters.
    smooth : int
        The moving average order the record's speeds went through.
    speeds : str
        What the speeds are (:data:`flexjoint.identification.model.SPEEDS`).

    Returns
    -------
    Regression
    """
    a0, slopes, b = _structure(known)
    step, measured = record.step, record.speeds
    angles_smoothed = step * np.cumsum(_zero_history(measured, smooth, speeds), axis=0)
    if speeds == "instantaneous":  # trapezoidal rule: the angle at the sample instant
        angles = angles_smoothed - 0.5 * step * measured
    else:  # the mean angle over the sample period, which the mean speed belongs to
        angles = 0.5 * (angles_smoothed + np.vstack([np.zeros((1, 2)), angles_smoothed[:-1]]))
    voltage = moving_mean(record.e_a, smooth)
    current = -(a0[4, 1] * measured[:, 0] + b[4, 0] * voltage) / a0[4, 4]  # eq. (4), di/dt = 0
    x = np.column_stack([angles[:, 0], measured[:, 0], angles[:, 1], measured[:, 1], current])
    rate = np.zeros_like(measured)
    rate[1:-1] = (measured[2:] - measured[:-2]) / (2.0 * step)
    index = _usable_rows(record, smooth)
    x, rate, voltage, sign = x[index], rate[index], voltage[index], np.sign(measured[index])
    z = np.empty((len(index), 2))
    h = np.empty((len(index), 2, len(UNKNOWN)))
    for r, row in enumerate(_ROWS):
        z[:, r] = rate[:, r] - x @ a0[row] - b[row, 0] * voltage
        h[:, r, :3] = np.column_stack([x @ slope[row] for slope in slopes])
        h[:, r, 3] = -sign[:, 0] * b[row, 2]
        h[:, r, 4] = -sign[:, 1] * b[row, 3]
    return Regression(z, h, index)


def _zero_history(measured: np.ndarray, smooth: int, speeds: str) -> np.ndarray:
    """The smoothed speeds as sums over ``smooth`` samples with zeros before the record.

    The moving mean divides the first rows by the samples they have (a difference speed
    exists from row 1, an instantaneous one from row 0); over zeros before the start
    instead, the running sum of the smoothed speeds times the step is the moving average of
    the angles from rest, which the regression needs.  From row ``smooth`` on the two agree.
    """
    have = np.arange(len(measured)) + (1 if speeds == "instantaneous" else 0)
    share = np.minimum(have, smooth) / smooth
    return measured * share[:, None]


def _usable_rows(record: Record, smooth: int) -> np.ndarray:
    """Rows whose window (the smoothing and the central difference) sees both joints
    sliding one way and no voltage step."""
    speeds = record.speeds
    sliding = np.all(np.abs(speeds) > _SLIDING * np.max(np.abs(speeds), axis=0), axis=1)
    steady = np.concatenate([[False], record.e_a[1:] == record.e_a[:-1]])
    good = (sliding & steady).astype(float)
    width = smooth + 3  # rows k - smooth - 1 .. k + 1
    window = np.convolve(good, np.ones(width), mode="full")[1: 1 + len(good)]
    usable = np.flatnonzero(window > width - 0.5)
    return usable[(usable >= width) & (usable < len(good) - 1)]


def recursive_least_squares(z: np.ndarray, h: np.ndarray, start: np.ndarray,
                            p0: np.ndarray, forgetting: float = 1.0
                            ) -> tuple[np.ndarray, np.ndarray]:
    """Minimise eq. (14) recursively, one scalar equation at a time.

    Parameters
    ----------
    z : ndarray (m,)
        Outputs ``z(k)``.
    h : ndarray (m, p)
        Regressors ``h(k)``.
    start : ndarray (p,)
        The estimate before the first sample (the prior).
    p0 : ndarray (p, p)
        Its covariance (large: a weak prior).
    forgetting : float
        Forgetting factor (1: all samples count alike, the parameters are constant).

    Returns
    -------
    (ndarray, ndarray)
        The final estimate and ``P``.
    """
    kappa, p = np.array(start, dtype=float), np.array(p0, dtype=float)
    for zk, hk in zip(z, h, strict=True):
        ph = p @ hk
        gain = ph / (forgetting + hk @ ph)
        kappa += gain * (zk - hk @ kappa)
        p = (p - np.outer(gain, ph)) / forgetting
        p = 0.5 * (p + p.T)
    return kappa, p


def rls_estimate(records: Record | Sequence[Record], known: Mapping[str, float], smooth: int,
                 speeds: str = "difference") -> RlsResult:
    """Estimate the unknowns by RLS from the paper's priors.

    Each joint's equations are weighted by the inverse of their error level (from a first
    pass), and the unknowns are scaled so that their regressors have unit RMS.

    Parameters
    ----------
    records : Record or sequence of Record
        The measurements; several records stack their equations.
    known : mapping
        The known parameters.
    smooth : int
        The moving average order of the records.
    speeds : str
        What the speeds are (:data:`flexjoint.identification.model.SPEEDS`).

    Returns
    -------
    RlsResult
    """
    records = (records,) if isinstance(records, Record) else tuple(records)
    forms = [regression_form(record, known, smooth, speeds) for record in records]
    reg = Regression(np.concatenate([f.z for f in forms]), np.concatenate([f.h for f in forms]),
                     np.concatenate([f.index for f in forms]))
    if len(reg.index) < len(UNKNOWN) * 4:
        nan = {name: float("nan") for name in UNKNOWN}
        return RlsResult(nan, dict(nan), len(reg.index), (float("nan"),) * 2)
    prior = np.array([PRIORS[name] for name in UNKNOWN])
    weights = np.ones(2)
    for _ in range(2):  # pass 1 finds each joint's error level, pass 2 weights by it
        z = (reg.z * weights).reshape(-1)
        h = (reg.h * weights[None, :, None]).reshape(-1, len(UNKNOWN))
        scale = np.sqrt(np.mean(h**2, axis=0))
        scale[scale == 0] = 1.0
        kappa_s, p = recursive_least_squares(z, h / scale, prior * scale,
                                             1e8 * np.eye(len(UNKNOWN)))
        kappa = kappa_s / scale
        errors = reg.z - np.einsum("kri,i->kr", reg.h, kappa)
        rms = np.sqrt(np.mean(errors**2, axis=0))
        weights = 1.0 / np.where(rms > 0, rms, 1.0)
    dof = max(1, z.size - len(UNKNOWN))
    variance = np.sum((z - (h / scale) @ kappa_s) ** 2) / dof
    std = np.sqrt(np.clip(np.diag(p), 0, None) * variance) / scale
    return RlsResult(dict(zip(UNKNOWN, kappa.tolist(), strict=True)),
                     dict(zip(UNKNOWN, std.tolist(), strict=True)), len(reg.index),
                     (float(rms[0]), float(rms[1])))
