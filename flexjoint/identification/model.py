"""The model side of the identification: which parameters are unknown, and the model's output.

The unknowns are the paper's five (section 3): the stiffness ``K`` of the torsion spring,
the viscous friction ``C1`` (joint I, shaft) and ``C2`` (joint II), and the Coulomb friction
torques ``f1``, ``f2``.  The others are known (the paper: inertias from CAD, motor constants
from the datasheet); they come from ``flexjoint.fmu.plant.parameters.DEFAULTS`` or a parameter file.

The model output is computed by the plant core itself (``flexjoint.fmu.plant.core``: eqs. 1-10 with
stick-slip friction, exact zero-order hold), never by a copy of its equations, and then
measured as the record's speeds were (:data:`SPEEDS`): ``"difference"``, as the rig measures,
the angle difference over each sample period; ``"instantaneous"``, as a tachometer or a
simulator reports, the speed at the sample instant.  Either then goes through the causal
moving mean of the ``EncoderSpeed`` FMU's model (:mod:`flexjoint.fmu.encoder.core`): the mean
of the last ``smooth`` speeds, of fewer while fewer exist; a difference speed exists from the
second sample on (the first row is 0), an instantaneous one from the first.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from flexjoint.errors import UserError
from flexjoint.fmu.encoder.core import difference_speeds, estimates, moving_mean
from flexjoint.fmu.plant.core import PlantIntegrator, build_model
from flexjoint.fmu.plant.parameters import DEFAULTS, range_problems
from flexjoint.fmu.plant.variables import MODEL_NAME

__all__ = ["PRIORS", "SPEEDS", "UNKNOWN", "UNKNOWN_UNITS", "check_speeds", "known_parameters",
           "load_known_parameters", "simulate_angles", "simulate_speeds", "simulate_states"]

UNKNOWN = ("K", "C1", "C2", "f1", "f2")
"""The parameters the identification estimates, in this order everywhere."""

PRIORS: dict[str, float] = {"K": 0.002285, "C1": 4.2e-6, "C2": 4.2e-6, "f1": 0.0, "f2": 0.0}
"""The paper's estimates before the identification: K from eq. (12); C1, C2 the air's
viscous friction; f1, f2 taken as 0 (section 3)."""

UNKNOWN_UNITS = {name: DEFAULTS[name].unit for name in UNKNOWN}

SPEEDS = {
    "difference": "the angle change over the sample period that ends at the row (an encoder "
                  "rig: count differences)",
    "instantaneous": "the speed at the sample instant (a tachometer, a simulator's output)",
}
"""What a record's speed columns mean, before the moving average: convention -> meaning."""


def check_speeds(speeds: str) -> str:
    """The speed convention, checked.

    Parameters
    ----------
    speeds : str
        A key of :data:`SPEEDS`.

    Returns
    -------
    str
        ``speeds``.

    Raises
    ------
    UserError
        When it is not one of :data:`SPEEDS`.
    """
    if speeds not in SPEEDS:
        raise UserError(f"speeds: {speeds!r} is not a speed convention (known: "
                        f"{', '.join(SPEEDS)})")
    return speeds


def known_parameters(overrides: Mapping[str, float] | None = None) -> dict[str, float]:
    """The known plant parameters: the defaults, updated by ``overrides``, without the unknowns.

    Parameters
    ----------
    overrides : mapping, optional
        Parameter values (SI) from a parameter file; values of unknowns are dropped.

    Returns
    -------
    dict
        Name to value for every plant parameter that is not estimated.
    """
    known = {name: par.value for name, par in DEFAULTS.items() if name not in UNKNOWN}
    known.update({k: float(v) for k, v in (overrides or {}).items() if k not in UNKNOWN})
    return known


def simulate_states(params: Mapping[str, float], e_a: np.ndarray, step: float
                    ) -> np.ndarray:
    """The angles and speeds of both joints for a voltage record, from rest, by the plant core.

    Parameters
    ----------
    params : mapping
        Plant parameters (SI), defaults for the missing ones.
    e_a : ndarray, shape (n,)
        Voltage held over the sample period ending at each row (row 0: the start).
    step : float
        Sample period, s.

    Returns
    -------
    ndarray, shape (n, 4)
        ``theta1``, ``omega1``, ``theta2``, ``omega2`` at each sample instant, SI; NaN from a
        step whose result is not finite.

    Raises
    ------
    UserError
        When the parameters lie outside the plant's range of validity (a fit that strays
        there is stopped, not fed a trajectory float64 cannot compute).
    """
    problems = range_problems(params)
    if problems:
        raise UserError(f"the plant parameters reached are refused: {'; '.join(problems)}")
    plant = PlantIntegrator(build_model(params))
    states = np.zeros((len(e_a), 4))
    for k in range(1, len(e_a)):
        if not plant.step(float(e_a[k]), 0.0, step):
            states[k:] = np.nan
            break
        states[k] = plant.z[:4]
    return states


def simulate_angles(params: Mapping[str, float], e_a: np.ndarray, step: float) -> np.ndarray:
    """The angles of both joints for a voltage record, from rest, by the plant core.

    Parameters
    ----------
    params : mapping
        Plant parameters (SI), defaults for the missing ones.
    e_a : ndarray, shape (n,)
        Voltage held over the sample period ending at each row (row 0: the start).
    step : float
        Sample period, s.

    Returns
    -------
    ndarray, shape (n, 2)
        ``theta1``, ``theta2`` at each row, rad.
    """
    return simulate_states(params, e_a, step)[:, 0::2].copy()


def simulate_speeds(params: Mapping[str, float], e_a: np.ndarray, step: float,
                    smooth: int, speeds: str = "difference") -> np.ndarray:
    """The model's measured speeds for a voltage record, from rest.

    Parameters
    ----------
    params : mapping
        Plant parameters (SI), defaults for the missing ones.
    e_a : ndarray, shape (n,)
        Voltage held over the sample period ending at each row (row 0: the start).
    step : float
        Sample period, s.
    smooth : int
        Order of the causal moving mean applied to the speeds (1: none).
    speeds : str
        What a speed is (:data:`SPEEDS`): ``"difference"``, the angle change over the
        sample period, or ``"instantaneous"``.

    Returns
    -------
    ndarray, shape (n, 2)
        ``omega1``, ``omega2`` as the record's measurement and smoothing would report them,
        without the rounding to whole counts.
    """
    states = simulate_states(params, e_a, step)
    if check_speeds(speeds) == "instantaneous":
        return moving_mean(states[:, 1::2], smooth)
    return estimates(difference_speeds(states[:, 0::2], step), smooth)


def load_known_parameters(path: Path | None) -> dict[str, float]:
    """The ``[FlexibleJointPlant]`` table of a parameter file, checked (empty without a file).

    Parameters
    ----------
    path : Path or None
        The TOML file.

    Returns
    -------
    dict
        Parameter name to value (SI).

    Raises
    ------
    UserError
        Naming the file and key when the file or a value is bad, or the table is missing.
    """
    if path is None:
        return {}
    from flexjoint.fmu.plant.parameters import validate
    from flexjoint.params import check_parameter_table, load_parameter_file

    tables = load_parameter_file(path)
    if MODEL_NAME not in tables:
        raise UserError(f"{path}: no [{MODEL_NAME}] table")
    known = {name: par.value for name, par in DEFAULTS.items()}
    return check_parameter_table(str(path), MODEL_NAME, tables[MODEL_NAME], known, validate)
