"""Identification of K, C1, C2, f1, f2 from a voltage test (section 3 of the paper).

Two methods, both reported: the recursive least squares of eqs. (13)-(14) on a regression
form of the model (:mod:`flexjoint.identification.rls`), starting from the paper's priors; then the
output-error fit (:mod:`flexjoint.identification.output_error`) that simulates the plant core and
minimises the tracking errors of both speeds, starting from the RLS estimates.  The fit's
Jacobian gives the standard errors and the correlations (with the residuals as stationary
noise with their serial correlation; :mod:`flexjoint.identification.uncertainty`).  Two
more figures say what the estimates rest on: the standard errors without the first
:data:`EARLY` seconds (a single constant-voltage test pins ``C1`` only through the first
instants of the start)
and the change of each estimate when a known parameter is off by :data:`KNOWN_ERROR`
(``C1`` is 0.1 % of joint I's damping by the motor's back-EMF, so it moves by hundreds of
percent per percent of ``Ke``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from flexjoint.identification.model import PRIORS, UNKNOWN, known_parameters, simulate_speeds
from flexjoint.identification.output_error import (
    FitResult,
    correlation_lags,
    fit_output_error,
    weighted_residuals,
)
from flexjoint.identification.records import Record
from flexjoint.identification.rls import RlsResult, rls_estimate
from flexjoint.identification.uncertainty import information_share

__all__ = ["EARLY", "KNOWN_ERROR", "Identification", "identify", "known_sensitivity",
           "starting_point"]

EARLY = 0.1
"""The start-up part of a record (s) whose share of the information is reported."""
KNOWN_ERROR = 0.01
"""Relative error of a known parameter whose effect on the estimates is reported."""


@dataclass(frozen=True)
class Identification:
    """Everything the identification found, for the report, the plots and the TOML file.

    Attributes
    ----------
    record : Record
        The data.
    known : dict
        The known parameters used.
    smooth : int
        The smoothing order applied to the model as to the data.
    rls : RlsResult
        Eqs. (13)-(14).
    start : dict
        The output-error fit's starting point.
    fit : FitResult
        The output-error fit, with the standard errors and correlations.
    late_std_errors : dict
        Standard errors (as noise) from the samples after the first :data:`EARLY` s only.
    sensitivity : dict
        Known parameter -> unknown -> relative change of the estimate when the known value
        is :data:`KNOWN_ERROR` too high.
    """

    record: Record
    known: dict[str, float]
    smooth: int
    rls: RlsResult
    start: dict[str, float]
    fit: FitResult
    late_std_errors: dict[str, float]
    sensitivity: dict[str, dict[str, float]]

    @property
    def simulations(self) -> int:
        """Model simulations run in all: the fit's, then one per known parameter."""
        return self.fit.simulations + len(self.sensitivity)


def identify(record: Record, known: Mapping[str, float] | None = None, smooth: int = 4,
             max_nfev: int = 40, on_simulation: Callable[[], None] | None = None
             ) -> Identification:
    """Estimate the unknowns from a record by RLS, then by the output-error fit.

    Parameters
    ----------
    record : Record
        The checked measurements.
    known : mapping, optional
        Known parameters (defaults for the missing ones; values of unknowns are ignored).
    smooth : int
        The moving average order the data went through (1: none).
    max_nfev : int
        Evaluations allowed per stage of the fit; a fit that needs more is not converged.
    on_simulation : callable, optional
        Called after each model simulation (a progress display).

    Returns
    -------
    Identification
    """
    known = known_parameters(known)
    rls = rls_estimate(record, known, smooth)
    start, floor = starting_point(rls.estimates, record, known)
    fit = fit_output_error(record, known, start, floor, smooth, max_nfev, on_simulation)
    late = information_share(fit.jacobian, fit.residuals, record.step, EARLY,
                             correlation_lags(smooth))
    sensitivity = known_sensitivity(fit, record, known, smooth, on_simulation)
    return Identification(record, known, smooth, rls, start, fit, late, sensitivity)


def starting_point(estimates: Mapping[str, float], record: Record, known: Mapping[str, float]
                   ) -> tuple[dict[str, float], dict[str, float]]:
    """The fit's start (the RLS estimates where they are physical, else the priors) and the
    smallest scale of each unknown.

    Where RLS loses ``C1`` (a single level: its regressor hardly differs from ``f1``'s), it
    still fixes the steady load ``f1 + C1 w``; ``f1`` starts from that load less the start
    of ``C1``.

    Parameters
    ----------
    estimates : mapping
        RLS estimates (may be NaN or negative when the data do not determine them).
    record : Record
        The data, for the scales: 1e-6 of the stall torque at the largest voltage.
    known : mapping
        The known parameters.

    Returns
    -------
    (dict, dict)
        Start values and scale floors, by unknown.
    """
    stall = known["Km"] * known["i_m"] * float(np.max(np.abs(record.e_a))) / known["R"]
    torque = 1e-6 * stall
    top_speed = float(np.max(np.abs(record.speeds)))
    floor = {"K": torque, "C1": torque / top_speed, "C2": torque / top_speed, "f1": torque,
             "f2": torque}
    start = {}
    for name in UNKNOWN:
        value = estimates.get(name, math.nan)
        start[name] = value if math.isfinite(value) and value > 0 else PRIORS[name]
    speed = record.mean_speed1
    load = estimates.get("f1", math.nan) + estimates.get("C1", math.nan) * speed
    if math.isfinite(load) and load > 0:  # RLS fixes f1 + C1 w even where C1 is lost
        start["f1"] = max(load - start["C1"] * speed, 0.0)
    return start, floor


def known_sensitivity(fit: FitResult, record: Record, known: Mapping[str, float], smooth: int,
                      on_simulation: Callable[[], None] | None = None
                      ) -> dict[str, dict[str, float]]:
    """How much each estimate moves when a known parameter is off by :data:`KNOWN_ERROR`.

    The linearised refit ``-(J^T J)^-1 J^T dr``, with ``dr`` the change of the fit's
    residuals when one known value is raised (one simulation each).

    Parameters
    ----------
    fit : FitResult
        The fit (estimates, Jacobian, weights).
    record : Record
        The data.
    known : mapping
        The known parameters.
    smooth : int
        The moving average order.
    on_simulation : callable, optional
        Called after each simulation.

    Returns
    -------
    dict
        Known parameter -> unknown -> relative change of its estimate.
    """
    params = {**known, **fit.estimates}
    norms = np.linalg.norm(fit.jacobian, axis=0)
    scaled = fit.jacobian / norms
    solve = (np.linalg.pinv(scaled.T @ scaled, rcond=1e-14) @ scaled.T) / norms[:, None]
    result = {}
    for name in known:
        moved = {**params, name: params[name] * (1.0 + KNOWN_ERROR)}
        speeds = simulate_speeds(moved, record.e_a, record.step, smooth)
        if on_simulation is not None:
            on_simulation()
        change = -solve @ (weighted_residuals(speeds, record, fit.weights, smooth)
                           - fit.residuals)
        result[name] = {u: float(change[j] / fit.estimates[u]) if fit.estimates[u] else math.nan
                        for j, u in enumerate(UNKNOWN)}
    return result
