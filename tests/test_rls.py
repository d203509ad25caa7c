"""RLS of eqs. (13)-(14): the recursion against batch least squares, the regression form
against data simulated by the plant core."""

from __future__ import annotations

import numpy as np
import pytest
from flexjoint.fmu.plant.parameters import DEFAULTS

from flexjoint.fmu.encoder.core import difference_speeds, estimates, moving_mean
from flexjoint.identification.model import UNKNOWN, known_parameters, simulate_states
from flexjoint.identification.records import record_from_arrays
from flexjoint.identification.rig_test import RigTest, voltage_profile
from flexjoint.identification.rls import recursive_least_squares, regression_form, rls_estimate

TRUTH = {name: DEFAULTS[name].value for name in UNKNOWN}


def test_recursion_reaches_the_batch_least_squares_solution():
    """With a weak prior, RLS minimises eq. (14): the batch solution (numpy lstsq)."""
    rng = np.random.default_rng(1)
    h = rng.normal(size=(400, 5)) * np.array([1.0, 10.0, 0.1, 3.0, 1.0])
    z = h @ np.array([1.0, -2.0, 3.0, 0.5, 4.0]) + rng.normal(scale=0.1, size=400)
    kappa, p = recursive_least_squares(z, h, np.zeros(5), 1e10 * np.eye(5))
    batch = np.linalg.lstsq(h, z, rcond=None)[0]
    assert np.allclose(kappa, batch, rtol=1e-7, atol=1e-8)
    assert np.allclose(p, np.linalg.inv(h.T @ h), rtol=1e-5)


def record_for(levels: tuple[float, ...], smooth: int, speeds: str = "difference"):
    """Noise-free measured speeds of the default plant (angle differences or the plant's
    instantaneous speeds, smoothed)."""
    spec = RigTest(levels=levels, smooth=smooth)
    e_a = voltage_profile(spec)
    states = simulate_states(TRUTH, e_a, spec.step)
    if speeds == "difference":
        measured = estimates(difference_speeds(states[:, 0::2], spec.step), smooth)
    else:
        measured = moving_mean(states[:, 1::2], smooth)
    return record_from_arrays("core", np.arange(len(e_a)) * spec.step, e_a, measured[:, 0],
                              measured[:, 1])


@pytest.mark.parametrize("speeds", ["difference", "instantaneous"])
@pytest.mark.parametrize("smooth", [1, 4])
def test_the_regression_form_holds_on_exact_data(smooth, speeds):
    """z - h kappa at the true parameters is small against z itself: eq. (13) holds to the
    order (omega_n h)**2 of the central differences.  Instantaneous speeds give the angles by
    the trapezoidal rule only, whose error over the start-up's fast transient (a time
    constant of about one sample) stays in the spring's twist: 0.8 % on joint II's row."""
    record = record_for((22.0,), smooth, speeds)
    reg = regression_form(record, known_parameters(), smooth, speeds)
    bound = 2e-3 if speeds == "difference" else 1e-2
    kappa = np.array([TRUTH[name] for name in UNKNOWN])
    error = reg.z - np.einsum("kri,i->kr", reg.h, kappa)
    assert len(reg.index) > 1800  # only the start and near-stops are left out
    for r in range(2):
        assert np.sqrt(np.mean(error[:, r] ** 2)) < bound * np.sqrt(np.mean(reg.z[:, r] ** 2))


def test_rls_on_exact_multilevel_data_finds_all_five():
    result = rls_estimate(record_for((8.0, 15.0, 22.0), 4), known_parameters(), 4)
    for name in UNKNOWN:
        assert result.estimates[name] == pytest.approx(TRUTH[name], rel=0.02), name
    assert result.estimates["K"] == pytest.approx(TRUTH["K"], rel=1e-3)


def test_rls_on_one_level_cannot_separate_c1_from_f1():
    """At one voltage the regressors of C1 (omega1) and f1 (sign omega1 = 1) in the joint I
    row hardly differ: exact data leave C1 wrong by far more than K, C2, f2; three levels
    pull the two regressors apart."""
    single = record_for((22.0,), 4)
    result = rls_estimate(single, known_parameters(), 4)
    assert abs(result.estimates["C1"] / TRUTH["C1"] - 1) > 0.1
    for name in ("K", "C2", "f2"):
        assert result.estimates[name] == pytest.approx(TRUTH[name], rel=5e-3), name
    c1, f1 = UNKNOWN.index("C1"), UNKNOWN.index("f1")
    for levels, lowest, highest in (((22.0,), 0.99, 1.0), ((8.0, 15.0, 22.0), 0.0, 0.95)):
        h = regression_form(record_for(levels, 4), known_parameters(), 4).h[:, 0]
        cosine = abs(h[:, c1] @ h[:, f1]) / np.linalg.norm(h[:, c1]) / np.linalg.norm(h[:, f1])
        assert lowest <= cosine <= highest, (levels, cosine)
