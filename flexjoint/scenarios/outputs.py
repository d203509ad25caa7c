"""Writing a scenario's results: ``RUN.csv`` per run, ``metrics.json`` and PNG plots.

Writing is atomic (:func:`flexjoint.atomic.write_folder_atomically`): everything is written
into a staging folder beside the output folder, which then takes the output folder's place;
a failed or interrupted write leaves the previous folder, or nothing.

Plots follow the shipped scenarios' names: ``speed.png`` shows the speed of joint
II, ``plant.omega2`` (or the scenario's metrics output), in deg/s for every run (with
``plant.omega1`` dashed when there is one run), ``voltage.png`` the voltage ``plant.e_a``,
``gains.png`` the gains ``controller.Kp/Ki/Kd`` of the runs that have them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fmpy.util import write_csv

from flexjoint.atomic import write_folder_atomically
from flexjoint.scenarios.runner import RunResult, metrics_document
from flexjoint.scenarios.schema import Scenario

__all__ = ["write_results"]

GAINS = ("Kp", "Ki", "Kd")


def write_results(folder: Path, scenario: Scenario, results: Sequence[RunResult]) -> list[Path]:
    """Write the CSVs, ``metrics.json`` and the plots of a scenario into ``folder``.

    Parameters
    ----------
    folder : Path
        The output folder (created with its parents when missing).
    scenario : Scenario
        The scenario that ran.
    results : sequence of RunResult
        Its runs.

    Returns
    -------
    list of Path
        The files written, in ``folder``.
    """
    folder = Path(folder)
    names = write_folder_atomically(folder, lambda staging: _write_all(staging, scenario,
                                                                       results))
    return [folder / name for name in names]


def _write_all(staging: Path, scenario: Scenario, results: Sequence[RunResult]) -> list[str]:
    names = []
    for result in results:
        name = f"{result.run.name}.csv"
        write_csv(staging / name, result.rows)
        names.append(name)
    (staging / "metrics.json").write_text(
        json.dumps(_json_ready(metrics_document(scenario, results)), indent=2) + "\n")
    names.append("metrics.json")
    names += _plots(staging, scenario, results)
    return names


def _json_ready(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _plots(staging: Path, scenario: Scenario, results: Sequence[RunResult]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    speed = scenario.metrics_output or "plant.omega2"
    speeds = [speed, "plant.omega1"] if len(results) == 1 else [speed]
    plots = (("speed.png", speeds, "speed [deg/s]", math.degrees),
             ("voltage.png", ["plant.e_a"], "armature voltage e_a [V]", None))
    for file_name, columns, label, scale in plots:
        if _plot(plt, staging / file_name, scenario, results, columns, label, scale):
            names.append(file_name)
    if _gains_plot(plt, staging / "gains.png", scenario, results):
        names.append("gains.png")
    return names


def _plot(plt: Any, path: Path, scenario: Scenario, results: Sequence[RunResult],
          columns: list[str], label: str, scale: Any) -> bool:
    present = [(r, c) for r in results for c in columns if c in r.rows.dtype.names]
    if not present:
        return False
    figure, axes = plt.subplots(figsize=(8, 4.5))
    factor = scale(1.0) if scale else 1.0
    for result, column in present:
        label_of = result.run.label if column == columns[0] else f"{result.run.label}: {column}"
        axes.plot(result.rows["time"], result.rows[column] * factor, label=label_of,
                  linestyle="-" if column == columns[0] else "--",
                  drawstyle="steps-pre" if column.endswith(".e_a") else "default")
    if scale and scenario.setpoint is not None:
        axes.axhline(scenario.setpoint.value * factor, color="grey", linestyle=":",
                     label="setpoint")
        _band_inset(axes, present, columns[0], scenario.setpoint.value * factor, factor)
    _finish(plt, figure, axes, path, scenario, label,
            legend_at="center left" if scale and scenario.setpoint is not None else "best")
    return True


def _band_inset(axes: Any, present: Sequence[tuple[RunResult, str]], column: str,
                setpoint: float, factor: float) -> None:
    """A zoom on +-5 % of the setpoint (the +-2 % band shaded) for the controlled runs."""
    controlled = [(r, c) for r, c in present if c == column and "controller" in r.run.fmus]
    if not controlled:
        return
    inset = axes.inset_axes([0.5, 0.08, 0.47, 0.42])
    for index, (result, _) in enumerate(controlled):
        inset.plot(result.rows["time"], result.rows[column] * factor, linewidth=1.0,
                   color=f"C{index}")
    inset.axhspan(0.98 * setpoint, 1.02 * setpoint, color="0.85", zorder=0)
    inset.set_ylim(sorted((0.95 * setpoint, 1.05 * setpoint)))
    inset.set_title("zoom: +-5 % of the setpoint, +-2 % band shaded", fontsize="x-small")
    inset.tick_params(labelsize="x-small")
    inset.grid(True, alpha=0.3)


def _gains_plot(plt: Any, path: Path, scenario: Scenario, results: Sequence[RunResult]
                ) -> bool:
    with_gains = [r for r in results if f"controller.{GAINS[0]}" in r.rows.dtype.names]
    if not with_gains:
        return False
    figure, all_axes = plt.subplots(len(GAINS), 1, figsize=(8, 7), sharex=True)
    for axes, gain in zip(all_axes, GAINS):
        for result in with_gains:
            column = f"controller.{gain}"
            if column in result.rows.dtype.names:
                axes.plot(result.rows["time"], result.rows[column], label=result.run.label)
        axes.set_ylabel(gain)
        axes.grid(True, alpha=0.3)
    all_axes[0].legend(loc="best")
    all_axes[0].set_title(f"{scenario.name}: controller gains")
    all_axes[-1].set_xlabel("time [s]")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return True


def _finish(plt: Any, figure: Any, axes: Any, path: Path, scenario: Scenario,
            label: str, legend_at: str = "best") -> None:
    axes.set_xlabel("time [s]")
    axes.set_ylabel(label)
    axes.set_title(scenario.name)
    axes.grid(True, alpha=0.3)
    axes.legend(loc=legend_at)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
