"""The plant's range of validity (docs/model.md): inside it exact, beyond it refused.

Property tests draw parameter sets log-uniformly, each drawn parameter from 1e-9 to 1e9 times
its default, one to five of them at once, and check every set is either refused (by
``validate``, the check the FMUs and every tool run) or equal to an independent
extended-precision reference to 1e-6 relative (:mod:`plant_reference`): the linear plant
(``f1 = f2 = 0``) against ``mpmath.expm`` of the augmented matrix, the plant with stick-slip
friction against an event-driven ``solve_ivp``.  For the plant core and for the plant inside
the loop FMU.  Each set has a seed of its own, printed with any failure; the base seed is
``FLEXJOINT_RANGE_SEED`` (default below).  The fast tests draw a few dozen sets, the slow
ones thousands (the core's over the machine's cores, the same sets in the same order); both
print what they drew, refused and the largest error (``pytest -s``).
"""

from __future__ import annotations

import functools
import math
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
from flexjoint.fmu.controller.variables import FUZZY_DEFAULTS
from flexjoint.fmu.plant.core import PlantIntegrator, build_model
from flexjoint.fmu.plant.parameters import (
    DEFAULTS,
    MAX_SPRING_FREQUENCY,
    joint_one_inertia,
    validate,
)
from fmpy.fmi1 import FMICallException
from plant_reference import (
    friction_reference,
    linear_reference,
    log_uniform_set,
    parameters,
    relative_errors,
    stick_slip_inputs,
    voltage_step,
)

from flexjoint.cosim.fmi_host import ExtractedFmu
from flexjoint.fmu.loop.closed_loop import ClosedLoop

SEED = int(os.environ.get("FLEXJOINT_RANGE_SEED", "20261215"))
H = 0.005
STEPS = 200  # 1 s at 5 ms, from rest
FRICTION_STEPS = 120  # 0.6 s at 5 ms: breakaway, sticking, reversal
TOLERANCE = 1e-6
LINEAR = [name for name in DEFAULTS if name not in ("f1", "f2")]
STATES = ["theta1", "omega1", "theta2", "omega2", "i_d"]
REF = math.radians(2000.0)


def draw(kind: int, index: int, names: list[str], decades: float, most: int = 5
         ) -> tuple[dict[str, float], str]:
    """Set ``index`` of a property test: the drawn overrides and the seed that makes it."""
    seed = [SEED, kind, index]
    rng = np.random.default_rng(seed)
    return log_uniform_set(rng, names, most, decades), f"seed {seed}"


def core_run(p: dict[str, float], e_a: list[float], tau_d2: list[float]) -> np.ndarray:
    """The plant core from rest, one step of H per input."""
    plant = PlantIntegrator(build_model(p))
    rows = []
    for u, tau in zip(e_a, tau_d2):
        assert plant.step(u, tau, H), plant.discarded
        rows.append(plant.state_list())
    return np.array(rows)


class Tally:
    """What a property test drew, refused, and the largest relative error of the rest."""

    def __init__(self, name: str) -> None:
        self.name, self.drawn, self.refused, self.worst = name, 0, 0, 0.0

    def add(self, error: float | None) -> None:
        self.drawn += 1
        if error is None:
            self.refused += 1
        else:
            self.worst = max(self.worst, error)

    def report(self) -> None:
        print(f"\n{self.name}: base seed {SEED}, {self.drawn} sets drawn, {self.refused} "
              f"refused, largest relative error of the rest {self.worst:.2e}")


def discarded(call) -> None:
    """The FMI call returns fmi2Discard."""
    with pytest.raises(FMICallException) as refused:
        call()
    assert refused.value.status == 2


def check_refusal(problems: list[str], over: dict[str, float], label: str) -> None:
    """A refused set is refused for a parameter it changed, with the bound it must meet."""
    assert problems, label
    named = problems[0].split(" ", 1)[0]
    assert named in over, (label, over, problems)
    assert "must be" in problems[0] or "outside" in problems[0], (label, problems)


# --- the plant core ------------------------------------------------------------------------

def linear_core_set(kind: int, index: int) -> float | None:
    """Set ``index`` of the linear core's property: None when refused (for a parameter it
    changed), else its largest relative error (asserted within the tolerance)."""
    over, label = draw(kind, index, LINEAR, 9.0)
    p = parameters({**over, "f1": 0.0, "f2": 0.0})
    problems = validate(p)
    if problems:
        check_refusal(problems, over, label)
        return None
    e_a, tau = voltage_step(STEPS, 22.0)
    errors = relative_errors(core_run(p, e_a, tau), linear_reference(p, e_a, tau, H), p, e_a)
    assert np.max(errors) <= TOLERANCE, (label, over, dict(zip(STATES, errors)))
    return float(np.max(errors))


def linear_core_property(kind: int, count: int, name: str) -> None:
    tally = Tally(name)
    for error in each_set(linear_core_set, kind, count):
        tally.add(error)
    tally.report()
    assert tally.refused < tally.drawn  # the draws reach inside the range too


def each_set(check, kind: int, count: int) -> list[float | None]:
    """``check(kind, index)`` for the ``count`` sets, in order: in this process for a few,
    else over the machine's cores (the sets are independent; a failing set's assertion
    comes back as raised in it)."""
    workers = os.cpu_count() or 1
    if count < 50 or workers < 2:
        return [check(kind, index) for index in range(count)]
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=context) as pool:
        return list(pool.map(functools.partial(check, kind), range(count),
                             chunksize=max(1, count // (8 * workers))))


def test_linear_core_is_exact_or_refused():
    """36 sets: 22 V from rest for 1 s at 5 ms, against mpmath.expm of the augmented matrix."""
    linear_core_property(1, 36, "linear core")


@pytest.mark.slow
def test_linear_core_is_exact_or_refused_thousands():
    linear_core_property(2, 3000, "linear core (slow)")


def friction_core_set(decades: float, kind: int, index: int) -> float | None:
    """Set ``index`` of the stick-slip core's property (parameters within ``decades`` of
    their defaults): None when refused, else its largest relative error (asserted within
    the tolerance, after at least two mode changes)."""
    over, label = draw(kind, index, list(DEFAULTS), decades, most=4)
    p = parameters(over)
    problems = validate(p)
    if problems:
        check_refusal(problems, over, label)
        return None
    e_a, tau = stick_slip_inputs(p, FRICTION_STEPS)
    reference, events = friction_reference(p, e_a, tau, H)
    assert events >= 2, (label, over, events)  # it did stick and slip
    errors = relative_errors(core_run(p, e_a, tau), reference, p, e_a)
    assert np.max(errors) <= TOLERANCE, (label, over, dict(zip(STATES, errors)))
    return float(np.max(errors))


def friction_core_property(kind: int, count: int, name: str, decades: float) -> None:
    tally = Tally(name)
    for error in each_set(functools.partial(friction_core_set, decades), kind, count):
        tally.add(error)
    tally.report()


def test_stick_slip_core_matches_the_event_driven_reference():
    """3 sets, parameters within 1e-2..1e2 of their defaults, f1 and f2 among them."""
    friction_core_property(3, 3, "stick-slip core", 2.0)


@pytest.mark.slow
def test_stick_slip_core_matches_the_event_driven_reference_many():
    friction_core_property(4, 100, "stick-slip core (slow)", 3.0)


def test_long_steps_with_friction_are_cut_into_swings():
    """Steps of 0.25 s and 1 s (longer than an eighth of the spring's period, 0.64 s, and
    than a whole one): the same as the event-driven reference, though a guard can dip below
    zero and come back within such a step."""
    p = parameters()
    for h, duration in ((0.25, 1.5), (1.0, 3.0)):
        steps = round(duration / h)
        e_a, tau = stick_slip_inputs(p, steps)
        reference, events = friction_reference(p, e_a, tau, h, rtol=1e-10)  # the defaults'
        # stiffness is mild: 1e-10 holds the reference to 1e-9
        plant = PlantIntegrator(build_model(p))
        rows = []
        for u, t in zip(e_a, tau):
            assert plant.step(u, t, h), plant.discarded
            rows.append(plant.state_list())
        errors = relative_errors(np.array(rows), reference, p, e_a)
        assert events >= 2
        assert np.max(errors) <= TOLERANCE, (h, dict(zip(STATES, errors)))


def test_the_spring_bound_is_sharp():
    """Just inside the bound on the spring's frequency: exact; just beyond it: refused."""
    inertia = 1.0 / joint_one_inertia(parameters()) + 1.0 / DEFAULTS["J2"].value
    edge = MAX_SPRING_FREQUENCY**2 / inertia  # K at the bound, with the default inertias
    assert validate({"K": 1.01 * edge})
    assert f"must be at most {edge:.3g} N.m/rad" in validate({"K": 1.01 * edge})[0]
    p = parameters({"K": 0.99 * edge, "f1": 0.0, "f2": 0.0})
    assert validate(p) == []
    e_a, tau = voltage_step(STEPS, 22.0)
    errors = relative_errors(core_run(p, e_a, tau), linear_reference(p, e_a, tau, H), p, e_a)
    assert np.max(errors) <= TOLERANCE, dict(zip(STATES, errors))


def test_at_the_spring_bound_the_speeds_hold_over_1e4_radians():
    """The drift the bound on the spring allows (docs/model.md): from angles of 1e4 rad,
    which float64 resolves to 2e-12 rad, the speeds stay within 1e-6 of the exact solution
    (a rigid turn of both joints changes nothing else in it)."""
    inertia = 1.0 / joint_one_inertia(parameters()) + 1.0 / DEFAULTS["J2"].value
    p = parameters({"K": MAX_SPRING_FREQUENCY**2 / inertia, "f1": 0.0, "f2": 0.0})
    e_a, tau = voltage_step(STEPS, 22.0)
    plant = PlantIntegrator(build_model(p))
    plant.load_state([1e4, 0.0, 1e4, 0.0, 0.0])
    rows = []
    for u, t in zip(e_a, tau):
        assert plant.step(u, t, H)
        rows.append(plant.state_list())
    turned = np.array(rows) - np.array([1e4, 0.0, 1e4, 0.0, 0.0])
    errors = relative_errors(turned, linear_reference(p, e_a, tau, H), p, e_a)
    assert max(errors[1], errors[3]) <= TOLERANCE, dict(zip(STATES, errors))


def test_a_fast_mode_settled_within_the_step_is_exact():
    """The electrical pole at 2e30 1/s, and just inside the bound on the fastest rate
    (1e100 1/s), against a 5 ms step: to 1e-13."""
    for ell in (1e-30, 2.32e-100 * 1.01):
        p = parameters({"L": ell, "f1": 0.0, "f2": 0.0})
        assert validate(p) == []
        e_a, tau = voltage_step(40, 22.0)
        errors = relative_errors(core_run(p, e_a, tau), linear_reference(p, e_a, tau, H),
                                 p, e_a)
        assert np.max(errors) <= 1e-13, (ell, dict(zip(STATES, errors)))


# --- the plant FMU: a spring far too stiff, an inductance far too small --------------------

@pytest.mark.parametrize(("overrides", "refused"), [
    ({"K": 1e30}, "K = 1e+30 must be at most 1.92e+05 N.m/rad"),
    ({"L": 1e-30}, None),
    ({"L": 0.24e-3 * 1e-12}, None),
    ({"K": 0.00183 * 1e12}, "K = 1830000000.0 must be at most 1.92e+05 N.m/rad"),
], ids=["K=1e30", "L=1e-30", "L=1e-12*default", "K=1e12*default"])
def test_extreme_stiffness_and_inductance_through_the_plant_fmu(fmu_dir, overrides, refused):
    """Linear plant, 22 V from rest for 1 s at 5 ms: refused at initialization, every step
    discarded, or equal to the 60-digit solution; never a wrong value with fmi2OK."""
    p = parameters({**overrides, "f1": 0.0, "f2": 0.0})
    with ExtractedFmu(fmu_dir / "FlexibleJointPlant.fmu") as fmu:
        inst = fmu.instantiate("plant")
        inst.initialize(start_values={**overrides, "f1": 0.0, "f2": 0.0, "e_a": 22.0})
        if refused:
            assert any(f"impossible parameters: {refused}" in e for e in inst.errors())
            for _ in range(3):
                discarded(lambda: inst.do_step(H))
            assert inst.get(STATES) == [0.0] * 5
        else:
            rows = []
            for _ in range(STEPS):
                inst.do_step(H)
                rows.append(inst.get(STATES))
            assert inst.errors() == []
            e_a, tau = voltage_step(STEPS, 22.0)
            errors = relative_errors(np.array(rows), linear_reference(p, e_a, tau, H), p, e_a)
            assert np.max(errors) <= 1e-12, dict(zip(STATES, errors))
        inst.free()


# --- the plant inside the loop FMU ----------------------------------------------------------

def loop_run(fmu: ExtractedFmu, name: str, over: dict[str, float], steps: int
             ) -> tuple[list[str], np.ndarray | None, list[float]]:
    """The loop FMU with the plant's ``over``: its errors, plant outputs and commands."""
    inst = fmu.instantiate(name)
    inst.initialize(start_values={**over, "omega_ref": REF})
    problems = inst.errors()
    rows, commands = [], []
    if not problems:
        for _ in range(steps):
            inst.do_step(H)
            rows.append(inst.get(STATES))
            commands.append(inst.get(["e_a"])[0])  # held over the step just taken
        problems = inst.errors()
    else:
        discarded(lambda: inst.do_step(H))
    inst.free()
    return problems, (np.array(rows) if rows else None), commands


def loop_property(fmu_dir, kind: int, count: int, name: str, friction: bool,
                  decades: float) -> None:
    tally = Tally(name)
    names = list(DEFAULTS) if friction else LINEAR
    with ExtractedFmu(fmu_dir / "FlexibleJointLoop.fmu") as fmu:
        for index in range(count):
            over, label = draw(kind, index, names, decades, most=4 if friction else 5)
            if not friction:
                over = {**over, "f1": 0.0, "f2": 0.0}
            p = parameters(over)
            expected = validate(p)
            steps = FRICTION_STEPS if friction else STEPS
            logged, rows, commands = loop_run(fmu, f"set{index}", over, steps)
            if expected:
                check_refusal(expected, over, label)
                assert any(f"impossible parameters: {expected[0]}" in e for e in logged), \
                    (label, logged)
                tally.add(None)
                continue
            assert logged == [], (label, over, logged)
            tau = [0.0] * steps
            if friction:
                reference, _ = friction_reference(p, commands, tau, H)
            else:
                reference = linear_reference(p, commands, tau, H)
            errors = relative_errors(rows, reference, p, commands)
            assert np.max(errors) <= TOLERANCE, (label, over, dict(zip(STATES, errors)))
            tally.add(float(np.max(errors)))
    tally.report()


def test_the_loop_fmus_plant_is_exact_or_refused(fmu_dir):
    """12 linear sets (1e-9..1e9) and one with friction (1e-2..1e2), under the fuzzy PID."""
    loop_property(fmu_dir, 5, 12, "loop FMU, linear", False, 9.0)
    loop_property(fmu_dir, 6, 1, "loop FMU, stick-slip", True, 2.0)


@pytest.mark.slow
def test_the_loop_fmus_plant_is_exact_or_refused_many(fmu_dir):
    loop_property(fmu_dir, 7, 500, "loop FMU, linear (slow)", False, 9.0)
    loop_property(fmu_dir, 8, 10, "loop FMU, stick-slip (slow)", True, 2.0)


# --- a step that cannot be taken is discarded, the state kept --------------------------------

def test_a_step_whose_result_overflows_is_discarded_and_the_state_kept():
    plant = PlantIntegrator(build_model())
    for _ in range(10):
        assert plant.step(22.0, 0.0, H)
    before = plant.state_list()
    assert not plant.step(1e308, 0.0, 100.0)
    assert plant.state_list() == before
    assert "not finite within a step of 100.0 s: e_a = 1e+308 V" in plant.discarded
    assert plant.step(22.0, 0.0, H)  # and goes on from where it was
    assert plant.state_list()[1] > before[1]


def test_the_loop_core_discards_with_its_plant():
    loop = ClosedLoop("FuzzyPID", dict(FUZZY_DEFAULTS))
    for _ in range(10):
        assert loop.step(REF, 0.0, H) is not None
    plant, state = loop.plant.state_list(), loop.state
    assert loop.step(REF, 1e308, H) is None
    assert loop.plant.state_list() == plant and loop.state == state


def test_a_friction_step_longer_than_a_million_swings_is_discarded():
    """At the spring's bound (1e5 rad/s) a piece is 63 us: a step of 100 s would be 1.6e6."""
    inertia = 1.0 / joint_one_inertia(parameters()) + 1.0 / DEFAULTS["J2"].value
    plant = PlantIntegrator(build_model({"K": 0.99 * MAX_SPRING_FREQUENCY**2 / inertia}))
    assert 60.0 < plant.max_step < 70.0
    assert not plant.step(22.0, 0.0, 100.0)
    assert "is longer than" in plant.discarded and plant.state_list() == [0.0] * 5
