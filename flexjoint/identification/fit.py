"""Identification of K, C1, C2, f1, f2 from voltage tests (section 3 of the paper).

Two methods, both reported: the recursive least squares of eqs. (13)-(14) on a regression
form of the model (:mod:`flexjoint.identification.rls`), starting from the paper's priors;
then the output-error fit (:mod:`flexjoint.identification.output_error`) that simulates the
plant core and minimises the tracking errors of both speeds, starting from the RLS
estimates.  One record or several (each from rest, one sample period) give one parameter
set.  The fit's Jacobian gives the standard errors and the correlations (with the residuals
as stationary noise with their serial correlation; :mod:`flexjoint.identification.uncertainty`).
More figures say what the estimates rest on: the standard errors without the first
:data:`EARLY` seconds of each record (a single constant-voltage test pins ``C1`` only through
the first instants of the start), those each record alone would give, and the change of each
estimate when a known parameter is off by :data:`KNOWN_ERROR` (``C1`` is 0.1 % of joint I's
damping by the motor's back-EMF, so it moves by hundreds of percent per percent of ``Ke``).
Last, the verdict (:mod:`flexjoint.identification.verdict`): whether the fitted model
reproduces the data within their noise, without which the estimates mean nothing.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from flexjoint.errors import UserError
from flexjoint.identification.model import (
    PRIORS,
    UNKNOWN,
    check_speeds,
    known_parameters,
    simulate_speeds,
)
from flexjoint.identification.output_error import (
    FitResult,
    correlation_lags,
    fit_output_error,
    mean_speed,
    stacked_residuals,
)
from flexjoint.identification.records import SAME_PERIOD, Record
from flexjoint.identification.rls import RlsResult, rls_estimate
from flexjoint.identification.uncertainty import information_share, standard_errors
from flexjoint.identification.verdict import EARLY, Verdict, judge

__all__ = ["EARLY", "KNOWN_ERROR", "Identification", "check_records", "identify",
           "known_sensitivity", "starting_point"]

KNOWN_ERROR = 0.01
"""Relative error of a known parameter whose effect on the estimates is reported."""


@dataclass(frozen=True)
class Identification:
    """Everything the identification found, for the report, the plots and the TOML file.

    Attributes
    ----------
    records : tuple of Record
        The data (one record or several fitted together).
    known : dict
        The known parameters used.
    smooth : int
        The smoothing order applied to the model as to the data.
    speeds : str
        What the speeds are (:data:`flexjoint.identification.model.SPEEDS`); the model's
        are measured the same way.
    rls : RlsResult
        Eqs. (13)-(14).
    start : dict
        The output-error fit's starting point.
    fit : FitResult
        The output-error fit, with the standard errors and correlations.
    late_std_errors : dict
        Standard errors (as noise) from the samples after the first :data:`EARLY` s of each
        record only.
    sensitivity : dict
        Known parameter -> unknown -> relative change of the estimate when the known value
        is :data:`KNOWN_ERROR` too high.
    verdict : Verdict
        Whether the model reproduces the data, record by record and speed by speed.
    alone_std_errors : tuple of dict
        Per record, the standard errors that record alone would give at the estimates (with
        several records: what the combination adds); empty for one record.
    """

    records: tuple[Record, ...]
    known: dict[str, float]
    smooth: int
    speeds: str
    rls: RlsResult
    start: dict[str, float]
    fit: FitResult
    late_std_errors: dict[str, float]
    sensitivity: dict[str, dict[str, float]]
    verdict: Verdict
    alone_std_errors: tuple[dict[str, float], ...] = ()

    @property
    def simulations(self) -> int:
        """Model simulations run in all: the fit's, then one per known parameter and record."""
        return self.fit.simulations + len(self.sensitivity) * len(self.records)


def identify(record: Record | Sequence[Record], known: Mapping[str, float] | None = None,
             smooth: int = 4, max_nfev: int = 40,
             on_simulation: Callable[[], None] | None = None,
             speeds: str = "difference") -> Identification:
    """Estimate the unknowns from one record or several by RLS, then by the output-error fit.

    Parameters
    ----------
    record : Record or sequence of Record
        The checked measurements; several records (each from rest, one sample period) are
        fitted with one parameter set.
    known : mapping, optional
        Known parameters (defaults for the missing ones; values of unknowns are ignored).
    smooth : int
        The moving average order the data went through (1: none).
    max_nfev : int
        Evaluations allowed per stage of the fit; a fit that needs more is not converged.
    on_simulation : callable, optional
        Called after each model simulation (a progress display).
    speeds : str
        What the speed columns are, before the smoothing: ``"difference"`` (the angle change
        over the sample period, as an encoder rig reports) or ``"instantaneous"`` (a
        tachometer, a simulator's output).  The model's speeds are measured the same way.

    Returns
    -------
    Identification
        The estimates and their figures; ``verdict`` says whether the model reproduces the
        data (do not use the estimates when it does not).

    Raises
    ------
    UserError
        An unknown speed convention, a smoothing order below 1, no record, or records with
        different sample periods.
    """
    records = check_records(record)
    check_speeds(speeds)
    if smooth < 1:
        raise UserError(f"smooth: {smooth} must be >= 1 (1: no smoothing)")
    known = known_parameters(known)
    rls = rls_estimate(records, known, smooth, speeds)
    start, floor = starting_point(rls.estimates, records, known)
    fit = fit_output_error(records, known, start, floor, smooth, max_nfev, on_simulation,
                           speeds)
    lags = correlation_lags(smooth)
    late = information_share(fit.jacobian, fit.residuals, records[0].step, EARLY, lags,
                             fit.segments)
    sensitivity = known_sensitivity(fit, records, known, smooth, on_simulation, speeds)
    verdict = judge(records, fit.model_speeds, smooth, speeds)
    alone: tuple[dict[str, float], ...] = ()
    if len(records) > 1:
        bounds = np.cumsum((0, *fit.segments))
        alone = tuple(standard_errors(fit.jacobian[a:b], fit.residuals[a:b], lags)
                      for a, b in itertools.pairwise(bounds))
    return Identification(records, known, smooth, speeds, rls, start, fit, late, sensitivity,
                          verdict, alone)


def check_records(record: Record | Sequence[Record]) -> tuple[Record, ...]:
    """The records of a joint fit, checked to share one sample period.

    Parameters
    ----------
    record : Record or sequence of Record
        One record or several.

    Returns
    -------
    tuple of Record

    Raises
    ------
    UserError
        No record, or records whose sample periods differ (by more than the 1e-3 that one
        record's own periods may differ).
    """
    records = (record,) if isinstance(record, Record) else tuple(record)
    if not records:
        raise UserError("records: give at least one record")
    first = records[0]
    for other in records[1:]:
        if abs(other.step - first.step) > SAME_PERIOD * first.step:
            raise UserError(f"{other.source}: sample period {other.step:.6g} s, but "
                            f"{first.source} has {first.step:.6g} s: records fitted together "
                            "must share one sample period")
    return records


def starting_point(estimates: Mapping[str, float], records: Record | Sequence[Record],
                   known: Mapping[str, float]) -> tuple[dict[str, float], dict[str, float]]:
    """The fit's start (the RLS estimates where they are physical, else the priors) and the
    smallest scale of each unknown.

    Where RLS loses ``C1`` (a single level: its regressor hardly differs from ``f1``'s), it
    still fixes the steady load ``f1 + C1 w``; ``f1`` starts from that load less the start
    of ``C1``.

    Parameters
    ----------
    estimates : mapping
        RLS estimates (may be NaN or negative when the data do not determine them).
    records : Record or sequence of Record
        The data, for the scales: 1e-6 of the stall torque at the largest voltage.
    known : mapping
        The known parameters.

    Returns
    -------
    (dict, dict)
        Start values and scale floors, by unknown.
    """
    records = (records,) if isinstance(records, Record) else tuple(records)
    top_voltage = max(float(np.max(np.abs(r.e_a))) for r in records)
    stall = known["Km"] * known["i_m"] * top_voltage / known["R"]
    torque = 1e-6 * stall
    top_speed = max(float(np.max(np.abs(r.speeds))) for r in records)
    floor = {"K": torque, "C1": torque / top_speed, "C2": torque / top_speed, "f1": torque,
             "f2": torque}
    start = {}
    for name in UNKNOWN:
        value = estimates.get(name, math.nan)
        start[name] = value if math.isfinite(value) and value > 0 else PRIORS[name]
    speed = mean_speed(records)
    load = estimates.get("f1", math.nan) + estimates.get("C1", math.nan) * speed
    if math.isfinite(load) and load > 0:  # RLS fixes f1 + C1 w even where C1 is lost
        start["f1"] = max(load - start["C1"] * speed, 0.0)
    return start, floor


def known_sensitivity(fit: FitResult, records: Record | Sequence[Record],
                      known: Mapping[str, float], smooth: int,
                      on_simulation: Callable[[], None] | None = None,
                      speeds: str = "difference") -> dict[str, dict[str, float]]:
    """How much each estimate moves when a known parameter is off by :data:`KNOWN_ERROR`.

    The linearised refit ``-(J^T J)^-1 J^T dr``, with ``dr`` the change of the fit's
    residuals when one known value is raised (one simulation per record each).

    Parameters
    ----------
    fit : FitResult
        The fit (estimates, Jacobian, weights).
    records : Record or sequence of Record
        The data.
    known : mapping
        The known parameters.
    smooth : int
        The moving average order.
    on_simulation : callable, optional
        Called after each simulation.
    speeds : str
        The speed convention.

    Returns
    -------
    dict
        Known parameter -> unknown -> relative change of its estimate (NaN for an estimate
        at 0).
    """
    records = (records,) if isinstance(records, Record) else tuple(records)
    params = {**known, **fit.estimates}
    norms = np.linalg.norm(fit.jacobian, axis=0)
    norms[norms == 0] = 1.0
    scaled = fit.jacobian / norms
    solve = (np.linalg.pinv(scaled.T @ scaled, rcond=1e-14) @ scaled.T) / norms[:, None]
    result = {}
    for name in known:
        moved = {**params, name: params[name] * (1.0 + KNOWN_ERROR)}
        models = []
        for record in records:
            models.append(simulate_speeds(moved, record.e_a, record.step, smooth, speeds))
            if on_simulation is not None:
                on_simulation()
        change = -solve @ (stacked_residuals(models, records, fit.weights, smooth, speeds)
                           - fit.residuals)
        result[name] = {u: float(change[j] / fit.estimates[u]) if fit.estimates[u] else math.nan
                        for j, u in enumerate(UNKNOWN)}
    return result
