"""The batch engine against the scalar cores: every lane is the scalar closed loop.

The scalar closed loop (:class:`flexjoint.fmu.loop.closed_loop.ClosedLoop`, which
``tests/test_tuning.py`` holds equal to the FMUs through the master) is the reference: each
lane, over the runs of Figs. 8, 9a and 9b, on lanes that stick, slip and saturate.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from flexjoint.fmu.controller.fuzzy import infer
from flexjoint.fmu.controller.fuzzy_pid import FuzzyPidLaw
from flexjoint.fmu.controller.pid import PidLaw, PidState
from flexjoint.fmu.controller.tuned import FUZZY_TUNED, PID_TUNED
from flexjoint.fmu.plant.core import PlantIntegrator, build_model
from flexjoint.fmu.plant.expm import expm

from flexjoint.batch.control import FuzzyPidLanes, PidLanes, infer_lanes
from flexjoint.batch.events import expm_lanes
from flexjoint.batch.loop import BatchLoop
from flexjoint.cosim.noise import white_noise
from flexjoint.fmu.loop.closed_loop import ClosedLoop
from flexjoint.studies.tuning import simulate_loop

REF = math.radians(2000.0)
H = 0.005
TUNED = {"FuzzyPID": FUZZY_TUNED, "PID": PID_TUNED}
OSCILLATING = {"Kp0": 0.2, "Ki0": 150.0, "Kd0": 0.0, "k_sync": 0.0, "tau_de": 0.0}

LANES = {  # name -> (plant parameters, controller parameters over the tuned ones)
    "nominal": ({}, {}),
    "soft spring, heavy joint II": ({"K": 0.7 * 0.00183, "J2": 1.3 * 2e-5}, {}),
    "stiff spring, light joint II": ({"K": 1.3 * 0.00183, "J2": 0.7 * 2e-5}, {}),
    "stick-slip": ({"f2": 0.01}, OSCILLATING),
    "joint II stops under the load": ({"f1": 4.0}, {}),
    "saturated": ({}, {"u_max": 6.0}),
    "no friction": ({"f1": 0.0, "f2": 0.0}, {}),
    "high gains": ({}, {"Kp0": 5.0, "Kd0": 0.2, "tau_de": 0.0}),
}

RUNS = {  # the runs of Figs. 8, 9a and 9b: (stop time, load step at, noise from)
    "fig8": (10.0, None, None),
    "fig9a": (5.0, 2.0, None),
    "fig9b": (5.0, None, 2.0),
}


def _noise(steps: int, start: float, seed: int) -> np.ndarray:
    """Fig. 9b's measurement noise (PSD 0.4 (deg/s)^2/Hz) from ``start``, as the master adds it."""
    values = np.zeros(steps)
    k = round(start / H)
    values[k:] = white_noise(math.radians(1.0) ** 2 * 0.4, H, steps - k, seed)
    return values


def _lanes(controller: str, copies: int = 3) -> tuple[list[dict], list[dict]]:
    """The lanes of :data:`LANES`, each ``copies`` times with its plant's K and J2 spread
    (so that many lanes meet an event in the same step and take it together)."""
    params, plants = [], []
    for copy in range(copies):
        for plant, controller_params in LANES.values():
            factor = 1.0 + 0.05 * copy
            plants.append({"K": 0.00183 * factor, "J2": 2e-5 / factor, **plant})
            params.append({**TUNED[controller], **controller_params})
    return params, plants


def _batch_and_scalar(controller: str, run: str):
    stop, load_at, noise_at = RUNS[run]
    steps = round(stop / H)
    params, plants = _lanes(controller)
    tau = np.zeros(steps)
    disturbances = ()
    if load_at is not None:
        tau[round(load_at / H):] = -1e-3
        disturbances = ((load_at, -1e-3),)
    noise = None
    if noise_at is not None:
        noise = np.stack([_noise(steps, noise_at, seed) for seed in range(len(plants))], 1)
    loop = BatchLoop(controller, params, plants, H)
    batch = loop.run(steps, omega_ref=REF, tau_d2=tau, noise_omega2=noise,
                     record=("omega1", "omega2", "e_a"))
    together, alone = loop.plants.event_steps
    assert together > 0 and alone > 0  # both ways of taking an event step are compared
    scalar = [simulate_loop(ClosedLoop(controller, params[lane], plants[lane]), REF, stop, H,
                            disturbances, None if noise is None else noise[:, lane])
              for lane in range(len(plants))]
    return batch, scalar, params


@pytest.mark.parametrize("run", list(RUNS))
@pytest.mark.parametrize("controller", ["FuzzyPID", "PID"])
def test_every_lane_equals_the_scalar_loop(controller: str, run: str) -> None:
    batch, scalar, params = _batch_and_scalar(controller, run)
    stuck = slipped = saturated = 0
    for lane, rows in enumerate(scalar):
        for name in ("omega1", "omega2"):
            error = np.max(np.abs(batch.signals[name][:, lane] - rows[name]))
            assert error <= 1e-9, (list(LANES)[lane % len(LANES)], name, error)
        # the master records the command one row later, with the state it produced
        assert np.max(np.abs(batch.signals["e_a"][1:, lane] - rows["e_a"][:-1])) <= 1e-9
        late = rows["time"] > 0.5
        stuck += bool(np.any((rows["omega2"] == 0.0) & late))
        slipped += bool(np.any(rows["omega1"] < 0.0))
        saturated += bool(np.any(np.abs(rows["e_a"]) >= params[lane]["u_max"]))
    assert stuck and slipped and saturated  # the lanes stick, reverse and saturate
    if controller == "PID":  # no exp in the law: the very same numbers
        for lane, rows in enumerate(scalar):
            assert np.array_equal(batch.signals["omega2"][:, lane], rows["omega2"])


def test_a_lane_does_not_depend_on_the_other_lanes() -> None:
    names = list(LANES)
    params = [{**FUZZY_TUNED, **LANES[n][1]} for n in names]
    plants = [LANES[n][0] for n in names]

    def run(order: list[int]) -> np.ndarray:
        loop = BatchLoop("FuzzyPID", [params[i] for i in order], [plants[i] for i in order], H)
        return loop.run(400, omega_ref=REF, record=("omega2",)).signals["omega2"]

    every = run(list(range(len(names))))
    for order in ([3], [5, 3], [7, 3, 0], [3, 3, 3, 3, 1]):
        alone = run(order)
        for column, lane in enumerate(order):
            assert np.array_equal(alone[:, column], every[:, lane])


def test_the_fuzzy_engine_of_lanes_is_the_cores() -> None:
    values = np.concatenate([np.linspace(-4.0, 4.0, 161), [-3.0, 3.0, 2.0, -2.0, 0.0, 1e-300]])
    x, y = (a.ravel() for a in np.meshgrid(values, values))
    ours = infer_lanes(x, y)
    theirs = np.array([infer(a, b) for a, b in zip(x.tolist(), y.tolist())]).T
    # equal up to numpy's exp in the sets NB and PB, which may differ from math.exp in the
    # last bit
    assert np.max(np.abs(ours - theirs)) <= 1e-15
    assert np.mean(ours == theirs) > 0.9


@pytest.mark.parametrize("lanes, law", [(PidLanes, PidLaw), (FuzzyPidLanes, FuzzyPidLaw)])
def test_the_control_laws_of_lanes_are_the_cores(lanes, law) -> None:
    rng = np.random.default_rng(5)
    base = FUZZY_TUNED
    params = [{**base, "Kp0": kp, "Ki0": ki, "tau_de": tau, "u_max": u}
              for kp, ki, tau, u in zip(rng.uniform(0, 5, 40), rng.uniform(0, 200, 40),
                                        [0.0, 0.01] * 20, [24.0, 2.0, 24.0, 0.5] * 10)]
    batch = lanes(params, H)
    scalars = [law.from_parameters(p) for p in params]
    states = [PidState()] * len(params)
    for _ in range(60):
        omega2, omega1 = rng.uniform(-5, 40, 40), rng.uniform(-5, 40, 40)
        u = batch.step(np.full(40, REF), omega2, omega1)
        for lane, scalar in enumerate(scalars):
            expected, _, _, _, states[lane] = scalar.step(states[lane], REF, float(omega2[lane]),
                                                          float(omega1[lane]), H)
            if law is PidLaw:
                assert u[lane] == expected
            else:
                assert abs(u[lane] - expected) <= 1e-12
    assert np.any(np.abs(u) == batch.u_max)  # some lanes saturate


def test_the_matrix_exponentials_of_lanes_are_the_cores() -> None:
    matrices = []
    for inductance, t in ((0.24e-3, 0.005), (0.24e-3, 1e-7), (1e-9, 0.005), (0.24e-3, 3.0)):
        integrator = PlantIntegrator(build_model({"L": inductance}))
        augmented = np.zeros((9, 9))
        augmented[:5, :] = integrator._ab * t
        matrices.append(augmented)
    ours = expm_lanes(np.array(matrices))
    for mine, matrix in zip(ours, matrices):
        assert np.array_equal(mine, expm(matrix))


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the overflow that ends the lane
def test_a_discarded_step_ends_its_lane_with_the_cores_reason() -> None:
    huge = {**PID_TUNED, "u_max": 1e308, "Kp0": 1e300}
    loop = BatchLoop("PID", [PID_TUNED, huge, PID_TUNED], [{}, {}, {}], H)
    run = loop.run(40, omega_ref=REF, record=("omega2",))
    [(lane, (k, instance, reason))] = run.discarded.items()
    assert (lane, instance) == (1, "plant")
    scalar = ClosedLoop("PID", huge)
    for step in range(k):
        assert scalar.step(REF, 0.0, H) is not None
    assert scalar.step(REF, 0.0, H) is None
    assert reason == scalar.plant.discarded
    assert np.all(np.isnan(run.signals["omega2"][k + 1:, 1]))
    assert np.all(np.isfinite(run.signals["omega2"][:, [0, 2]]))
