"""The batch engine with encoder sensing (the rig of Fig. 10) against the encoder core and the FMUs.

References: the scalar encoder of the core (:class:`flexjoint.fmu.encoder.core.Encoder`, the
FMU's model) sample by sample; a scalar rig loop written here (two ``Encoder`` objects
sampling the joints' angles at ``t_k``, their estimates what the scalar closed loop's
controller sees); and the ``EncoderSpeed``, controller and plant FMUs of
``scenarios/fig10_rig.toml`` and ``fig10_rig_disturbance.toml`` through the master.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from flexjoint.fmu.controller.tuned import FUZZY_TUNED, PID_TUNED

from flexjoint.batch.loop import BatchLoop
from flexjoint.batch.sensing import EncoderLanes
from flexjoint.cosim.events import NoiseEvent, input_schedule
from flexjoint.cosim.master import Master, SimulationError
from flexjoint.cosim.names import values_of
from flexjoint.cosim.noise import white_noise
from flexjoint.fmu.encoder.core import Encoder
from flexjoint.fmu.loop.closed_loop import ClosedLoop
from flexjoint.scenarios.runner import experiment_for, prepare
from flexjoint.studies.batch_runs import exact_start_values

ROOT = Path(__file__).resolve().parents[1]
REF = math.radians(2000.0)
H = 0.005
TUNED = {"FuzzyPID": FUZZY_TUNED, "PID": PID_TUNED}


def _encoder(counts: float, gear: float, smoothing: float, offset: float) -> dict[str, float]:
    return {"counts_per_rev": counts, "gear_ratio": gear, "smoothing": smoothing,
            "offset": offset}


# (encoder I on the motor, 19 turns per joint turn; encoder II on joint II): 1000 to 16000
# counts per revolution, smoothing 1 to 8, offsets across [0, 1)
PAIRS = [(_encoder(c1, 19.0, s1, o1), _encoder(c2, 1.0, s2, o2))
         for c1, s1, o1, c2, s2, o2 in [
             (4000, 4, 0.6369616873214543, 4000, 4, 0.2697867137638703),  # the rig
             (1000, 1, 0.0, 16000, 8, 0.999),
             (16000, 8, 0.5, 1000, 1, 0.125),
             (2000, 2, 0.25, 8000, 3, 0.75),
             (8000, 3, 0.9, 2000, 6, 0.05),
             (3000, 6, 0.33, 12000, 2, 0.41),
             (12000, 5, 0.71, 5000, 7, 0.0),
             (5000, 7, 0.12, 3000, 5, 0.88)]]

OSCILLATING = {"Kp0": 0.2, "Ki0": 150.0, "Kd0": 0.0, "k_sync": 0.0, "tau_de": 0.0}
PLANTS = [({}, {}), ({"K": 0.7 * 0.00183, "J2": 1.3 * 2e-5}, {}), ({"f2": 0.01}, OSCILLATING)]
"""(plant, controller over the tuned one): nominal; soft spring and heavy joint II; an
oscillating loop whose joint II sticks and slips."""

RUNS = {"fig8": (10.0, None), "fig9a": (5.0, 2.0)}  # (stop time, load step at)


def scalar_rig(controller: str, params: dict, plant: dict, encoders: tuple[dict, dict],
               steps: int, tau: np.ndarray, noise2: np.ndarray | None = None,
               ) -> tuple[dict[str, np.ndarray], tuple[int, str, str] | None]:
    """The rig as the master steps its FMUs, in scalar Python: the encoders sample the
    angles at t_k, the controller sees their estimates (plus noise on omega2), the plant
    moves.  Returns the rows (NaN after a refused step) and (step, encoder, why) of a
    refusal."""
    loop = ClosedLoop(controller, params, plant)
    sensors = [Encoder(**e) for e in encoders]
    rows = {name: np.full(steps + 1, np.nan) for name in
            ("omega1", "omega2", "omega1_measured", "omega2_measured", "e_a")}
    _, omega1, _, omega2, _ = loop.plant.state_list()
    rows["omega1"][0], rows["omega2"][0] = omega1, omega2
    rows["omega1_measured"][0] = rows["omega2_measured"][0] = rows["e_a"][0] = 0.0
    for k in range(steps):
        theta1, _, theta2, _, _ = loop.plant.state_list()
        estimates = []
        for name, sensor, theta in (("enc1", sensors[0], theta1), ("enc2", sensors[1], theta2)):
            problem, count, speed, estimate = sensor.next_sample(theta, H)
            if problem:
                return rows, (k, name, problem)
            sensor.take(count, speed)
            estimates.append(estimate)
        seen2 = estimates[1] if noise2 is None else estimates[1] + float(noise2[k])
        out = loop.step(REF, float(tau[k]), H, measured_omega2=seen2,
                        measured_omega1=estimates[0])
        assert out is not None
        _, omega1, _, omega2, _ = loop.plant.state_list()
        rows["omega1"][k + 1], rows["omega2"][k + 1] = omega1, omega2
        rows["omega1_measured"][k + 1], rows["omega2_measured"][k + 1] = estimates
        rows["e_a"][k + 1] = out.e_a
    return rows, None


def _angles(lanes: int, samples: int, seed: int) -> np.ndarray:
    """Joint angles that speed up, reverse and stop (a random walk of the speed)."""
    rng = np.random.default_rng(seed)
    speed = np.cumsum(rng.normal(0.0, 2.0, (samples, lanes)), axis=0)
    speed[samples // 2: samples // 2 + 20] = 0.0  # at rest for a while
    return np.cumsum(speed, axis=0) * H + rng.uniform(-10.0, 10.0, lanes)


@pytest.mark.parametrize("pairs", [PAIRS, [PAIRS[1]], [(_encoder(4000, 1.0, 1, 0.5),) * 2]])
def test_encoder_lanes_are_the_scalar_encoder_sample_by_sample(pairs) -> None:
    """Every lane's estimate equals Encoder.next_sample's bit for bit, whatever the other
    lanes' smoothing (the ring's length), one lane alone, smoothing 1 everywhere."""
    params = [p for pair in pairs for p in pair]
    theta = _angles(len(params), 300, seed=len(params))
    lanes = EncoderLanes(params, H)
    scalars = [Encoder(**p) for p in params]
    for row in theta:
        estimate, refused = lanes.sample(row)
        assert refused == {}
        for lane, scalar in enumerate(scalars):
            problem, count, speed, expected = scalar.next_sample(float(row[lane]), H)
            assert problem == ""
            scalar.take(count, speed)
            assert estimate[lane] == expected
    lanes.reset()  # from the start again: the same numbers
    assert lanes.sample(theta[0])[0].tolist() == [0.0] * len(params)


def test_encoder_lanes_refuse_what_the_encoder_refuses_with_its_words() -> None:
    """A count beyond 2**53 and an estimate that overflows: the lane is refused with the
    scalar encoder's reason; the other lanes go on as before."""
    params = [_encoder(4000, 19.0, 4, 0.3), _encoder(1, 1e-300, 2, 0.0),
              _encoder(4000, 1.0, 3, 0.5)]
    theta = np.array([[0.0, 0.0, 0.0], [0.1, 6.3e295, 0.2], [0.3, 6.3e306, 1e20]])
    lanes = EncoderLanes(params, H, name="enc2")
    scalars = [Encoder(**p) for p in params]
    refusals = {}
    for k, row in enumerate(theta):
        estimate, refused = lanes.sample(row)
        for lane, scalar in enumerate(scalars):
            if lane in refusals:
                continue
            problem, count, speed, expected = scalar.next_sample(float(row[lane]), H)
            if problem:
                refusals[lane] = (k, problem)
                continue
            scalar.take(count, speed)
            assert estimate[lane] == expected
        assert {lane: why for lane, (at, why) in refusals.items() if at == k} == refused
    assert sorted(refusals) == [1, 2]
    assert "beyond 2**53" in refusals[2][1] and "not finite" in refusals[1][1]


def test_encoder_lanes_refuse_parameters_the_fmu_refuses() -> None:
    with pytest.raises(ValueError, match=r"lane 1: impossible parameters: smoothing = 2\.5"):
        EncoderLanes([_encoder(4000, 1.0, 4, 0.0), _encoder(4000, 1.0, 2.5, 0.0)], H)


def _rig_lanes(controller: str) -> tuple[list[dict], list[dict], list[tuple[dict, dict]]]:
    params, plants, pairs = [], [], []
    for plant, controller_params in PLANTS:
        for pair in PAIRS:
            params.append({**TUNED[controller], **controller_params})
            plants.append(plant)
            pairs.append(pair)
    return params, plants, pairs


@pytest.mark.parametrize("run", list(RUNS))
@pytest.mark.parametrize("controller", [
    "PID", pytest.param("FuzzyPID", marks=pytest.mark.slow)])
def test_every_rig_lane_equals_the_scalar_rig(controller: str, run: str) -> None:
    """Lanes with their own encoders (1000-16000 counts, smoothing 1-8, offsets, gears 19
    and 1) on three plants, Fig. 8's step and Fig. 9a's load step: each lane is the scalar
    rig to <= 1e-9 rad/s (the PID to the bit), the encoders' estimates too."""
    stop, load_at = RUNS[run]
    steps = round(stop / H)
    tau = np.zeros(steps)
    if load_at is not None:
        tau[round(load_at / H):] = -1e-3
    params, plants, pairs = _rig_lanes(controller)
    loop = BatchLoop(controller, params, plants, H,
                     encoders={"omega1": [p[0] for p in pairs], "omega2": [p[1] for p in pairs]})
    names = ("omega1", "omega2", "omega1_measured", "omega2_measured", "e_a")
    batch = loop.run(steps, omega_ref=REF, tau_d2=tau, record=names)
    assert batch.discarded == {}
    worst = 0.0
    for lane in range(len(params)):
        rows, refused = scalar_rig(controller, params[lane], plants[lane], pairs[lane], steps,
                                   tau)
        assert refused is None
        for name in names:
            error = float(np.max(np.abs(batch.signals[name][:, lane] - rows[name])))
            assert error <= 1e-9, (lane, name, error)
            worst = max(worst, error)
        if controller == "PID":
            assert np.array_equal(batch.signals["omega2"][:, lane], rows["omega2"])
    stuck = [lane for lane in range(len(params))
             if np.any(batch.signals["omega2"][round(0.5 / H):, lane] == 0.0)]
    together, alone = loop.plants.event_steps
    assert stuck and together > 0 and alone > 0  # lanes stick and slip, both ways of stepping


def test_a_rig_lane_does_not_depend_on_the_other_lanes() -> None:
    """The same lane alone (the ring as long as its own smoothing) and among others."""
    params, plants, pairs = _rig_lanes("PID")

    def run(order: list[int]) -> np.ndarray:
        loop = BatchLoop("PID", [params[i] for i in order], [plants[i] for i in order], H,
                         encoders={"omega1": [pairs[i][0] for i in order],
                                   "omega2": [pairs[i][1] for i in order]})
        return loop.run(300, omega_ref=REF, record=("omega2",)).signals["omega2"]

    every = run(list(range(len(params))))
    for order in ([1], [2, 1], [16, 0, 5]):
        alone = run(order)
        for column, lane in enumerate(order):
            assert np.array_equal(alone[:, column], every[:, lane])


def test_noise_on_the_seen_speed_is_added_to_the_estimate() -> None:
    """Fig. 9b's noise on controller.omega2 of the rig: added to encoder II's estimate."""
    steps = 600
    noise = np.zeros((steps, len(PAIRS)))
    for lane in range(len(PAIRS)):
        noise[300:, lane] = white_noise(math.radians(1.0) ** 2 * 0.4, H, steps - 300, lane)
    loop = BatchLoop("PID", [PID_TUNED] * len(PAIRS), [{}] * len(PAIRS), H,
                     encoders={"omega1": [p[0] for p in PAIRS], "omega2": [p[1] for p in PAIRS]})
    batch = loop.run(steps, omega_ref=REF, noise_omega2=noise, record=("omega2",))
    for lane, pair in enumerate(PAIRS):
        rows, _ = scalar_rig("PID", PID_TUNED, {}, pair, steps, np.zeros(steps), noise[:, lane])
        assert np.array_equal(batch.signals["omega2"][:, lane], rows["omega2"])


def test_a_refused_sample_ends_its_lane_with_the_encoders_reason() -> None:
    """Encoder I with 1e15 counts per revolution passes 2**53 counts as joint I turns: the
    lane ends at the step the scalar rig's encoder refuses, for its reason, the others run."""
    pairs = [PAIRS[0], (_encoder(1e15, 19.0, 4, 0.5), PAIRS[0][1]), PAIRS[3]]
    steps = 400
    loop = BatchLoop("PID", [PID_TUNED] * 3, [{}] * 3, H,
                     encoders={"omega1": [p[0] for p in pairs], "omega2": [p[1] for p in pairs]})
    batch = loop.run(steps, omega_ref=REF, record=("omega2",))
    _, refused = scalar_rig("PID", PID_TUNED, {}, pairs[1], steps, np.zeros(steps))
    assert refused is not None and "beyond 2**53" in refused[2]
    assert batch.discarded == {1: refused}
    k = refused[0]
    assert np.all(np.isnan(batch.signals["omega2"][k + 1:, 1]))
    assert np.all(np.isfinite(batch.signals["omega2"][:, [0, 2]]))


def test_a_loop_without_controller_or_with_an_unknown_speed_has_no_encoders() -> None:
    with pytest.raises(ValueError, match="encoders feed the controller"):
        BatchLoop(None, [], [{}], H, encoders={"omega2": [PAIRS[0][1]]})
    with pytest.raises(ValueError, match="not \\['theta2'\\]"):
        BatchLoop("PID", [PID_TUNED], [{}], H, encoders={"theta2": [PAIRS[0][1]]})
    loop = BatchLoop("PID", [PID_TUNED], [{}], H, encoders={"omega2": [PAIRS[0][1]]})
    with pytest.raises(ValueError, match="no encoder measures that speed"):
        loop.run(10, record=("omega1_measured",))


# --- against the FMUs through the master ------------------------------------------------

def _experiment(fmu_dir: Path, source: str, run_name: str, pair: tuple[dict, dict],
                **changes: object):
    scenario, infos = prepare([ROOT / "scenarios" / source], fmu_dir)[0]
    run = next(r for r in scenario.runs if r.name == run_name)
    experiment = experiment_for(scenario, run, infos[run.name])
    parameters = {**experiment.parameters, **{f"enc{joint}.{name}": value
                                              for joint, encoder in enumerate(pair, start=1)
                                              for name, value in encoder.items()}}
    record = ["plant.omega1", "plant.omega2", "enc1.omega", "enc2.omega", "plant.e_a"]
    experiment = dataclasses.replace(experiment, parameters=parameters, record=record,
                                     **changes)
    return experiment, exact_start_values(infos)[run.name]


def _batch_of(experiments: list, infos: dict, noises: dict[str, str] | None = None):
    """The lanes of the experiments' runs (their FMUs' exact start values, their
    parameters), with the master's schedules of the events."""
    e = experiments[0]
    steps = e.step_count()
    controller = infos["controller"].model_name
    params, plants, encoders = [], [], {"omega1": [], "omega2": []}
    for experiment in experiments:
        given = experiment.parameters
        params.append({**infos["controller"].start_values(), **values_of("controller", given)})
        plants.append({**infos["plant"].start_values(), **values_of("plant", given)})
        for speed, instance in (("omega1", "enc1"), ("omega2", "enc2")):
            encoders[speed].append({**infos[instance].start_values(),
                                    **values_of(instance, given)})

    def schedule(name: str) -> np.ndarray | None:
        columns = [input_schedule(0.0 if name in x.connections else x.inputs.get(name, 0.0),
                                  [s for s in x.steps if s.variable == name],
                                  [n for n in x.noises if n.variable == name],
                                  x.start_time, x.step_size, steps) for x in experiments]
        return np.stack(columns, axis=1)

    loop = BatchLoop(controller, params, plants, e.step_size, encoders=encoders)
    extra = {keyword: schedule(name) for keyword, name in (noises or {}).items()}
    return loop.run(steps, omega_ref=schedule("controller.omega_ref"),
                    tau_d2=schedule("plant.tau_d2"),
                    record=("omega1", "omega2", "omega1_measured", "omega2_measured", "e_a"),
                    **extra)


def _assert_lanes_are_the_fmus(batch, experiments: list) -> float:
    worst = 0.0
    with Master() as master:
        for lane, experiment in enumerate(experiments):
            rows = master.simulate(experiment)
            for ours, theirs in (("omega1", "plant.omega1"), ("omega2", "plant.omega2"),
                                 ("omega1_measured", "enc1.omega"),
                                 ("omega2_measured", "enc2.omega"), ("e_a", "plant.e_a")):
                error = float(np.max(np.abs(batch.signals[ours][:, lane] - rows[theirs])))
                assert error <= 1e-9, (lane, ours, error)
                worst = max(worst, error)
    return worst


@pytest.mark.parametrize("source, run", [
    ("fig10_rig.toml", "fuzzy_pid"), ("fig10_rig.toml", "pid"),
    pytest.param("fig10_rig_disturbance.toml", "fuzzy_pid", marks=pytest.mark.slow),
    ("fig10_rig_disturbance.toml", "pid")])
def test_rig_lanes_equal_the_encoder_fmus_through_the_master(fmu_dir, source, run) -> None:
    """The rig scenarios' runs, their encoders as shipped and with other resolutions,
    smoothing and offsets: each lane is the master's run of the FMUs to <= 1e-9 rad/s."""
    made = [_experiment(fmu_dir, source, run, pair) for pair in PAIRS[:5]]
    experiments = [e for e, _ in made]
    batch = _batch_of(experiments, made[0][1])
    assert batch.discarded == {}
    assert _assert_lanes_are_the_fmus(batch, experiments) <= 1e-9


def test_noise_on_an_encoders_angle_and_on_the_seen_speed_as_the_master_adds_it(fmu_dir):
    """Noise events on enc1.theta and on controller.omega2 (both fed by a connection): the
    master adds them to the output that feeds the input, the batch engine likewise."""
    made = []
    for seed, pair in enumerate(PAIRS[:3]):
        noises = (NoiseEvent("enc1.theta", 0.5, 1e-8, seed), NoiseEvent("controller.omega2",
                                                                       1.0, 1e-4, 10 + seed))
        made.append(_experiment(fmu_dir, "fig10_rig.toml", "pid", pair, stop_time=2.0,
                                noises=noises))
    experiments = [e for e, _ in made]
    batch = _batch_of(experiments, made[0][1], {"noise_theta1": "enc1.theta",
                                                "noise_omega2": "controller.omega2"})
    assert _assert_lanes_are_the_fmus(batch, experiments) <= 1e-9


def test_the_refusal_is_the_encoder_fmus(fmu_dir) -> None:
    """Encoder I at 1e15 counts per revolution: the master's run stops at the step the
    lane is refused at, with the reason the lane gives."""
    pair = (_encoder(1e15, 19.0, 4, 0.5), PAIRS[0][1])
    experiment, infos = _experiment(fmu_dir, "fig10_rig.toml", "pid", pair, stop_time=2.0)
    batch = _batch_of([experiment], infos)
    [(lane, (k, instance, reason))] = batch.discarded.items()
    assert (lane, instance) == (0, "enc1")
    with Master() as master, pytest.raises(SimulationError) as raised:
        master.simulate(experiment)
    assert str(raised.value) == (f"instance 'enc1' refused fmi2DoStep at t = {k * H:g} s: "
                                 f"[Error] EncoderSpeed 'enc1': doStep refused: {reason}")
