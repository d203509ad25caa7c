"""Output-error fit: simulate the plant core, minimise the tracking error of both speeds.

The model's speeds (:func:`flexjoint.identification.model.simulate_speeds`: the plant core,
then the same measurement and smoothing as the data) are compared with the measured ones, and
scipy's ``least_squares`` (trust region reflective) adjusts the unknowns.  Several records
(different voltages, another day) are fitted together: each is simulated from its own start
at rest, and their residuals are stacked.

The fit is bounded to what ``flexjoint build`` accepts (``K > 0``, the rest ``>= 0``).
``K`` is fitted as a logarithm; ``C2``, ``f2`` in scaled units with a bound at 0 (a
logarithm would let a poorly determined friction drift towards 0 for ever, where its
Jacobian vanishes).  Joint I's friction is fitted as the steady load ``L = f1 + C1 w``
(``w`` the mean speed of joint I), which the steady torque balance fixes far better than
either part, and the share ``s = C1 w / L`` of it that is viscous, in ``[0, 1]``:
``C1 = s L / w``, ``f1 = (1 - s) L``.  The share is the sloppy direction of a single-level
test; fitting ``f1`` itself left a narrow valley along which the fit crept for hundreds of
simulations on exact data, and an unbounded ``f1`` goes negative on data the model cannot
explain.  An estimate on its bound is set exactly onto it and reported as such.

For encoder data (speeds as angle differences) one nuisance per encoder and record is taken
out: an encoder's reading at rest lies anywhere within its count, so every later angle shares
that offset, and the first count difference (the first ``smooth`` samples of the smoothed
speed) carries an unknown error common to them.  Its least-squares value is removed from the
residuals (variable projection: the mean error over those samples).  Without it, that one
rounding error, shared by the few samples of the start-up where a single-level test holds its
information on ``C1``, biased ``C1`` by about two of its standard errors in tests over many
plants; with it, the standard errors cover.  Instantaneous speeds have no such offset.

The fit weights each speed of each record by the inverse of its RMS error (at the start
first, where the errors are the model's, so both speeds count alike), and fits again with the
weights of its own residuals until they settle: the finely resolved joint I then counts as
much as its resolution deserves.  The Jacobian is taken by forward differences (backward at
an upper bound) with steps sized to each unknown's plausible magnitude (scipy's relative
steps fell below roundoff for an unknown near 0 and slowed the fit five-fold).  The standard
errors come from the Jacobian of the weighted fit, with the serial correlation that smoothing
and encoder rounding put into the errors
(:func:`flexjoint.identification.uncertainty.stationary_covariance`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from flexjoint.identification.model import UNKNOWN, simulate_speeds
from flexjoint.identification.records import Record
from flexjoint.identification.uncertainty import stationary_covariance

__all__ = ["FitResult", "correlation_lags", "electrical_damping", "fit_output_error",
           "mean_speed", "stacked_residuals", "weighted_residuals"]

_K, _SHARE, _LOAD = UNKNOWN.index("K"), UNKNOWN.index("C1"), UNKNOWN.index("f1")
"""Coordinates: log K, the viscous share s (in C1's place), the load L (in f1's place)."""
_TOL = 1e-10
_DIFF_STEP = 1e-5
_STAGES = 3
_SETTLED = 0.1
"""Weights whose ratio changes by less than this share between stages are final."""
_C1_SCAN = (1e-4, 3e-4, 1e-3, 3e-3, 1e-2)
_MIN_SHARE_SCALE = 1e-3


@dataclass(frozen=True)
class FitResult:
    """The result of the output-error fit.

    Attributes
    ----------
    estimates, std_errors : dict
        Parameter name to estimate and to its standard error (SI).
    correlation : ndarray (5, 5)
        Correlation matrix of the estimates, in the order of ``UNKNOWN``.
    rms : tuple of (float, float)
        Per record, the RMS tracking error of omega1 and omega2, rad/s.
    model_speeds : tuple of ndarray (n, 2)
        Per record, the fitted model's measured speeds.
    converged : bool
        Whether ``least_squares`` met a tolerance (False: it ran out of evaluations).
    message : str
        ``least_squares``' own account of how it stopped.
    simulations : int
        Model simulations run, the Jacobians' included (one per record each).
    jacobian : ndarray (m, 5)
        d weighted residual / d parameter (SI) at the solution; the records' rows one after
        the other, each record's rows interleaving the speeds.
    residuals : ndarray (m,)
        The weighted residuals at the solution.
    weights : ndarray (records, 2)
        The weight of each speed of each record in the final stage (1 / its RMS error).
    segments : tuple of int
        Rows of ``jacobian`` and ``residuals`` per record.
    at_bound : tuple of str
        The unknowns whose estimate sits on its bound (0), in the order of ``UNKNOWN``.
    """

    estimates: dict[str, float]
    std_errors: dict[str, float]
    correlation: np.ndarray
    rms: tuple[tuple[float, float], ...]
    model_speeds: tuple[np.ndarray, ...]
    converged: bool
    message: str
    simulations: int
    jacobian: np.ndarray
    residuals: np.ndarray
    weights: np.ndarray
    segments: tuple[int, ...]
    at_bound: tuple[str, ...] = ()


@dataclass
class _Problem:
    """The fit's parametrisation and residuals, counting simulations."""

    records: tuple[Record, ...]
    known: Mapping[str, float]
    smooth: int
    speeds_kind: str
    scale: np.ndarray
    speed_ref: float
    weights: np.ndarray
    typical: np.ndarray
    upper: np.ndarray
    on_simulation: Callable[[], None] | None = None
    simulations: int = 0
    _last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = field(default=None, repr=False)

    def params(self, u: np.ndarray) -> dict[str, float]:
        """Unknowns from fit coordinates (see the module's docstring)."""
        values = {name: float(self.scale[j] * u[j]) for j, name in enumerate(UNKNOWN)}
        values["K"] = float(self.scale[_K] * np.exp(u[_K]))
        share, load = values.pop("C1"), values.pop("f1")
        values["C1"] = share * load / self.speed_ref
        values["f1"] = (1.0 - share) * load
        return {name: values[name] for name in UNKNOWN}

    def derivative(self, u: np.ndarray) -> np.ndarray:
        """``d params / d u`` (rows: parameters, columns: coordinates)."""
        p = self.params(u)
        d = np.diag(self.scale.copy())
        d[_K, _K] = p["K"]
        share, load = self.scale[_SHARE] * u[_SHARE], self.scale[_LOAD] * u[_LOAD]
        c1, f1 = UNKNOWN.index("C1"), UNKNOWN.index("f1")
        d[c1, _SHARE] = self.scale[_SHARE] * load / self.speed_ref
        d[c1, _LOAD] = share * self.scale[_LOAD] / self.speed_ref
        d[f1, _SHARE] = -self.scale[_SHARE] * load
        d[f1, _LOAD] = (1.0 - share) * self.scale[_LOAD]
        return d

    def speeds(self, u: np.ndarray) -> list[np.ndarray]:
        """The model's measured speeds at ``u``, per record."""
        params = {**self.known, **self.params(u)}
        result = []
        for record in self.records:
            self.simulations += 1
            result.append(simulate_speeds(params, record.e_a, record.step, self.smooth,
                                          self.speeds_kind))
            if self.on_simulation is not None:
                self.on_simulation()
        return result

    def residuals(self, u: np.ndarray) -> np.ndarray:
        """Weighted tracking errors of both speeds of every record (see
        :func:`stacked_residuals`)."""
        last = self._last
        if last is not None and np.array_equal(last[0], u) and np.array_equal(last[2],
                                                                             self.weights):
            return last[1].copy()
        r = stacked_residuals(self.speeds(u), self.records, self.weights, self.smooth,
                              self.speeds_kind)
        self._last = (u.copy(), r, self.weights.copy())
        return r.copy()

    def jacobian(self, u: np.ndarray) -> np.ndarray:
        """Forward differences (backward where the step would cross an upper bound), each
        step a fixed share of the coordinate or of its typical size, whichever is larger (a
        coordinate near 0 still gets a step above roundoff)."""
        r0 = self.residuals(u)
        jac = np.empty((len(r0), len(u)))
        for j in range(len(u)):
            step = _DIFF_STEP * max(abs(u[j]), self.typical[j])
            if u[j] + step > self.upper[j]:
                step = -step
            moved = u.copy()
            moved[j] += step
            jac[:, j] = (self.residuals(moved) - r0) / step
        return jac


def weighted_residuals(model_speeds: np.ndarray, record: Record, weights: np.ndarray,
                       smooth: int, speeds: str = "difference") -> np.ndarray:
    """The fit's residual vector of one record: weighted errors, rest reading taken out.

    Parameters
    ----------
    model_speeds : ndarray (n, 2)
        The model's measured speeds.
    record : Record
        The data.
    weights : ndarray (2,)
        Weight of each speed.
    smooth : int
        The moving mean's order.  The first rows average fewer speeds (``m`` of them); their
        errors are scaled by ``m / smooth``, to sums over ``smooth`` samples with zeros before
        the start: for count differences that gives them the noise of the other rows (the
        mean of ``m`` differences errs by ``1/m`` of a count), and the first difference an
        equal share of each.  For encoder data (``speeds="difference"``) the first ``smooth``
        errors of each speed then lose their mean.
    speeds : str
        The speed convention (:data:`flexjoint.identification.model.SPEEDS`).

    Returns
    -------
    ndarray (2 (n - 1),)
        Rows 1.. of both speeds, interleaved (sample k: 2k, 2k + 1).
    """
    error = model_speeds[1:] - record.speeds[1:]
    averaged = np.arange(1, len(error) + 1) + (1 if speeds == "instantaneous" else 0)
    error *= (np.minimum(averaged, smooth) / smooth)[:, None]
    if speeds == "difference":
        error[:smooth] -= error[:smooth].mean(axis=0)
    return (error * weights).reshape(-1)


def stacked_residuals(model_speeds: Sequence[np.ndarray], records: Sequence[Record],
                      weights: np.ndarray, smooth: int, speeds: str = "difference"
                      ) -> np.ndarray:
    """The residual vectors of several records (:func:`weighted_residuals`), one after another.

    Parameters
    ----------
    model_speeds : sequence of ndarray (n, 2)
        The model's measured speeds, per record.
    records : sequence of Record
        The data.
    weights : ndarray (records, 2)
        Weight of each speed of each record.
    smooth : int
        The moving average order.
    speeds : str
        The speed convention.

    Returns
    -------
    ndarray
    """
    return np.concatenate([weighted_residuals(model, record, w, smooth, speeds)
                           for model, record, w in zip(model_speeds, records, weights,
                                                       strict=True)])


def mean_speed(records: Sequence[Record]) -> float:
    """The mean of ``|omega1|`` over every sample of the records, rad/s.

    Parameters
    ----------
    records : sequence of Record
        The data.

    Returns
    -------
    float
        Where the steady load ``f1 + C1 w`` of joint I is taken.
    """
    return float(np.mean(np.concatenate([np.abs(r.omega1) for r in records])))


def _coordinates(start: Mapping[str, float], scale_floor: Mapping[str, float],
                 speed_ref: float) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """Scales, start point and bounds of the fit coordinates.

    ``K`` is scaled by its start (coordinate 0 there); ``C2``, ``f2`` and the load by their
    start or their floor, whichever is larger (a start at 0 still needs a unit); the share by
    its start, at least 1e-3.
    """
    values = {name: max(start[name], 0.0) for name in UNKNOWN}
    load = values["f1"] + values["C1"] * speed_ref
    if load <= 0.0:
        load = scale_floor["f1"]
    share = min(values["C1"] * speed_ref / load, 1.0)
    linear = {"C2": values["C2"], "f2": values["f2"], "C1": share, "f1": load}
    floors = {"C2": scale_floor["C2"], "f2": scale_floor["f2"], "C1": _MIN_SHARE_SCALE,
              "f1": scale_floor["f1"]}
    scale, u0 = np.empty(len(UNKNOWN)), np.empty(len(UNKNOWN))
    for j, name in enumerate(UNKNOWN):
        if j == _K:
            scale[j], u0[j] = (values["K"] if values["K"] > 0 else scale_floor["K"]), 0.0
        else:
            scale[j] = max(linear[name], floors[name])
            u0[j] = linear[name] / scale[j]
    lower = np.zeros(len(UNKNOWN))
    lower[_K] = -np.inf
    upper = np.full(len(UNKNOWN), np.inf)
    upper[_SHARE] = 1.0 / scale[_SHARE]
    return scale, u0, (lower, upper)


def fit_output_error(records: Record | Sequence[Record], known: Mapping[str, float],
                     start: Mapping[str, float], scale_floor: Mapping[str, float], smooth: int,
                     max_nfev: int = 40, on_simulation: Callable[[], None] | None = None,
                     speeds: str = "difference") -> FitResult:
    """Fit the five unknowns to one record or several by simulating the plant core.

    Parameters
    ----------
    records : Record or sequence of Record
        The measured speeds and voltages; every record starts at rest.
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
    speeds : str
        What the records' speeds are (:data:`flexjoint.identification.model.SPEEDS`); the
        model's are measured the same way.

    Returns
    -------
    FitResult
    """
    records = (records,) if isinstance(records, Record) else tuple(records)
    speed_ref = mean_speed(records)
    scale, u, bounds = _coordinates(start, scale_floor, speed_ref)
    typical = _typical(known, start, records, speed_ref, scale)
    problem = _Problem(records, known, smooth, speeds, scale, speed_ref,
                       np.ones((len(records), 2)), typical, bounds[1], on_simulation)
    problem.weights = _weights(problem.residuals(u), records)
    u = _scan_c1(problem, u, bounds)
    converged = True
    for stage in range(_STAGES):
        result = least_squares(problem.residuals, u, bounds=bounds, method="trf",
                               x_scale="jac", ftol=_TOL, xtol=_TOL, gtol=_TOL,
                               jac=problem.jacobian, max_nfev=max_nfev)
        u, converged = result.x, converged and result.status > 0
        weights = _weights(_unweighted(result.fun, records, problem.weights), records)
        ratio = (weights[:, 0] / weights[:, 1]) / (problem.weights[:, 0]
                                                   / problem.weights[:, 1])
        if np.all(np.abs(ratio - 1.0) < _SETTLED) or not converged or stage == _STAGES - 1:
            break
        problem.weights = weights
    snapped, at_bound = _onto_bounds(u, result.active_mask, bounds)
    if np.array_equal(snapped, u):
        residuals, jac_u = result.fun, result.jac
    else:  # moved onto a bound: the residuals and Jacobian there
        u = snapped
        residuals, jac_u = problem.residuals(u), problem.jacobian(u)
    jac = jac_u @ np.linalg.pinv(problem.derivative(u))  # d residual / d parameter
    segments = tuple(2 * (len(r.time) - 1) for r in records)
    cov = stationary_covariance(jac, residuals, lags=correlation_lags(smooth),
                                segments=segments)
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std, std)
    estimates = problem.params(u)
    models = tuple(simulate_speeds({**known, **estimates}, r.e_a, r.step, smooth, speeds)
                   for r in records)
    rms = tuple(tuple(np.sqrt(np.mean((m - r.speeds)[1:] ** 2, axis=0)).tolist())
                for m, r in zip(models, records, strict=True))
    return FitResult(estimates, dict(zip(UNKNOWN, std.tolist(), strict=True)), corr, rms,
                     models, converged, result.message, problem.simulations, jac, residuals,
                     problem.weights, segments, at_bound)


def _onto_bounds(u: np.ndarray, active: np.ndarray, bounds: tuple[np.ndarray, np.ndarray]
                 ) -> tuple[np.ndarray, tuple[str, ...]]:
    """Coordinates on an active bound set exactly onto it; the unknowns that are then 0.

    The share at 0 is ``C1 = 0``, at 1 ``f1 = 0``; the load at 0 is both.
    """
    u = u.copy()
    lower, upper = bounds
    for j in np.flatnonzero(active):
        u[j] = lower[j] if active[j] < 0 else upper[j]
    zero = set()
    for j, name in enumerate(UNKNOWN):
        if j in (_K, _SHARE, _LOAD):
            continue
        if u[j] <= lower[j]:
            zero.add(name)
    if u[_LOAD] <= 0.0:
        zero |= {"C1", "f1"}
    elif u[_SHARE] <= 0.0:
        zero.add("C1")
    elif u[_SHARE] >= upper[_SHARE]:
        zero.add("f1")
    return u, tuple(name for name in UNKNOWN if name in zero)


def _unweighted(fun: np.ndarray, records: Sequence[Record], weights: np.ndarray
                ) -> np.ndarray:
    """The stacked residuals without their weights, as one (samples, 2) block per record."""
    blocks, at = [], 0
    for record, w in zip(records, weights, strict=True):
        rows = 2 * (len(record.time) - 1)
        blocks.append(fun[at:at + rows].reshape(-1, 2) / w)
        at += rows
    return blocks


def _typical(known: Mapping[str, float], start: Mapping[str, float],
             records: Sequence[Record], speed_ref: float, scale: np.ndarray) -> np.ndarray:
    """A plausible size of each coordinate (K: 1, as a logarithm): 1e-3 of the motor's
    electrical damping for C1 (as its share of the load), a 1 % damping ratio for C2, 1e-3
    of the stall torque for the friction torques (the load among them)."""
    damping = electrical_damping(known)
    top = max(float(np.max(np.abs(r.e_a))) for r in records)
    stall = known["Km"] * known["i_m"] * top / known["R"]
    stiffness = start["K"] if start["K"] > 0 else 1.0
    load = scale[_LOAD]
    sizes = {"K": 1.0, "C1": min(1.0, 1e-3 * damping * speed_ref / load),
             "C2": 0.02 * np.sqrt(stiffness * known["J2"]), "f1": 1e-3 * stall,
             "f2": 1e-3 * stall}
    typical = np.array([sizes[name] for name in UNKNOWN])
    typical[1:] /= scale[1:]
    return typical


def _scan_c1(problem: _Problem, u: np.ndarray, bounds: tuple[np.ndarray, np.ndarray]
             ) -> np.ndarray:
    """The start with the best ``C1`` of a coarse scan, the steady load ``f1 + C1 w`` held.

    ``C1`` is the sloppy direction of a single-level test and RLS often misses it by a factor
    of ten or more, far outside the region where the fit's linearisation holds.  The scan
    spans 1e-4 to 1e-2 of the motor's electrical damping (one simulation per record each),
    as far as the load allows (``f1 >= 0``).
    """
    damping = electrical_damping(problem.known)
    load = problem.scale[_LOAD] * u[_LOAD]
    best, best_cost = u, float(np.sum(problem.residuals(u) ** 2))
    for share in _C1_SCAN:
        trial = u.copy()
        trial[_SHARE] = share * damping * problem.speed_ref / load / problem.scale[_SHARE]
        if trial[_SHARE] >= bounds[1][_SHARE]:
            continue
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


def _weights(error: np.ndarray | list[np.ndarray], records: Sequence[Record]) -> np.ndarray:
    """Inverse RMS error of each speed of each record (floored far below the signal, for exact
    data); ``error`` is the stacked residual vector or one (samples, 2) block per record."""
    if isinstance(error, np.ndarray):
        error = _unweighted(error, records, np.ones((len(records), 2)))
    result = np.empty((len(records), 2))
    for i, (block, record) in enumerate(zip(error, records, strict=True)):
        rms = np.sqrt(np.mean(block**2, axis=0))
        floor = 1e-9 * np.sqrt(np.mean(record.speeds**2, axis=0))
        result[i] = 1.0 / np.maximum(rms, floor)
    return result
