"""The master against closed forms: an integrator and a gain in a feedback loop.

The loop ``gain.u = integrator.x``, ``integrator.u = gain.y`` with ``x_{k+1} = x_k + h*u_k``
and ``y = g*u`` (sample and hold), ``x_0 = x0`` and the gain's start input ``u0`` (so its
first output is ``y_0 = g*u0``) has these exact discrete solutions:

* Gauss-Seidel, gain first: the gain reads ``x_k`` and the integrator the fresh ``g*x_k``:
  ``x_k = x0 (1 + h g)^k``.
* Gauss-Seidel, integrator first: the integrator reads the gain's last output, so the first
  step uses ``y_0``: ``x_1 = x0 + h g u0`` and ``x_k = x_1 (1 + h g)^(k-1)``.
* Jacobi (either order): both read the last point's outputs, ``x_{k+1} = x_k + h g x_{k-1}``
  with ``x_1 = x0 + h g u0``: ``x_k = A r1^k + B r2^k``, ``r = (1 +- sqrt(1 + 4 h g)) / 2``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from toy_fmus import build_toy_fmus

from flexjoint.cosim.events import NoiseEvent, StepEvent
from flexjoint.cosim.master import Experiment, Master, SimulationError
from flexjoint.cosim.noise import white_noise

H, G, X0, U0, STEPS = 0.01, -3.0, 1.0, 0.5, 200
LOOP = {"gain.u": "integrator.x", "integrator.u": "gain.y"}


@pytest.fixture(scope="module")
def toy(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The integrator and gain FMUs, built for this module."""
    return build_toy_fmus(tmp_path_factory.mktemp("toy"))


@pytest.fixture(scope="module")
def master() -> Master:
    """One master for the module's simulations (instances are reset between them)."""
    with Master() as shared:
        yield shared


def loop(toy: dict[str, Path], order: tuple[str, str], ordering: str, **kw: object
         ) -> Experiment:
    """The feedback loop with the instances stepped in ``order``."""
    files = {"gain": toy["Gain"], "integrator": toy["Integrator"]}
    return Experiment({name: files[name] for name in order}, LOOP,
                      {"gain.g": G, "integrator.x0": X0}, {"gain.u": U0},
                      stop_time=STEPS * H, step_size=H, ordering=ordering, **kw)


def jacobi_closed_form(k: np.ndarray) -> np.ndarray:
    """``x_k`` of the Jacobi loop (see the module docstring)."""
    root = math.sqrt(1.0 + 4.0 * H * G)
    r1, r2 = (1.0 + root) / 2.0, (1.0 - root) / 2.0
    x1 = X0 + H * G * U0
    b = (x1 - r1 * X0) / (r2 - r1)
    return (X0 - b) * r1 ** k + b * r2 ** k


def test_gauss_seidel_gain_first_is_the_closed_form(toy, master) -> None:
    rows = master.simulate(loop(toy, ("gain", "integrator"), "gauss-seidel"))
    k = np.arange(STEPS + 1)
    np.testing.assert_allclose(rows["integrator.x"], X0 * (1 + H * G) ** k, rtol=1e-12)
    np.testing.assert_allclose(rows["time"], k * H, rtol=0, atol=1e-12)
    # the input recorded at row k+1 is the one held over [t_k, t_k+1): g*x_k, fresh
    np.testing.assert_allclose(rows["integrator.u"][1:], G * rows["integrator.x"][:-1],
                               rtol=1e-12)


def test_gauss_seidel_integrator_first_is_the_closed_form(toy, master) -> None:
    rows = master.simulate(loop(toy, ("integrator", "gain"), "gauss-seidel"))
    k = np.arange(1, STEPS + 1)
    x1 = X0 + H * G * U0
    np.testing.assert_allclose(rows["integrator.x"][1:], x1 * (1 + H * G) ** (k - 1),
                               rtol=1e-12)


@pytest.mark.parametrize("order", [("gain", "integrator"), ("integrator", "gain")])
def test_jacobi_is_the_closed_form_in_either_order(toy, master, order) -> None:
    rows = master.simulate(loop(toy, order, "jacobi"))
    np.testing.assert_allclose(rows["integrator.x"], jacobi_closed_form(np.arange(STEPS + 1)),
                               rtol=1e-12)
    # Jacobi: the integrator's input over [t_k, t_k+1) is the gain's output at t_k
    np.testing.assert_array_equal(rows["integrator.u"][1:], rows["gain.y"][:-1])


def test_the_orderings_differ(toy, master) -> None:
    gs = master.simulate(loop(toy, ("gain", "integrator"), "gauss-seidel"))
    jacobi = master.simulate(loop(toy, ("gain", "integrator"), "jacobi"))
    assert np.max(np.abs(gs["integrator.x"] - jacobi["integrator.x"])) > 1e-2


def test_reused_instances_are_reset_to_their_defaults(toy, master) -> None:
    first = master.simulate(loop(toy, ("gain", "integrator"), "gauss-seidel"))
    plain = master.simulate(Experiment(
        {"gain": toy["Gain"], "integrator": toy["Integrator"]}, LOOP, stop_time=STEPS * H,
        step_size=H))
    again = master.simulate(loop(toy, ("gain", "integrator"), "gauss-seidel"))
    k = np.arange(STEPS + 1)
    np.testing.assert_allclose(plain["integrator.x"], 1.0 * (1 + H * 1.0) ** k, rtol=1e-12)
    np.testing.assert_array_equal(first, again)


def test_a_step_acts_from_the_first_point_at_or_after_its_time(toy, master) -> None:
    rows = master.simulate(Experiment(
        {"integrator": toy["Integrator"]}, parameters={"integrator.x0": 0.0},
        steps=[StepEvent("integrator.u", 0.503, 2.0)], stop_time=1.0, step_size=H))
    t = rows["time"]
    expected = np.where(t > 0.51 - 1e-12, 2.0 * (t - 0.51), 0.0)
    np.testing.assert_allclose(rows["integrator.x"], expected, rtol=0, atol=1e-12)


def test_noise_on_an_input_is_the_seeded_sequence(toy, master) -> None:
    psd, seed = 0.3, 7
    rows = master.simulate(Experiment(
        {"integrator": toy["Integrator"]}, inputs={"integrator.u": 1.5},
        noises=[NoiseEvent("integrator.u", 0.5, psd, seed)], stop_time=1.0, step_size=H))
    u = rows["integrator.u"][1:]  # held over step k
    np.testing.assert_array_equal(u[:50], 1.5)
    np.testing.assert_allclose(u[50:] - 1.5, white_noise(psd, H, 50, seed), rtol=0,
                               atol=1e-12)


def test_noise_on_a_connection_adds_to_the_signal(toy, master) -> None:
    rows = master.simulate(loop(toy, ("gain", "integrator"), "gauss-seidel",
                                noises=[NoiseEvent("gain.u", 0.0, 0.01, 3)]))
    added = rows["gain.u"][1:] - rows["integrator.x"][:-1]
    np.testing.assert_allclose(added, white_noise(0.01, H, STEPS, 3), rtol=0, atol=1e-12)


def test_explicit_record_list_keeps_its_order(toy, master) -> None:
    rows = master.simulate(loop(toy, ("gain", "integrator"), "gauss-seidel",
                                record=["integrator.x", "gain.g"]))
    assert rows.dtype.names == ("time", "integrator.x", "gain.g")
    np.testing.assert_array_equal(rows["gain.g"], G)


@pytest.mark.parametrize("change, message", [
    ({"connections": {"gain.y": "integrator.x"}}, "not an input"),
    ({"connections": {"gain.u": "integrator.u"}}, "not an output"),
    ({"inputs": {"gain.nothing": 1.0}}, "no variable"),
    ({"inputs": {"other.u": 1.0}}, "no instance"),
    ({"ordering": "random"}, "ordering"),
    ({"step_size": 0.0}, "step_size > 0"),
    ({"steps": [StepEvent("gain.u", 0.5, 1.0)]}, "connected"),
])
def test_bad_experiments_are_refused(toy, master, change, message) -> None:
    base = loop(toy, ("gain", "integrator"), "gauss-seidel")
    fields = {k: getattr(base, k) for k in base.__dataclass_fields__}
    fields.update(change)
    with pytest.raises(ValueError, match=message):
        master.simulate(Experiment(**fields))


def test_an_fmu_refusing_a_step_names_itself(plant_fmu, master) -> None:
    with pytest.raises(SimulationError, match="instance 'plant'.*J2"):
        master.simulate(Experiment({"plant": plant_fmu}, parameters={"plant.J2": -1.0},
                                   stop_time=0.01, step_size=0.005))

