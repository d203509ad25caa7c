"""The encoder FMU EncoderSpeed: a hand-computed count sequence, and flexjoint experiment's record.

The FMU's output after ``fmi2DoStep(t_k, h)`` is the estimate from the counts up to ``t_k``
(the formula of docs/fmus.md, no further step of delay); ``flexjoint experiment``'s speed
columns are what two of these FMUs give on the same plant run.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from flexjoint.cli.main import main
from flexjoint.cosim.fmi_host import ExtractedFmu
from flexjoint.identification.records import read_record
from flexjoint.identification.rig_test import (
    RigTest,
    encoder_offsets,
    run_plant_fmu,
    run_rig_test,
    voltage_profile,
)

H = 0.005


@pytest.fixture(scope="module")
def encoder_fmu(fmu_dir: Path):
    """The EncoderSpeed FMU, extracted once for the module."""
    with ExtractedFmu(fmu_dir / "EncoderSpeed.fmu") as fmu:
        yield fmu


def drive(fmu: ExtractedFmu, angles: list[float], parameters: dict[str, float],
          step: float = H) -> list[float]:
    """The FMU's output after initialization, then after each ``doStep`` on each angle."""
    inst = fmu.instantiate("encoder")
    try:
        inst.initialize(start_values={**parameters, "theta": angles[0]})
        out = inst.get(["omega"])
        for theta in angles:
            inst.set({"theta": theta})
            inst.do_step(step)
            out += inst.get(["omega"])
        assert inst.errors() == []
    finally:
        inst.free()
    return out


def test_the_fmu_gives_a_hand_computed_count_sequence_exactly(encoder_fmu):
    """Encoder I of the rig (19:1, 4000 counts), smoothing 3, offset 0.25.  Each angle lies
    half a count inside the count written beside it, so the floor is unambiguous."""
    cpr, gear, offset = 4000.0, 19.0, 0.25
    q = 2 * math.pi / (cpr * gear)  # joint angle of one count
    counts = [0, 3, 7, 7, 12, 10, 25, 25, -4]
    angles = [(c + 0.5 - offset) * q for c in counts]
    out = drive(encoder_fmu, angles, {"counts_per_rev": cpr, "gear_ratio": gear,
                                      "smoothing": 3.0, "offset": offset})
    # count differences 3, 4, 0, 5, -2, 15, 0, -29; the mean of the last three, fewer at first
    speeds = [(b - a) * q / H for a, b in itertools.pairwise(counts)]
    means = [0.0] + [_mean_oldest_first(speeds[max(0, k - 3):k]) for k in range(1, 9)]
    assert out == [0.0, *means]  # initialization, then one sample per step: no further delay
    in_counts = [0, 3, 7 / 2, 7 / 3, 9 / 3, 3 / 3, 18 / 3, 13 / 3, -14 / 3]
    assert out[1:] == pytest.approx([c * q / H for c in in_counts], rel=1e-14, abs=1e-14)


def _mean_oldest_first(values: list[float]) -> float:
    total = 0.0
    for value in values:
        total += value
    return total / len(values)


def test_a_step_of_another_size_divides_by_the_step_that_ended_at_the_sample(encoder_fmu):
    """The speed of a sample is its count difference over the step just taken."""
    q = 2 * math.pi / 4000
    inst = encoder_fmu.instantiate("steps")
    inst.initialize(start_values={"smoothing": 1.0, "theta": 0.5 * q})
    for theta, step in ((0.5 * q, 0.01), (4.5 * q, 0.002), (6.5 * q, 0.005)):
        inst.set({"theta": theta})
        inst.do_step(step)
    assert inst.get(["omega"]) == [2 * q / 0.002]
    inst.free()


def test_smoothing_one_and_the_default_parameters(encoder_fmu):
    q = 2 * math.pi / 4000
    angles = [(c + 0.5) * q for c in (0, 2, 6, 12, 20, 30)]
    assert drive(encoder_fmu, angles, {"smoothing": 1.0})[2:] == [
        d * q / H for d in (2, 4, 6, 8, 10)]
    default = drive(encoder_fmu, angles, {})  # 4000 counts, gear 1, smoothing 4, offset 0
    assert default[-1] == pytest.approx((30 - 2) / 4 * q / H, rel=1e-14)


def test_the_experiment_record_is_what_two_encoder_fmus_give_on_the_plant_run(
        plant_fmu, encoder_fmu, tmp_path, capsys):
    """flexjoint experiment's omega1, omega2 equal, bit for bit, two EncoderSpeed FMUs fed the
    plant FMU's angles of the same run (encoder I: gear_ratio i_m = 19, encoder II: 1; the
    offsets drawn from the seed); the CSV holds them to its 15 digits."""
    spec = RigTest(levels=(8.0, 22.0), duration=1.0, seed=3)
    rows = run_rig_test(plant_fmu, spec)
    states = run_plant_fmu(plant_fmu, voltage_profile(spec), spec.step)
    first, second = encoder_offsets(spec.seed)
    for column, angle, gear, offset in (("omega1", "theta1", 19.0, first),
                                        ("omega2", "theta2", 1.0, second)):
        fmu = drive(encoder_fmu, states[angle].tolist(), {
            "counts_per_rev": 4000.0, "gear_ratio": gear, "smoothing": 4.0, "offset": offset})
        assert rows[column].tolist() == fmu[1:], column  # sample k is the record's row k
    csv = tmp_path / "rig.csv"
    assert main(["experiment", "--levels", "8", "22", "--duration", "1", "--seed", "3",
                 "-o", str(csv), "--fmu-dir", str(plant_fmu.parent)]) == 0
    capsys.readouterr()
    record = read_record(csv)
    assert np.allclose(record.speeds, np.column_stack([rows["omega1"], rows["omega2"]]),
                       rtol=1e-14, atol=0.0)
    assert np.ptp(record.speeds[:, 1]) > 30.0  # joint II really moved
