"""Output-error fit: simulate the plant core, minimise the tracking error of both speeds.

The model's speeds (``id_model.simulate_speeds``: the plant core, then the same measurement
and smoothing as the data) are compared with the measured ones, and scipy's
``least_squares`` (trust region reflective) adjusts the unknowns.  ``K`` is fitted as a
logarithm; ``C1``, ``C2``, ``f2`` in scaled units with a bound at 0 (a logarithm would let a
poorly determined friction drift towards 0 for ever, where its Jacobian vanishes), and ``f1``
as ``f1 + C1 w`` with ``w`` the mean speed of joint I: the steady torque balance fixes that
sum far better than either part, and fitting ``f1`` itself left a narrow valley along which
the fit crept for hundreds of simulations on exact data.

One nuisance per encoder is taken out: an encoder's reading at rest lies anywhere within
its count, so every later angle shares that offset, and the first count difference (the
first ``smooth`` samples of the smoothed speed) carries an unknown error common to them.
Its least-squares value is removed from the residuals (variable projection: the mean error
over those samples).  Without it, that one rounding error, shared by the few samples of the
start-up where a single-level test holds its information on ``C1``, biased ``C1`` by about
two of its standard errors in tests over many plants; with it, the standard errors cover.

The fit weights each speed by the inverse of its RMS error (at the start first, where the
errors are the model's, so both speeds count alike), and fits again with the weights of
its own residuals until they settle: the finely resolved joint I then counts as much as its
resolution deserves.  The Jacobian is taken by forward differences with steps sized to each
unknown's plausible magnitude (scipy's relative steps fell below roundoff for an unknown
near 0 and slowed the fit five-fold).  The standard errors come from the Jacobian of the
weighted fit, with the serial correlation that smoothing and encoder rounding put into the
errors (:func:`flexjoint.identification.uncertainty.stationary_covariance`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from flexjoint.identification.model import UNKNOWN, simulate_speeds
from flexjoint.identification.records import Record
from flexjoint.identification.uncertainty import stationary_covariance

__all__ = ["FitResult", "correlation_lags", "electrical_damping", "fit_output_error",
           "weighted_residuals"]

_LOG = ("K",)
_C1, _F1 = UNKNOWN.index("C1"), UNKNOWN.index("f1")
_TOL = 1e-10
_DIFF_STEP = 1e-5
_STAGES = 3
_SETTLED = 0.1
"""Weights whose ratio changes by less than this share between stages are final."""
_C1_SCAN = (1e-4, 3e-4, 1e-3, 3e-3, 1e-2)


@dataclass(frozen=True)
class FitResult:
    """The result of the output-error fit.

    Attributes
    ----------
    estimates, std_errors : dict
        Parameter name to estimate and to its standard error (SI).
    correlation : ndarray (5, 5)
        Correlation matrix of the estimates, in the order of ``UNKNOWN``.
    rms : tuple of float
        RMS tracking error of omega1 and omega2, rad/s.
    model_speeds : ndarray (n, 2)
        The fitted model's measured speeds.
    converged : bool
        Whether ``least_squares`` met a tolerance (False: it ran out of evaluations).
    message : str
        ``least_squares``' own account of how it stopped.
    simulations : int
        Model simulations run, the Jacobians' included.
    jacobian : ndarray (m, 5)
        d weighted residual / d parameter (SI) at the solution; rows interleave the speeds.
    residuals : ndarray (m,)
        The weighted residuals at the solution.
    weights : ndarray (2,)
        The weight of each speed in the final stage (1 / its RMS error).
    """

    estimates: dict[str, float]
    std_errors: dict[str, float]
    correlation: np.ndarray
    rms: tuple[float, float]
    model_speeds: np.ndarray
    converged: bool
    message: str
    simulations: int
    jacobian: np.ndarray
    residuals: np.ndarray
    weights: np.ndarray


@dataclass
class _Problem:
    """The fit's parametrisation and residuals, counting simulations."""

    record: Record
    known: Mapping[str, float]
    smooth: int
    scale: np.ndarray
    speed_ref: float
    weights: np.ndarray
    typical: np.ndarray
    on_simulation: Callable[[], None] | None = None
    simulations: int = 0
    _last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def params(self, u: np.ndarray) -> dict[str, float]:
        """Unknowns from fit coordinates (the fourth is ``f1 + C1 speed_ref``)."""
        values = {name: float(self.scale[j] * (np.exp(u[j]) if name in _LOG else u[j]))
                  for j, name in enumerate(UNKNOWN)}
        values["f1"] -= values["C1"] * self.speed_ref
        return values

    def derivative(self, u: np.ndarray) -> np.ndarray:
        """``d params / d u`` (rows: parameters, columns: coordinates)."""
        p = self.params(u)
        d = np.diag([p[n] if n in _LOG else self.scale[j] for j, n in enumerate(UNKNOWN)])
        d[_F1, _C1] = -self.scale[_C1] * self.speed_ref
        return d

    def speeds(self, u: np.ndarray) -> np.ndarray:
        """The model's measured speeds at ``u``."""
        self.simulations += 1
        if self.on_simulation is not None:
            self.on_simulation()
        r = self.record
        return simulate_speeds({**self.known, **self.params(u)}, r.e_a, r.step, self.smooth)

    def residuals(self, u: np.ndarray) -> np.ndarray:
        """Weighted tracking errors of both speeds, rows 1.. (row 0 is rest in both), with
        the unknown rest reading of each encoder taken out (see the module's docstring)."""
        last = self._last
        if last is not None and np.array_equal(last[0], u) and np.array_equal(last[2],
                                                                             self.weights):
            return last[1].copy()
        r = weighted_residuals(self.speeds(u), self.record, self.weights, self.smooth)
        self._last = (u.copy(), r, self.weights.copy())
        return r.copy()

    def jacobian(self, u: np.ndarray) -> np.ndarray:
        """Forward differences, each step a fixed share of the coordinate or of its typical
        size, whichever is larger (a coordinate near 0 still gets a step above roundoff)."""
        r0 = self.residuals(u)
        jac = np.empty((len(r0), len(u)))
        for j in range(len(u)):
            step = _DIFF_STEP * max(abs(u[j]), self.typical[j])
            moved = u.copy()
            moved[j] += step
            jac[:, j] = (self.residuals(moved) - r0) / step
        return jac


def weighted_residuals(model_speeds: np.ndarray, record: Record, weights: np.ndarray,
                       smooth: int) -> np.ndarray:
    """The fit's residual vector for model speeds: weighted errors, rest reading taken out.

    Parameters
    ----------
    model_speeds : ndarray (n, 2)
        The model's measured speeds.
    record : Record
        The data.
    weights : ndarray (2,)
        Weight of each speed.
    smooth : int
        The moving average order: the first ``smooth`` errors of each speed lose their mean.

    Returns
    -------
    ndarray (2 (n - 1),)
        Rows 1.. of both speeds, interleaved (sample k: 2k, 2k + 1).
    """
    error = model_speeds[1:] - record.speeds[1:]
    error[:smooth] -= error[:smooth].mean(axis=0)
    return (error * weights).reshape(-1)


def _coordinates(start: Mapping[str, float], scale_floor: Mapping[str, float],
                 speed_ref: float) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """Scales, start point and bounds of the fit coordinates.

    A logarithmic unknown is scaled by its start (coordinate 0 there); a linear one by its
    start or its floor, whichever is larger (a start at 0 still needs a unit).  ``f1`` is
    fitted as ``f1 + C1 speed_ref``, the load torque at a typical speed of joint I.
    """
    values = {name: max(start[name], 0.0) for name in UNKNOWN}
    values["f1"] += values["C1"] * speed_ref
    scale, u0 = np.empty(len(UNKNOWN)), np.empty(len(UNKNOWN))
    for j, name in enumerate(UNKNOWN):
        if name in _LOG:
            scale[j], u0[j] = (values[name] if values[name] > 0 else scale_floor[name]), 0.0
        else:
            scale[j] = max(values[name], scale_floor[name])
            u0[j] = values[name] / scale[j]
    lower = np.array([-np.inf if n in _LOG else 0.0 for n in UNKNOWN])
    return scale, u0, (lower, np.full(len(UNKNOWN), np.inf))


def fit_output_error(record: Record, known: Mapping[str, float], start: Mapping[str, float],
                     scale_floor: Mapping[str, float], smooth: int, max_nfev: int = 40,
                     on_simulation: Callable[[], None] | None = None) -> FitResult:
    """Fit the five unknowns to the record by simulating the plant core.

    Parameters
    ----------
    record : Record
        The measured speeds and voltage.
    known : mapping
        The known parameters.
    start : mapping
        Starting values of the unknowns (from RLS or the priors).
    scale_floor : mapping
        Smallest scale of each unknown (a start at 0 still needs a unit).
    smooth : int
        The moving average order the data went through; the model gets the same.
    max_nfev : int
        Evaluations allowed per stage (the Jacobians' not counted).
    on_simulation : callable, optional
        Called after each simulation (a progress display).

    Returns
    -------
    FitResult
    """
    speed_ref = record.mean_speed1
    scale, u, bounds = _coordinates(start, scale_floor, speed_ref)
    typical = _typical(known, start, record) / scale
    problem = _Problem(record, known, smooth, scale, speed_ref, np.ones(2), typical,
                       on_simulation)
    problem.weights = _weights(problem.residuals(u).reshape(-1, 2), record)
    u = _scan_c1(problem, u)
    converged = True
    for stage in range(_STAGES):
        result = least_squares(problem.residuals, u, bounds=bounds, method="trf",
                               x_scale="jac", ftol=_TOL, xtol=_TOL, gtol=_TOL,
                               jac=problem.jacobian, max_nfev=max_nfev)
        u, converged = result.x, converged and result.status > 0
        weights = _weights(result.fun.reshape(-1, 2) / problem.weights, record)
        ratio = (weights[0] / weights[1]) / (problem.weights[0] / problem.weights[1])
        if abs(ratio - 1.0) < _SETTLED or not converged or stage == _STAGES - 1:
            break
        problem.weights = weights
    jac = result.jac @ np.linalg.inv(problem.derivative(u))  # d residual / d parameter
    cov = stationary_covariance(jac, result.fun, lags=correlation_lags(smooth))
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std, std)
    model = simulate_speeds({**known, **problem.params(u)}, record.e_a, record.step, smooth)
    error = model - record.speeds
    return FitResult(problem.params(u), dict(zip(UNKNOWN, std.tolist(), strict=True)), corr,
                     tuple(np.sqrt(np.mean(error[1:] ** 2, axis=0)).tolist()), model,
                     converged, result.message, problem.simulations, jac, result.fun,
                     problem.weights)


def _typical(known: Mapping[str, float], start: Mapping[str, float], record: Record
             ) -> np.ndarray:
    """A plausible size of each coordinate, SI (K: 1, as a logarithm): 1e-3 of the motor's
    electrical damping for C1, a 1 % damping ratio for C2, 1e-3 of the stall torque for the
    friction torques."""
    damping = electrical_damping(known)
    stall = known["Km"] * known["i_m"] * float(np.max(np.abs(record.e_a))) / known["R"]
    stiffness = start["K"] if start["K"] > 0 else 1.0
    sizes = {"K": 1.0, "C1": 1e-3 * damping, "C2": 0.02 * np.sqrt(stiffness * known["J2"]),
             "f1": 1e-3 * stall, "f2": 1e-3 * stall}
    return np.array([sizes[name] for name in UNKNOWN])


def _scan_c1(problem: _Problem, u: np.ndarray) -> np.ndarray:
    """The start with the best ``C1`` of a coarse scan, the steady load ``f1 + C1 w`` held.

    ``C1`` is the sloppy direction of a single-level test and RLS often misses it by a factor
    of ten or more, far outside the region where the fit's linearisation holds.  The scan
    spans 1e-4 to 1e-2 of the motor's electrical damping (one simulation each).
    """
    damping = electrical_damping(problem.known)
    best, best_cost = u, float(np.sum(problem.residuals(u) ** 2))
    for share in _C1_SCAN:
        trial = u.copy()
        trial[_C1] = share * damping / problem.scale[_C1]
        cost = float(np.sum(problem.residuals(trial) ** 2))
        if cost < best_cost:
            best, best_cost = trial, cost
    return best


def electrical_damping(known: Mapping[str, float]) -> float:
    """The damping of joint I by the motor's back-EMF, ``Km Ke i_m**2 / R`` (N.m.s/rad).

    Parameters
    ----------
    known : mapping
        The known parameters.

    Returns
    -------
    float
    """
    return known["Km"] * known["Ke"] * known["i_m"] ** 2 / known["R"]


def correlation_lags(smooth: int) -> int:
    """Lags of serial correlation the standard errors take in.

    Parameters
    ----------
    smooth : int
        The moving average order (a moving average of count differences correlates samples
        ``smooth`` apart).

    Returns
    -------
    int
        Twice the window, plus 2.
    """
    return 2 * smooth + 2


def _weights(error: np.ndarray, record: Record) -> np.ndarray:
    """Inverse RMS error of each speed (floored far below the signal, for exact data)."""
    rms = np.sqrt(np.mean(error**2, axis=0))
    floor = 1e-9 * np.sqrt(np.mean(record.speeds**2, axis=0))
    return 1.0 / np.maximum(rms, floor)
