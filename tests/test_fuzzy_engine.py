"""The fuzzy engine against simpful, against hand-computed values, and against itself."""

from __future__ import annotations

import math

import numpy as np
import pytest
import simpful as sf
from flexjoint.fmu.controller import fuzzy

OUTPUTS = ("yKp", "yKi", "yKd")
PAPER_TO_SET = {"0": "Z", "NB": "NB", "NM": "NM", "NS": "NS", "PS": "PS", "PM": "PM", "PB": "PB"}
G_K = 1.0 / (2.0 * 0.4247**2)  # Gaussian exponent factor, 1 / (2 sigma^2)


def _simpful_variable() -> sf.LinguisticVariable:
    """Seven sets: Gaussians NB, PB at -3, 3 (sigma 0.4247), triangles NM..PM in between."""
    sets = [sf.FuzzySet(function=sf.Gaussian_MF(-3.0, 0.4247), term="NB")]
    for term, centre in zip(("NM", "NS", "Z", "PS", "PM"), (-2, -1, 0, 1, 2), strict=True):
        triangle = sf.Triangular_MF(centre - 1.0, float(centre), centre + 1.0)
        sets.append(sf.FuzzySet(function=triangle, term=term))
    sets.append(sf.FuzzySet(function=sf.Gaussian_MF(3.0, 0.4247), term="PB"))
    return sf.LinguisticVariable(sets, universe_of_discourse=[-3.0, 3.0])


@pytest.fixture(scope="module")
def simpful_system() -> sf.FuzzySystem:
    """A Sugeno system of Table 1: min for AND, crisp consequents at the set centres (eq. 22)."""
    system = sf.FuzzySystem(show_banner=False, verbose=False)
    system.add_linguistic_variable("dev", _simpful_variable())
    system.add_linguistic_variable("rate", _simpful_variable())
    for term, centre in zip(("NB", "NM", "NS", "Z", "PS", "PM", "PB"), range(-3, 4), strict=True):
        system.set_crisp_output_value(term, float(centre))
    rows = ("NB", "NM", "NS", "Z", "PS", "PM", "PB")
    rules = [
        f"IF (dev IS {rows[i]}) AND (rate IS {rows[j]}) THEN ({out} IS {PAPER_TO_SET[label]})"
        for i, row in enumerate(fuzzy.RULE_LABELS)
        for j, cell in enumerate(row)
        for out, label in zip(OUTPUTS, cell, strict=True)
    ]
    system.add_rules(rules, verbose=False)
    return system


def _simpful_infer(system: sf.FuzzySystem, x: float, y: float) -> tuple[float, float, float]:
    """simpful's Sugeno inference at (x, y), the inputs clipped to [-3, 3] as the engine does."""
    system.set_variable("dev", min(max(x, -3.0), 3.0), verbose=False)
    system.set_variable("rate", min(max(y, -3.0), 3.0), verbose=False)
    result = system.Sugeno_inference(list(OUTPUTS))
    return tuple(float(result[name]) for name in OUTPUTS)


def _assert_matches_simpful(system: sf.FuzzySystem, values: np.ndarray) -> None:
    """The engine equals simpful to 1e-12 on the grid values x values."""
    cache: dict[tuple[float, float], tuple[float, float, float]] = {}
    worst = 0.0
    for x in values:
        for y in values:
            key = (min(max(x, -3.0), 3.0), min(max(y, -3.0), 3.0))
            if key not in cache:  # points beyond +-3 clip to the same simpful input
                cache[key] = _simpful_infer(system, *key)
            got = fuzzy.infer(float(x), float(y))
            worst = max(worst, max(abs(a - b) for a, b in zip(got, cache[key], strict=True)))
    assert worst <= 1e-12


@pytest.mark.slow
def test_engine_equals_simpful_on_a_grid_with_the_clipped_region(simpful_system):
    values = np.arange(-50, 51) * 0.09  # 101 x 101 = 10,201 points on [-4.5, 4.5]
    assert (np.abs(values) > 3.0).sum() == 34
    _assert_matches_simpful(simpful_system, values)


def test_engine_equals_simpful_at_centres_and_crossings(simpful_system):
    _assert_matches_simpful(simpful_system, np.arange(-7, 8) * 0.5)


def test_origin_by_hand():
    # mu(0) = 1 for Z, g = exp(-9 K) for the Gaussians NB and PB, 0 for the triangles; so rule
    # (Z, Z) fires at 1 and the 8 rules pairing Z, NB, PB (not Z, Z) at g.
    # (Z,Z) = 0,0,NS; (Z,NB) = PM,NM,0; (Z,PB) = NM,PM,0; (NB,Z) = PM,NM,NB; (PB,Z) = NM,PM,PM;
    # (NB,NB) = PB,NB,PS; (NB,PB) = 0,0,PS; (PB,NB) = 0,0,PB; (PB,PB) = NB,PB,PB.
    g = math.exp(-9.0 * G_K)
    kp = (0.0 + g * (2 - 2 + 2 - 2 + 3 + 0 + 0 - 3)) / (1.0 + 8.0 * g)
    ki = (0.0 + g * (-2 + 2 - 2 + 2 - 3 + 0 + 0 + 3)) / (1.0 + 8.0 * g)
    kd = (-1.0 + g * (0 + 0 - 3 + 2 + 1 + 1 + 3 + 3)) / (1.0 + 8.0 * g)
    assert kd - (-1.0) > 1e-10  # the Gaussian tails move the result off the Z/Z consequent
    np.testing.assert_allclose(fuzzy.infer(0.0, 0.0), (kp, ki, kd), rtol=0.0, atol=1e-15)


def test_interior_point_by_hand():
    # x = 1: PS 1, NB exp(-16 K), PB exp(-4 K).  y = -2: NM 1, NB exp(-K), PB exp(-25 K).
    nb_x, pb_x = math.exp(-16.0 * G_K), math.exp(-4.0 * G_K)
    nb_y, pb_y = math.exp(-1.0 * G_K), math.exp(-25.0 * G_K)
    rules = [  # (strength, consequent centres of Table 1's cell)
        (min(nb_x, nb_y), (3, -3, 1)),  # NB, NB: PB,NB,PS
        (min(nb_x, 1.0), (3, -3, -1)),  # NB, NM: PB,NB,NS
        (min(nb_x, pb_y), (0, 0, 1)),  # NB, PB: 0,0,PS
        (min(1.0, nb_y), (1, -2, 0)),  # PS, NB: PS,NM,0
        (1.0, (1, -1, 0)),  # PS, NM: PS,NS,0
        (min(1.0, pb_y), (-2, 3, 0)),  # PS, PB: NM,PB,0
        (min(pb_x, nb_y), (0, 0, 3)),  # PB, NB: 0,0,PB
        (min(pb_x, 1.0), (0, 0, 2)),  # PB, NM: 0,0,PM
        (min(pb_x, pb_y), (-3, 3, 3)),  # PB, PB: NB,PB,PB
    ]
    total = sum(w for w, _ in rules)
    expected = [sum(w * c[k] for w, c in rules) / total for k in range(3)]
    np.testing.assert_allclose(fuzzy.infer(1.0, -2.0), expected, rtol=0.0, atol=1e-15)


def test_corner_by_hand_and_clipping():
    # At -3 only NB (1) and PB (exp(-36 K)) are nonzero; (NB,NB) = PB,NB,PS dominates.
    g = math.exp(-36.0 * G_K)
    expected = ((3 - 3 * g) / (1 + 3 * g), (-3 + 3 * g) / (1 + 3 * g), (1 + 7 * g) / (1 + 3 * g))
    assert fuzzy.infer(-3.0, -3.0) == pytest.approx(expected, abs=1e-15)
    assert fuzzy.infer(-7.5, -1e9) == fuzzy.infer(-3.0, -3.0)
    assert fuzzy.infer(math.inf, 4.0) == fuzzy.infer(3.0, 3.0)


def test_outputs_stay_on_the_universe():
    # A centre average of values on [-3, 3] (eq. 22); 1e-15 leaves room for one rounding.
    rng = np.random.default_rng(3)
    for x, y in rng.uniform(-5.0, 5.0, size=(2000, 2)):
        assert all(abs(v) <= 3.0 + 1e-15 for v in fuzzy.infer(x, y))


def test_vectorised_equals_scalar():
    rng = np.random.default_rng(5)
    x = rng.uniform(-4.0, 4.0, size=(40, 50))
    y = rng.uniform(-4.0, 4.0, size=(40, 50))
    grid = fuzzy.infer_grid(x, y)
    assert grid.shape == (40, 50, 3)
    scalar = np.array([fuzzy.infer(a, b) for a, b in zip(x.ravel(), y.ravel(), strict=True)])
    scalar = scalar.reshape(40, 50, 3)
    np.testing.assert_allclose(grid, scalar, rtol=0.0, atol=1e-14)
    column = fuzzy.infer_grid(np.array([[0.5], [-1.5]]), np.array([2.0, 0.25, -3.5]))
    assert column.shape == (2, 3, 3)
    np.testing.assert_allclose(column[1, 2], fuzzy.infer(-1.5, -3.5), rtol=0.0, atol=1e-14)


def test_membership_shapes():
    mu = fuzzy.membership(np.array([-2.5, 0.25, 4.0]))
    assert mu.shape == (3, 7)
    assert abs(mu[0, 0] - 0.5) < 1e-4 and mu[0, 1] == 0.5  # NB crosses NM at 0.5
    np.testing.assert_allclose(mu[1, 3:5], (0.75, 0.25), rtol=0.0, atol=1e-15)
    assert mu[2, 6] == pytest.approx(math.exp(-G_K))  # a full Gaussian beyond +3, not clipped
    assert mu[2, 5] == 0.0


def test_membership_mirror_symmetry_and_partition():
    x = np.linspace(-4.0, 4.0, 801)
    np.testing.assert_allclose(fuzzy.membership(-x), fuzzy.membership(x)[:, ::-1], atol=1e-15)
    inner = np.abs(x) <= 2.0
    np.testing.assert_allclose(fuzzy.membership(x)[inner, 1:6].sum(axis=1), 1.0, atol=1e-15)


def test_nan_is_refused():
    with pytest.raises(ValueError):
        fuzzy.infer(math.nan, 0.0)
    with pytest.raises(ValueError):
        fuzzy.infer_grid(np.array([0.0, math.nan]), np.array(1.0))
