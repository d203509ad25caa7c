"""The model side of the identification: which parameters are unknown, and the model's output.

The unknowns are the paper's five (section 3): the stiffness ``K`` of the torsion spring,
the viscous friction ``C1`` (joint I, shaft) and ``C2`` (joint II), and the Coulomb friction
torques ``f1``, ``f2``.  The others are known (the paper: inertias from CAD, motor constants
from the datasheet); they come from ``flexjoint.fmu.plant.parameters.DEFAULTS`` or a parameter file.

The model output is computed by the plant core itself (``flexjoint.fmu.plant.core``: eqs. 1-10 with
stick-slip friction, exact zero-order hold), never by a copy of its equations, and then
measured as the rig measures: angle differences over each sample period, then the causal
moving average of :mod:`flexjoint.identification.encoders`.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from flexjoint.errors import UserError
from flexjoint.fmu.plant.core import PlantIntegrator, build_model
from flexjoint.fmu.plant.parameters import DEFAULTS
from flexjoint.fmu.plant.variables import MODEL_NAME
from flexjoint.identification.encoders import moving_average, speeds_from_angles

__all__ = ["PRIORS", "UNKNOWN", "UNKNOWN_UNITS", "known_parameters", "load_known_parameters",
           "simulate_angles", "simulate_speeds"]

UNKNOWN = ("K", "C1", "C2", "f1", "f2")
"""The parameters the identification estimates, in this order everywhere."""

PRIORS: dict[str, float] = {"K": 0.002285, "C1": 4.2e-6, "C2": 4.2e-6, "f1": 0.0, "f2": 0.0}
"""The paper's estimates before the identification: K from eq. (12); C1, C2 the air's
viscous friction; f1, f2 taken as 0 (section 3)."""

UNKNOWN_UNITS = {name: DEFAULTS[name].unit for name in UNKNOWN}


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
    plant = PlantIntegrator(build_model(params))
    angles = np.zeros((len(e_a), 2))
    for k in range(1, len(e_a)):
        plant.step(float(e_a[k]), 0.0, step)
        z = plant.z
        angles[k, 0] = z[0]
        angles[k, 1] = z[2]
    return angles


def simulate_speeds(params: Mapping[str, float], e_a: np.ndarray, step: float,
                    smooth: int) -> np.ndarray:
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
        Order of the causal moving average applied to the speeds (1: none).

    Returns
    -------
    ndarray, shape (n, 2)
        ``omega1``, ``omega2`` as the encoders and the smoothing would report them, without
        the rounding to whole counts.
    """
    angles = simulate_angles(params, e_a, step)
    return moving_average(speeds_from_angles(angles, step), smooth)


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
