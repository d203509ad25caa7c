"""How well the data determine the parameters, from the fit's Jacobian, without simulation.

* :func:`stationary_covariance`: the residuals as stationary noise of each speed with their
  serial correlation (smoothing and count differences correlate neighbouring samples: a
  moving average of N count differences puts -1/2 at lag N), as the sandwich
  ``(J^T J)^-1 J^T S J (J^T J)^-1`` with ``S`` built from the residuals' autocovariances
  (Bartlett taper).  Not a per-sample (heteroscedastic) sandwich: where a handful of
  samples carry a parameter (``C1`` in a single-level test), it reads the variance off those
  few residuals and comes out several times too small.
* :func:`information_share`: the same without the first part of each record, which tells
  whether a parameter rests on the start-up transient.
* :func:`standard_errors`: the same for one record's rows of a joint fit, which tells what
  that record alone determines.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from flexjoint.identification.model import UNKNOWN

__all__ = ["information_share", "standard_errors", "stationary_covariance"]


def stationary_covariance(jac: np.ndarray, residuals: np.ndarray, lags: int,
                          segments: Sequence[int] | None = None) -> np.ndarray:
    """Covariance of the estimates with the residuals as stationary, correlated noise.

    Parameters
    ----------
    jac : ndarray (m, p)
        d residual / d parameter; rows interleave the two speeds (sample k: 2k, 2k + 1).
    residuals : ndarray (m,)
        The residuals at the solution.
    lags : int
        Lags of serial correlation taken in, with Bartlett weights ``1 - lag / (lags + 1)``.
    segments : sequence of int, optional
        Rows per record when the rows stack several records (each an even number); the
        serial correlation is taken within each record only.  Default: one record.

    Returns
    -------
    ndarray (p, p)
    """
    p = jac.shape[1]
    bread = _inverse_information(jac)
    meat = np.zeros((p, p))
    at = 0
    for rows in segments or (len(residuals),):
        for channel in range(2):
            j, r = jac[at:at + rows][channel::2], residuals[at:at + rows][channel::2]
            n = len(r)
            for lag in range(min(lags, n - 1) + 1):
                gamma = (1.0 - lag / (lags + 1.0)) * float(r[lag:] @ r[: n - lag]) / n
                cross = j[lag:].T @ j[: n - lag]
                meat += gamma * (cross if lag == 0 else cross + cross.T)
        at += rows
    return bread @ meat @ bread * len(residuals) / max(1, len(residuals) - p)


def _inverse_information(jac: np.ndarray) -> np.ndarray:
    """``(J^T J)^-1`` with the columns equilibrated first: they span many decades (K against
    f1), and a pseudo-inverse of the raw product silently drops a sloppy direction."""
    norms = np.linalg.norm(jac, axis=0)
    norms[norms == 0] = 1.0
    scaled = jac / norms
    return np.linalg.pinv(scaled.T @ scaled, rcond=1e-14) / np.outer(norms, norms)


def information_share(jac: np.ndarray, residuals: np.ndarray, step: float, early: float,
                      lags: int, segments: Sequence[int] | None = None) -> dict[str, float]:
    """Standard errors the fit would have without the first ``early`` seconds of each record.

    Parameters
    ----------
    jac, residuals : ndarray
        The fit's Jacobian and residuals (two rows per sample, from sample 1).
    step : float
        Sample period, s.
    early : float
        Seconds at the start of each record left out.
    lags : int
        Serial correlation allowed for, as in :func:`stationary_covariance`.
    segments : sequence of int, optional
        Rows per record, as in :func:`stationary_covariance`.

    Returns
    -------
    dict
        Parameter to standard error; far above the fit's own where the starts carry
        most of the information.
    """
    first = 2 * round(early / step)
    keep, kept, at = [], [], 0
    for rows in segments or (len(residuals),):
        if rows > first:
            keep.append(np.arange(at + first, at + rows))
            kept.append(rows - first)
        at += rows
    if not keep or sum(kept) <= 2 * len(UNKNOWN):
        return {name: math.nan for name in UNKNOWN}
    index = np.concatenate(keep)
    cov = stationary_covariance(jac[index], residuals[index], lags, kept)
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    return dict(zip(UNKNOWN, std.tolist(), strict=True))


def standard_errors(jac: np.ndarray, residuals: np.ndarray, lags: int) -> dict[str, float]:
    """The standard errors of :func:`stationary_covariance` for one record's rows.

    Parameters
    ----------
    jac, residuals : ndarray
        One record's rows of the fit's Jacobian and residuals.
    lags : int
        Serial correlation allowed for.

    Returns
    -------
    dict
        Parameter to standard error: what that record alone determines, at the estimates.
    """
    cov = stationary_covariance(jac, residuals, lags)
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    return dict(zip(UNKNOWN, std.tolist(), strict=True))
