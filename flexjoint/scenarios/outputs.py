"""Writing a scenario's results: ``RUN.csv`` per run, ``metrics.json`` and PNG plots.

Writing is atomic (:func:`flexjoint.atomic.write_folder_atomically`): everything is written
into a staging folder beside the output folder, which then takes the output folder's place;
a failed or interrupted write leaves the previous folder, or nothing.

Plots follow the shipped scenarios' names: ``speed.png`` shows the speed of joint
II, ``plant.omega2`` (or the scenario's metrics output), in deg/s for every run (with
``plant.omega1`` dashed when there is one run), ``voltage.png`` the voltage ``plant.e_a``,
``gains.png`` the gains ``controller.Kp/Ki/Kd`` of the runs that have them.  Each shows the
whole run and, in panels of their own, the start transient (the first 0.5 s) and the span
after the first event (from 0.1 s before it to 0.6 s after); steps and the start of noise are
marked and named, every axis has its unit (as the FMUs declare them), the legend sits below
the panels, and the title says what the figure shows.  ``metrics.json`` gives each metric's
unit (``units``) and, in a run's object, the paper's figures (``paper``) where the scenario
has them.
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

__all__ = ["write_results", "write_run_csvs"]

GAINS = ("Kp", "Ki", "Kd")
TRANSIENT = 0.5
"""s: the span of the start panel (the paper's Fig. 8 settles within it)."""
EVENT_SPAN = 0.6
"""s after the first event shown in its panel (the paper's Fig. 9a recovers within it)."""


def write_results(folder: Path, scenario: Scenario, results: Sequence[RunResult],
                  overwrite: bool = False) -> list[Path]:
    """Write the CSVs, ``metrics.json`` and the plots of a scenario into ``folder``.

    Parameters
    ----------
    folder : Path
        The output folder (created with its parents when missing).
    scenario : Scenario
        The scenario that ran.
    results : sequence of RunResult
        Its runs.
    overwrite : bool
        Write even when the folder holds files the tool did not write (beside them).

    Returns
    -------
    list of Path
        The files written, in ``folder``.
    """
    folder = Path(folder)
    names = write_folder_atomically(folder, lambda staging: _write_all(staging, scenario,
                                                                       results),
                                    overwrite=overwrite)
    return [folder / name for name in names]


def write_run_csvs(folder: Path, results: Sequence[RunResult]) -> list[str]:
    """Write ``RUN.csv`` of each run into ``folder`` (fmpy's layout); return the file names."""
    names = []
    for result in results:
        names.append(f"{result.run.name}.csv")
        write_csv(folder / names[-1], result.rows)
    return names


def _write_all(staging: Path, scenario: Scenario, results: Sequence[RunResult]) -> list[str]:
    names = write_run_csvs(staging, results)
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
    what = ("Speeds of joints I and II" if speeds[-1] == "plant.omega1" and speed ==
            "plant.omega2" else f"Speed {speed}" if speed != "plant.omega2"
            else "Speed of joint II")
    plots = (("speed.png", speeds, what),
             ("voltage.png", ["plant.e_a"], "Armature voltage e_a"))
    for file_name, columns, title in plots:
        if _plot(plt, staging / file_name, scenario, results, columns, title):
            names.append(file_name)
    if _gains_plot(plt, staging / "gains.png", scenario, results):
        names.append("gains.png")
    return names


def _plot(plt: Any, path: Path, scenario: Scenario, results: Sequence[RunResult],
          columns: list[str], title: str) -> bool:
    """The whole run above; below it the start transient and the span after the first event,
    each panel with its own axes, units and the events marked; the legend outside."""
    present = [(r, c) for r in results for c in columns if c in r.rows.dtype.names]
    if not present:
        return False
    unit, factor = _display_unit(present[0][0].units.get(columns[0]))
    spans = _spans(scenario, results)
    figure = plt.figure(figsize=(10, 7.5), layout="constrained")
    grid = figure.add_gridspec(2, len(spans) - 1, height_ratios=(1.1, 1))
    panels = [figure.add_subplot(grid[0, :])]
    panels += [figure.add_subplot(grid[1, k]) for k in range(len(spans) - 1)]
    setpoint = scenario.setpoint.value * factor if scenario.setpoint is not None and \
        columns[0] == scenario.metrics_output else None
    for axes, (label, span) in zip(panels, spans):
        for index, (result, column) in enumerate(present):
            main = column == columns[0]
            run_index = next(k for k, r in enumerate(results) if r is result)
            axes.plot(result.rows["time"], result.rows[column] * factor,
                      label=result.run.label if main and len(columns) == 1
                      else f"{result.run.label}: {column}",
                      color=f"C{run_index if main else index}",
                      linestyle="-" if main else "--",
                      drawstyle="steps-pre" if column.endswith(".e_a") else "default")
        if setpoint is not None:
            axes.axhspan(0.98 * setpoint, 1.02 * setpoint, color="0.88", zorder=0,
                         label="setpoint +-2 %")
            axes.axhline(setpoint, color="grey", linestyle=":", label="setpoint")
        _mark_events(axes, results, first=axes is panels[0])
        axes.set_xlim(span)
        if axes is not panels[0]:
            _fit_values(axes, present, factor, span, setpoint)
        axes.set_title(label, fontsize="medium", loc="left" if axes is panels[0] else "center")
        axes.set_xlabel("time [s]")
        quantity = _quantity(columns[0]) if len(columns) == 1 else "speed"
        axes.set_ylabel(f"{quantity} [{unit}]" if unit else quantity)
        axes.grid(True, alpha=0.3)
    figure.suptitle(f"{title}, every run: {scenario.description or scenario.name}")
    _legend(figure, panels[0])
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return True


def _display_unit(unit: str | None) -> tuple[str | None, float]:
    """Speeds in deg/s, as the paper gives them; other units as the FMU declares them."""
    if unit == "rad/s":
        return "deg/s", math.degrees(1.0)
    return unit, 1.0


def _quantity(column: str) -> str:
    return {"plant.omega2": "speed of joint II", "plant.omega1": "speed",
            "plant.e_a": "voltage e_a"}.get(column, column)


def _spans(scenario: Scenario, results: Sequence[RunResult]) -> list[tuple[str, list[float]]]:
    """The panels' time spans: the whole run, the start, and after the first event."""
    start, stop = scenario.start_time, scenario.stop_time
    end = min(stop, start + TRANSIENT)
    spans = [("whole run", [start, stop]), (f"start: {start:g} to {end:g} s", [start, end])]
    events = _events(results)
    if events:
        when, text = events[0]
        span = [max(start, when - 0.1), min(stop, when + EVENT_SPAN)]
        spans.append((f"after the first event ({text})", span))
    return spans


def _events(results: Sequence[RunResult]) -> list[tuple[float, str]]:
    """Every step and noise start of the runs: (time, what), in time order."""
    found: dict[tuple[float, str], None] = {}
    for result in results:
        for step in result.run.steps:
            unit = result.units.get(step.variable, "")
            what = "load step" if step.variable.endswith(".tau_d2") else "step"
            found[(step.time, f"{what} {step.variable} = {step.value:g} {unit} at "
                              f"{step.time:g} s".replace("  ", " "))] = None
        for noise in result.run.noises:
            found[(noise.start, f"noise on {noise.variable} from {noise.start:g} s")] = None
    return sorted(found)


def _mark_events(axes: Any, results: Sequence[RunResult], first: bool) -> None:
    for number, (when, text) in enumerate(_events(results)):
        axes.axvline(when, color="black", linestyle="--", linewidth=0.8)
        if first:  # above the axes, where it covers no data
            axes.annotate(text, xy=(when, 1.0), xycoords=("data", "axes fraction"),
                          xytext=(0, 3 + 11 * number), textcoords="offset points",
                          ha="center", va="bottom", fontsize="small")


def _fit_values(axes: Any, present: Sequence[tuple[RunResult, str]], factor: float,
                span: Sequence[float], setpoint: float | None) -> None:
    """Fit the value axis to the curves inside ``span`` (and the +-2 % band)."""
    values = []
    for result, column in present:
        t = result.rows["time"]
        inside = (t >= span[0] - 1e-9) & (t <= span[1] + 1e-9)
        values.append(result.rows[column][inside] * factor)
    values = [v for v in values if len(v)]
    if not values:
        return
    low = min(float(v.min()) for v in values)
    high = max(float(v.max()) for v in values)
    if setpoint is not None and low > 0.5 * setpoint:  # a disturbance: show the band too
        low, high = min(low, 0.98 * setpoint), max(high, 1.02 * setpoint)
    margin = 0.06 * (high - low) or 0.05 * abs(high) or 1.0
    axes.set_ylim(low - margin, high + margin)


def _legend(figure: Any, axes: Any) -> None:
    handles, labels = axes.get_legend_handles_labels()
    unique = dict(zip(labels, handles))
    figure.legend(unique.values(), unique.keys(), loc="outside lower center",
                  ncols=min(len(unique), 5), frameon=False)


def _gains_plot(plt: Any, path: Path, scenario: Scenario, results: Sequence[RunResult]
                ) -> bool:
    with_gains = [r for r in results if f"controller.{GAINS[0]}" in r.rows.dtype.names]
    if not with_gains:
        return False
    spans = _spans(scenario, results)[:2]
    figure, all_axes = plt.subplots(len(GAINS), 2, figsize=(10, 8), layout="constrained",
                                    sharey="row", sharex="col", width_ratios=(1.6, 1))
    for row, gain in zip(all_axes, GAINS):
        column = f"controller.{gain}"
        unit = next((r.units[column] for r in with_gains if column in r.units), None)
        for axes, (label, span) in zip(row, spans):
            for index, result in enumerate(results):
                if result in with_gains and column in result.rows.dtype.names:
                    axes.plot(result.rows["time"], result.rows[column], color=f"C{index}",
                              label=result.run.label, drawstyle="steps-pre")
            _mark_events(axes, results, first=False)
            axes.set_xlim(span)
            axes.grid(True, alpha=0.3)
            if gain == GAINS[0]:
                axes.set_title(label, fontsize="medium")
            if gain == GAINS[-1]:
                axes.set_xlabel("time [s]")
        row[0].set_ylabel(f"{gain} [{unit}]" if unit else gain)
    figure.suptitle("Controller gains in force each step (Kp, Ki, Kd), every controlled run: "
                    f"{scenario.description or scenario.name}")
    _legend(figure, all_axes[0][0])
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return True
