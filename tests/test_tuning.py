"""The core closed loop against the FMUs, the tuner's budget and its parameter file."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from flexjoint.fmu.controller.variables import FUZZY_DEFAULTS, PID_DEFAULTS

from flexjoint.cli.main import main
from flexjoint.cosim.fmi_host import ExtractedFmu
from flexjoint.fmu.loop.closed_loop import ClosedLoop
from flexjoint.params import load_parameter_file
from flexjoint.studies.tuning import (
    BOUNDS,
    PID_EQUIVALENT,
    NoiseTerms,
    TuningCase,
    case_cost,
    response_cost,
    response_cost_floor,
    robust_cost,
    simulate_loop,
    tune,
)

REF = math.radians(2000.0)
H = 0.005


def fmu_loop(fmu_dir, controller: str, params: dict, steps: int, tau_at: float):
    """Controller FMU then plant FMU each step (gauss-seidel), written here against fmpy."""
    with ExtractedFmu(fmu_dir / f"{controller}.fmu") as cfmu, \
            ExtractedFmu(fmu_dir / "FlexibleJointPlant.fmu") as pfmu:
        ctrl, plant = cfmu.instantiate("controller"), pfmu.instantiate("plant")
        ctrl.initialize(start_values={**params, "omega_ref": REF})
        plant.initialize()
        rows = []
        for k in range(steps):
            omega1, omega2 = plant.get(["omega1", "omega2"])
            ctrl.set({"omega2": omega2, "omega1": omega1})
            ctrl.do_step(H)
            e_a = ctrl.get(["e_a"])[0]
            plant.set({"e_a": e_a, "tau_d2": -1e-3 if k * H >= tau_at - 1e-12 else 0.0})
            plant.do_step(H)
            rows.append((omega1, omega2, e_a))
        ctrl.free()
        plant.free()
    return np.array(rows)


@pytest.mark.parametrize(("controller", "params"), [("FuzzyPID", FUZZY_DEFAULTS),
                                                    ("PID", PID_DEFAULTS)])
def test_core_loop_equals_the_fmus_in_gauss_seidel_order(fmu_dir, controller, params):
    steps = 500
    ours = simulate_loop(ClosedLoop(controller, params), REF, steps * H, H, ((1.5, -1e-3),))
    theirs = fmu_loop(fmu_dir, controller, params, steps, 1.5)
    assert np.max(np.abs(ours["omega1"][:steps] - theirs[:, 0])) < 1e-12
    assert np.max(np.abs(ours["omega2"][:steps] - theirs[:, 1])) < 1e-12
    assert np.max(np.abs(ours["e_a"][:steps] - theirs[:, 2])) < 1e-12


def test_both_controllers_get_the_same_budget_and_the_best_never_worsens():
    case = TuningCase(REF, 1.0, disturbances=((0.6, -1e-3),))
    results = {c: tune(c, [case], population=6, maxiter=2, seed=3) for c in BOUNDS}
    assert results["PID"].evaluations == results["FuzzyPID"].evaluations == 6 * 3
    for controller, result in results.items():
        assert result.cost == pytest.approx(case_cost(controller, result.params, case))
        lo_hi = BOUNDS[controller]
        assert all(lo_hi[n][0] <= v <= lo_hi[n][1] for n, v in result.params.items()
                   if n in lo_hi)


def test_tuned_file_feeds_the_build(tmp_path):
    out = tmp_path / "pid.toml"
    assert main(["tune", "scenarios/tune_nominal.toml", "--controller", "PID",
                 "--population", "5", "--generations", "1", "-o", str(out)]) == 0
    tuned = load_parameter_file(out)["PID"]
    assert set(tuned) == set(BOUNDS["PID"]) | {"u_max"}
    assert main(["build", "--only", "PID", "-o", str(tmp_path), "--params", str(out)]) == 0
    with ExtractedFmu(tmp_path / "PID.fmu") as fmu:
        inst = fmu.instantiate("tuned")
        assert inst.get(["Kp0"]) == [tuned["Kp0"]]
        inst.free()


def test_tuned_file_says_how_it_was_tuned(tmp_path, capsys):
    out = tmp_path / "pid.toml"
    assert main(["tune", "scenarios/tune_nominal.toml", "--controller", "PID",
                 "--population", "5", "--generations", "1", "--rms-limit", "0.5",
                 "--noise-weight", "2", "-o", str(out)]) == 0
    header = [line for line in out.read_text().splitlines() if line.startswith("#")]
    assert any("--population 5 --generations 1 --seed 1" in line for line in header)
    assert any("--noise-weight 2 --rms-limit 0.5 --start-from None" in line for line in header)
    printed = capsys.readouterr().out
    assert f"written: {out}: " in printed
    # the report gives each case's vibration and effort beside its cost
    [case] = [line for line in printed.splitlines()
              if line.startswith("tune_nominal/pid: cost ")]
    assert all(f" {word} " in case for word in ("overshoot", "settling", "recovery",
                                                  "twist peak", "twist RMS", "effort"))


def test_tune_refuses_scenarios_without_the_controller(tmp_path, capsys):
    assert main(["tune", "scenarios/id_step_22V.toml", "--controller", "PID",
                 "-o", str(tmp_path / "x.toml")]) == 2
    assert "id_step_22V.toml" in capsys.readouterr().err
    assert not (tmp_path / "x.toml").exists()


@pytest.mark.parametrize(("edit", "args", "message"), [
    (("[inputs]", "[parameters]\nplant.J2 = -1.0\n\n[inputs]"), [], "J2"),
    (None, ["--seed", "-1"], "seed -1: must be >= 0 (--seed)"),
    (None, ["--robust", "--vary", "controller.Kp0=0.5:2"], "tuning varies plant parameters"),
    (None, ["--robust", "--percentile", "150"], "the percentile within 0..100"),
    (None, ["--rms-limit", "-0.1"], "RMS limit -0.1: a finite number > 0"),
    (None, ["--robust", "--vary", "plant.J2=abs:-1e-5:1e-5"], "J2"),
])
def test_tune_refuses_bad_input_with_exit_2(tmp_path, capsys, edit, args, message):
    text = Path("scenarios/tune_nominal.toml").read_text()
    if edit:
        text = text.replace(*edit, 1)
    scenario = tmp_path / "case.toml"
    scenario.write_text(text)
    out = tmp_path / "tuned.toml"
    assert main(["tune", str(scenario), "--controller", "PID", "--population", "5",
                 "--generations", "1", "-o", str(out), *args]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_controller_overrides_of_the_run_are_kept_beneath_the_search():
    case = TuningCase(REF, 0.5, controller_params={"u_max": 12.0})
    result = tune("PID", [case], population=5, maxiter=1, seed=2)
    assert result.params["u_max"] == 12.0
    loop = ClosedLoop("PID", result.params)
    rows = simulate_loop(loop, REF, 0.5)
    assert np.max(np.abs(rows["e_a"])) <= 12.0


PLANTS = ({"K": 0.7 * 1.83e-3, "J2": 1.3 * 2.0e-5}, {"K": 1.3 * 1.83e-3, "J2": 0.7 * 2.0e-5},
          {"K": 1.83e-3, "J2": 2.0e-5})


def test_robust_cost_is_the_percentile_over_plants_of_each_plants_cost():
    case = TuningCase(REF, 1.0, disturbances=((0.6, -1e-3),))
    each = [case_cost("PID", PID_DEFAULTS, TuningCase(REF, 1.0, disturbances=((0.6, -1e-3),),
                                                      plant_params=plant))
            for plant in PLANTS]
    assert len(set(each)) == 3  # the plants differ
    assert robust_cost("PID", PID_DEFAULTS, [case], PLANTS) == max(each)
    assert robust_cost("PID", PID_DEFAULTS, [case], PLANTS, 50.0) == float(np.median(each))


@pytest.mark.slow
def test_robust_tuning_does_not_depend_on_the_number_of_workers():
    case = TuningCase(REF, 1.0, disturbances=((0.6, -1e-3),))
    one, two = (tune("PID", [case], population=5, maxiter=1, seed=2, plants=PLANTS[:2],
                     workers=workers) for workers in (1, 2))
    assert one.params == two.params and one.cost == two.cost
    assert one.evaluations == 10
    assert one.cost == pytest.approx(robust_cost("PID", one.params, [case], PLANTS[:2]))
    assert all(lo <= one.params[n] <= hi for n, (lo, hi) in BOUNDS["PID"].items())


def test_fuzzy_pid_started_from_a_pid_ends_no_worse_than_it():
    case = TuningCase(REF, 1.0, disturbances=((0.6, -1e-3),))
    pid = {n: PID_DEFAULTS[n] for n in BOUNDS["PID"]}
    pid_cost = case_cost("PID", pid, case)
    equivalent = {**pid, **PID_EQUIVALENT, "q_e": 0.3, "q_de": 0.01}
    assert case_cost("FuzzyPID", equivalent, case) == pid_cost  # scales 0: the PID itself
    result = tune("FuzzyPID", [case], population=5, maxiter=1, seed=4, start_points=[pid])
    assert result.cost <= pid_cost


def test_an_rms_limit_costs_100_per_percent_above_it_and_nothing_below():
    assert NoiseTerms(2.0).cost(0.3) == pytest.approx(0.6)
    assert NoiseTerms(2.0, limit=0.25).cost(0.2) == pytest.approx(0.4)
    assert NoiseTerms(2.0, limit=0.25).cost(0.3) == pytest.approx(0.6 + 100 * 0.05)


def _scalar_search(controller, cases, population, maxiter, seed, plants=None):
    """The same differential evolution with the scalar loop's cost of every trial, run whole
    (deferred updating, the population evaluated in one map: the search before batching)."""
    from scipy.optimize import differential_evolution
    from scipy.stats import qmc

    names = list(BOUNDS[controller])
    bounds = np.array([BOUNDS[controller][n] for n in names])

    def cost(vector):
        params = dict(zip(names, vector.tolist()))
        if plants is None:
            return sum(case_cost(controller, params, case) for case in cases)
        return robust_cost(controller, params, cases, plants)

    initial = bounds[:, 0] + qmc.LatinHypercube(d=len(names), seed=seed).random(population) * (
        bounds[:, 1] - bounds[:, 0])
    result = differential_evolution(cost, bounds, init=initial, maxiter=maxiter, seed=seed,
                                    tol=1e-10, polish=False, updating="deferred", workers=map)
    return dict(zip(names, result.x.tolist())), float(result.fun)


@pytest.mark.parametrize(("controller", "plants"), [
    ("PID", None), pytest.param("FuzzyPID", None, marks=pytest.mark.slow),
    pytest.param("PID", PLANTS[:2], marks=pytest.mark.slow)])
def test_the_batch_search_is_the_scalar_search(controller, plants):
    """Same seed, same result: every trial that could replace its parent runs whole, and
    each lane is the scalar loop."""
    cases = [TuningCase(REF, 0.8, disturbances=((0.5, -1e-3),))]
    batch = tune(controller, cases, population=8, maxiter=3, seed=5, plants=plants)
    params, cost = _scalar_search(controller, cases, 8, 3, 5, plants)
    assert batch.cost == cost
    assert {n: batch.params[n] for n in params} == params


def test_the_cost_floor_never_exceeds_the_cost_and_meets_it_at_the_end():
    noise = np.random.default_rng(3).normal(0.0, 0.15, 400)
    cases = [TuningCase(REF, 2.0, disturbances=((1.0, -1e-3),)),
             TuningCase(REF, 2.0, measurement_noise=noise, noise_start=0.8)]
    for case in cases:
        for params in (PID_DEFAULTS, {**PID_DEFAULTS, "Kp0": 0.3, "k_sync": 4.0}):
            rows = simulate_loop(ClosedLoop("PID", params), REF, case.stop_time, case.h,
                                 case.disturbances, case.measurement_noise)
            t, y = rows["time"], rows["omega2"]
            full = response_cost(case, t, y, NoiseTerms(1.0, limit=0.05))
            floors = [response_cost_floor(case, t[:k], y[:k, None], NoiseTerms(1.0, limit=0.05))
                      [0] for k in range(1, len(t) + 1, 37)]
            assert all(f <= full for f in floors)
            # with every row known it is the cost itself, a hair below
            last = response_cost_floor(case, t, y[:, None], NoiseTerms(1.0, limit=0.05))[0]
            assert last <= full
            assert last == pytest.approx(full, rel=1e-8)


def test_a_case_limit_costs_100_per_unit_above_it_and_the_floor_keeps_below():
    """A limit adds 100 x the excess of the metric over it (metrics computed here), nothing
    below it; the cost floor with limits stays below the cost and meets it at the end."""
    from flexjoint.scenarios.metrics import response_metrics

    base = TuningCase(REF, 2.0, disturbances=((1.0, -1e-3),))
    params = {**PID_DEFAULTS, "Kp0": 1.2}  # overshoots by some 19 %, settles late
    rows = simulate_loop(ClosedLoop("PID", params), REF, base.stop_time, base.h,
                         base.disturbances)
    t, y = rows["time"], rows["omega2"]
    m = response_metrics(t, y, REF, disturbance=1.0)
    limits = (("settling_time_s", 0.1), ("overshoot_pct", 50.0),
              ("max_deviation_pct", m["max_deviation_pct"] / 2))
    held = TuningCase(REF, 2.0, disturbances=((1.0, -1e-3),), limits=limits)
    excess = (m["settling_time_s"] - 0.1) + m["max_deviation_pct"] / 2
    assert m["settling_time_s"] > 0.1 and m["overshoot_pct"] < 50.0
    assert response_cost(held, t, y) == pytest.approx(response_cost(base, t, y) + 100 * excess,
                                                      rel=1e-12)
    full = response_cost(held, t, y)
    floors = [response_cost_floor(held, t[:k], y[:k, None])[0] for k in range(1, len(t), 23)]
    assert all(f <= full for f in floors)
    assert response_cost_floor(held, t, y[:, None])[0] == pytest.approx(full, rel=1e-8)


def test_hold_requirements_reads_the_metric_maxima_and_refuses_what_it_cannot_hold(tmp_path):
    from flexjoint.errors import UserError
    from flexjoint.scenarios.schema import load_scenario
    from flexjoint.studies.tuning_cases import tuning_cases

    text = Path("scenarios/tune_nominal.toml").read_text().split("[[requirements]]")[0]
    held = tmp_path / "held.toml"
    held.write_text(text + '\n[[requirements]]\nmetric = "overshoot_pct"\nmax = 1.0\n'
                    '\n[[requirements]]\nmetric = "settling_time_s"\nmax = 300.0\n'
                    'unit = "ms"\n\n[[requirements]]\nsignal = "plant.e_a"\nmin = -24.0\n'
                    'max = 24.0\nunit = "V"\n')
    cases = tuning_cases(load_scenario(held), "PID", hold_requirements=True)
    assert cases[0].limits == (("overshoot_pct", 1.0), ("settling_time_s", pytest.approx(0.3)))
    assert tuning_cases(load_scenario(held), "PID")[0].limits == ()
    low = tmp_path / "low.toml"
    low.write_text(text + '\n[[requirements]]\nmetric = "settling_time_s"\nmin = 0.1\n')
    with pytest.raises(UserError, match=r"low.toml: requirements\[1\].*holds a metric to a max"):
        tuning_cases(load_scenario(low), "PID", hold_requirements=True)


# --- the rig (scenarios/fig10_rig*.toml): the controller sees the encoders' estimates -----

RIG = Path("scenarios/fig10_rig.toml")
RIG_DISTURBANCE = Path("scenarios/fig10_rig_disturbance.toml")


def _rig_case(path: Path, controller: str, stop: float):
    import dataclasses

    from flexjoint.scenarios.schema import load_scenario
    from flexjoint.studies.tuning_cases import tuning_cases

    [case] = tuning_cases(load_scenario(path), controller)
    return dataclasses.replace(case, stop_time=stop)


def test_a_rig_run_is_a_tuning_case_with_its_encoders():
    """The rig's runs give the encoders of the scenario (encoder I on joint I's speed, II on
    joint II's); the loop's runs none."""
    from flexjoint.scenarios.schema import load_scenario
    from flexjoint.studies.tuning_cases import tuning_cases

    case = _rig_case(RIG, "PID", 10.0)
    assert case.sensing == {
        "omega1": {"counts_per_rev": 4000.0, "gear_ratio": 19.0, "smoothing": 4.0,
                   "offset": 0.6369616873214543},
        "omega2": {"counts_per_rev": 4000.0, "gear_ratio": 1.0, "smoothing": 4.0,
                   "offset": 0.2697867137638703}}
    assert tuning_cases(load_scenario("scenarios/tune_nominal.toml"), "PID")[0].sensing is None


@pytest.mark.parametrize(("edit", "message"), [
    (('enc2.theta = "plant.theta2"', 'enc2.theta = "plant.theta1"'),
     "connections: enc1.theta = plant.theta1, enc2.theta = plant.theta1, "),
    (('enc2 = "EncoderSpeed"\ncontroller = "FuzzyPID"',
      'controller = "FuzzyPID"\nenc2 = "EncoderSpeed"'),
     ("fmus: enc1, controller, enc2, plant (tuning steps the encoders, the controller, then "
      "the plant)")),
    (("enc2.smoothing = 4.0", "enc2.smoothing = 2.5"),
     "parameters.enc2.smoothing = 2.5 must be a whole number"),
])
def test_tune_refuses_a_rig_it_does_not_model_with_exit_2(tmp_path, capsys, edit, message):
    text = RIG.read_text()
    assert edit[0] in text
    scenario = tmp_path / "rig.toml"
    scenario.write_text(text.replace(*edit, 1))
    out = tmp_path / "tuned.toml"
    assert main(["tune", str(scenario), "--controller", "PID", "--population", "5",
                 "--generations", "1", "-o", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_the_scalar_loop_with_encoders_is_the_rig_fmus_through_the_master(fmu_dir):
    """simulate_loop with a rig case's encoders against the EncoderSpeed, PID and plant FMUs
    of scenarios/fig10_rig_disturbance.toml (its load step) in the master's gauss-seidel
    run: the same speeds and commands."""
    import dataclasses

    from flexjoint.cosim.master import Master
    from flexjoint.scenarios.runner import experiment_for, prepare

    scenario, infos = prepare([RIG_DISTURBANCE], fmu_dir)[0]
    run = next(r for r in scenario.runs if r.name == "pid")
    experiment = dataclasses.replace(experiment_for(scenario, run, infos[run.name]),
                                     stop_time=3.0,
                                     record=["plant.omega1", "plant.omega2", "plant.e_a"])
    with Master() as master:
        theirs = master.simulate(experiment)
    case = _rig_case(RIG_DISTURBANCE, "PID", 3.0)
    ours = simulate_loop(ClosedLoop("PID", PID_DEFAULTS, case.plant_params), case.omega_ref,
                         case.stop_time, case.h, case.disturbances, None, case.sensing)
    assert np.max(np.abs(ours["omega1"] - theirs["plant.omega1"])) <= 1e-12
    assert np.max(np.abs(ours["omega2"] - theirs["plant.omega2"])) <= 1e-12
    assert np.max(np.abs(ours["e_a"][:-1] - theirs["plant.e_a"][1:])) <= 1e-12
    true_speeds = simulate_loop(ClosedLoop("PID", PID_DEFAULTS, case.plant_params),
                                case.omega_ref, case.stop_time, case.h, case.disturbances)
    assert np.max(np.abs(true_speeds["omega2"] - ours["omega2"])) > 1e-3  # the encoders count


@pytest.mark.parametrize(("controller", "plants"), [
    ("PID", None), ("PID", PLANTS[:2]), ("FuzzyPID", None)])
def test_the_batch_cost_of_a_rig_case_is_case_cost(controller, plants):
    """A few candidates on the rig with its load step: PopulationCosts (the batch engine's
    lanes with the case's encoders) charges what case_cost and robust_cost charge."""
    from scipy.stats import qmc

    from flexjoint.studies.batch_tuning import PopulationCosts

    cases = [_rig_case(RIG_DISTURBANCE, controller, 3.0)]
    names = list(BOUNDS[controller])
    bounds = np.array([BOUNDS[controller][n] for n in names])
    vectors = bounds[:, 0] + qmc.LatinHypercube(d=len(names), seed=4).random(5) * (
        bounds[:, 1] - bounds[:, 0])
    batch = PopulationCosts(controller, names, cases, plants)(vectors)
    for vector, cost in zip(vectors, batch, strict=True):
        params = dict(zip(names, vector.tolist()))
        expected = (case_cost(controller, params, cases[0]) if plants is None
                    else robust_cost(controller, params, cases, plants))
        assert cost == expected


def test_the_batch_search_on_the_rig_is_the_scalar_search():
    """The search with trials stopped early, on a rig case: the scalar loop's search."""
    cases = [_rig_case(RIG_DISTURBANCE, "PID", 2.6)]
    batch = tune("PID", cases, population=8, maxiter=3, seed=5)
    params, cost = _scalar_search("PID", cases, 8, 3, 5)
    assert batch.cost == cost
    assert {n: batch.params[n] for n in params} == params


def test_flexjoint_tune_on_the_rig(tmp_path, capsys):
    """The issue's command: the tuned PID's cost is its cost on the rig (encoders in the
    loop), not on the loop with the true speeds."""
    import dataclasses

    out = tmp_path / "rig_pid.toml"
    assert main(["tune", str(RIG), "--controller", "PID", "--population", "6",
                 "--generations", "2", "--workers", "1", "-o", str(out)]) == 0
    tuned = load_parameter_file(out)["PID"]
    case = _rig_case(RIG, "PID", 10.0)
    [line] = [line for line in capsys.readouterr().out.splitlines()
              if line.startswith("fig10_rig/pid: cost ")]
    cost = case_cost("PID", tuned, case)
    assert line.startswith(f"fig10_rig/pid: cost {cost:.4f} at its own plant;")
    assert f"{cost:.4f}" != f"{case_cost('PID', tuned, dataclasses.replace(case, sensing=None)):.4f}"


HELD = (("settling_time_s", 0.15), ("overshoot_pct", 0.5))


def test_robust_tuning_holds_the_limits_at_the_nominal_plant_only():
    """With limits, the percentile is over the nominal plant and the sampled ones of the
    costs without limits, and the nominal plant's penalty is added (computed here from
    the metrics of its run)."""
    from flexjoint.scenarios.metrics import response_metrics

    free = TuningCase(REF, 1.0, disturbances=((0.6, -1e-3),))
    held = TuningCase(REF, 1.0, disturbances=((0.6, -1e-3),), limits=HELD)
    params = {**PID_DEFAULTS, "Kp0": 1.2}
    each = [case_cost("PID", params, TuningCase(REF, 1.0, disturbances=((0.6, -1e-3),),
                                                plant_params=plant))
            for plant in ({}, *PLANTS[:2])]
    rows = simulate_loop(ClosedLoop("PID", {**params, "u_max": 24.0}), REF, 1.0, H,
                         ((0.6, -1e-3),))
    m = response_metrics(rows["time"], rows["omega2"], REF, disturbance=0.6)
    penalty = 100 * (max(0.0, m["settling_time_s"] - 0.15) + max(0.0, m["overshoot_pct"] - 0.5))
    assert penalty > 0
    assert robust_cost("PID", params, [held], PLANTS[:2]) == pytest.approx(max(each) + penalty,
                                                                           rel=1e-12)
    assert robust_cost("PID", params, [free], PLANTS[:2]) == max(each[1:])


@pytest.mark.parametrize("controller", ["PID", pytest.param("FuzzyPID",
                                                            marks=pytest.mark.slow)])
def test_the_batch_cost_and_search_with_held_limits_are_the_scalar_ones(controller):
    from scipy.stats import qmc

    from flexjoint.studies.batch_tuning import PopulationCosts

    cases = [TuningCase(REF, 1.0, disturbances=((0.6, -1e-3),), limits=HELD)]
    names = list(BOUNDS[controller])
    bounds = np.array([BOUNDS[controller][n] for n in names])
    vectors = bounds[:, 0] + qmc.LatinHypercube(d=len(names), seed=4).random(5) * (
        bounds[:, 1] - bounds[:, 0])
    batch = PopulationCosts(controller, names, cases, PLANTS[:2])(vectors)
    for vector, cost in zip(vectors, batch, strict=True):
        assert cost == robust_cost(controller, dict(zip(names, vector.tolist())), cases,
                                   PLANTS[:2])
    searched = tune(controller, cases, population=8, maxiter=3, seed=5, plants=PLANTS[:2])
    params, cost = _scalar_search(controller, cases, 8, 3, 5, PLANTS[:2])
    assert searched.cost == cost
    assert {n: searched.params[n] for n in params} == params


UNGUARDED_TUNING = '''
import sys
import flexjoint
from flexjoint.errors import UserError

try:
    flexjoint.tune_controller([sys.argv[1]], "PID", population=5, generations=1, workers=2)
except UserError as error:
    print("refused:", error)
'''


@pytest.mark.slow
def test_a_tuning_script_without_the_main_guard_stops_with_the_reason(tmp_path):
    """Spawned workers import the script anew and die starting their own pool: the tuner
    stops with a message naming the guard instead of starting workers for ever."""
    import os
    import subprocess
    import sys

    script = tmp_path / "unguarded.py"
    script.write_text(UNGUARDED_TUNING)
    scenario = tmp_path / "short.toml"
    scenario.write_text(Path("scenarios/tune_nominal.toml").read_text()
                        .replace("stop_time = 3.0", "stop_time = 0.5")
                        .replace("time = 2.0", "time = 0.3"))
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run([sys.executable, str(script), str(scenario)], capture_output=True,
                          text=True, timeout=120, check=False,
                          env={**os.environ, "PYTHONPATH": str(root)})
    assert "refused: a worker process of the tuner died" in done.stdout, done.stderr[-2000:]
    assert 'if __name__ == "__main__":' in done.stdout


def test_the_robust_parameter_file_is_the_worst_case_tuning_it_states():
    """controller_src/robust.toml: each controller's worst-case cost over the 33 plants
    (nominal and 32 sampled, K and J2 within +-30 %, seed 1) on the three tuning scenarios,
    requirements held, is the one its header states (the fuzzy PID within the PID's worst
    RMS deviation, 0.494 %), and the fuzzy PID's worst case is the lower."""
    from flexjoint.cli.ranges import parse_vary
    from flexjoint.scenarios.schema import load_scenario
    from flexjoint.studies.batch_tuning import PopulationCosts
    from flexjoint.studies.tuning_cases import robust_plants, tuning_cases

    root = Path(__file__).resolve().parents[1]
    sets = load_parameter_file(root / "controller_src" / "robust.toml")
    paths = [root / "scenarios" / f"tune_{name}.toml" for name in ("nominal", "noise", "rig")]
    variations = [parse_vary("plant.K=0.7:1.3"), parse_vary("plant.J2=0.7:1.3")]
    stated = {"PID": (12.7253, None), "FuzzyPID": (10.4415, 0.494)}
    costs = {}
    for controller, (cost, limit) in stated.items():
        cases = [case for path in paths
                 for case in tuning_cases(load_scenario(path), controller, True)]
        plants = robust_plants(variations, cases, 32, 1)
        names = tuple(BOUNDS[controller])
        population = PopulationCosts(controller, names, cases, plants,
                                     noise=NoiseTerms(limit=limit))
        [costs[controller]] = population([np.array([sets[controller][n] for n in names])])
        assert costs[controller] == pytest.approx(cost, abs=5e-5), controller
    assert costs["FuzzyPID"] < 0.85 * costs["PID"]


def _mixed_cases(controller: str) -> list:
    """Cases of one step run as one batch (a load step; noise, longer) and a rig case, its
    encoders in the loop, run as another, listed between them."""
    noise = np.random.default_rng(11).normal(0.0, 0.2, 240)
    return [TuningCase(REF, 0.8, disturbances=((0.5, -1e-3),)),
            _rig_case(RIG, controller, 0.7),
            TuningCase(REF, 1.2, measurement_noise=noise, noise_start=0.6)]


@pytest.mark.parametrize(("controller", "plants"), [
    ("PID", None), ("PID", PLANTS[:2]), ("FuzzyPID", None)])
def test_cases_batched_together_cost_what_each_costs_alone(controller, plants):
    """The cases with the same step and sensing share one batch (their lanes side by side,
    each with its own stop, load steps and noise): every candidate costs, to the bit, the
    sum of case_cost over the cases in their order (robust: robust_cost)."""
    from scipy.stats import qmc

    from flexjoint.studies.batch_tuning import PopulationCosts

    cases = _mixed_cases(controller)
    names = list(BOUNDS[controller])
    bounds = np.array([BOUNDS[controller][n] for n in names])
    vectors = bounds[:, 0] + qmc.LatinHypercube(d=len(names), seed=6).random(5) * (
        bounds[:, 1] - bounds[:, 0])
    costs = PopulationCosts(controller, names, cases, plants)
    assert costs._groups == [(0, 2), (1,)]
    for vector, cost in zip(vectors, costs(vectors), strict=True):
        params = dict(zip(names, vector.tolist()))
        expected = (sum(case_cost(controller, params, case) for case in cases)
                    if plants is None else robust_cost(controller, params, cases, plants))
        assert cost == expected


def test_the_batch_search_over_cases_batched_together_is_the_scalar_search():
    """Trials stopped early while several cases run as one batch (a case's lanes stop at
    its end, its cost then known whole): the scalar loop's search, to the bit."""
    cases = _mixed_cases("PID")
    batch = tune("PID", cases, population=8, maxiter=3, seed=5)
    params, cost = _scalar_search("PID", cases, 8, 3, 5)
    assert batch.cost == cost
    assert {n: batch.params[n] for n in params} == params
