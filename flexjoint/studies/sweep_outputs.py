"""A sweep's output folder: ``summary.json``, ``samples.csv`` and PNG plots, written atomically.

``samples.csv`` has one row per sample: ``index``, the varied values (SI, the parameter's
name as heading), one ``RUN.METRIC`` column per run and metric (empty where the time does not
exist), and ``error`` (empty unless an FMU refused the sample).  ``boxplots.png`` shows the
distribution of each metric per run; ``scatter.png`` one metric against each varied
parameter.  The folder appears complete or not at all
(:func:`flexjoint.atomic.write_folder_atomically`).
"""

from __future__ import annotations

import csv
import json
import math
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from flexjoint.atomic import write_folder_atomically
from flexjoint.studies.sweep import SampleResult, SweepPlan, metric_columns

__all__ = ["format_summary", "write_sweep"]

_STAT_HEADINGS = ("median", "p5", "p95")


def write_sweep(folder: Path, plan: SweepPlan, results: Sequence[SampleResult],
                summary: dict[str, Any], scatter_metric: str, overwrite: bool = False
                ) -> list[Path]:
    """Write the sweep's files into ``folder``; return their paths.

    The folder is written as :func:`flexjoint.atomic.write_folder_atomically` writes it: the
    tool's own is replaced whole, one holding other files only with ``overwrite``.
    """
    def write_all(staging: Path) -> list[str]:
        _write_samples(staging / "samples.csv", plan, results)
        (staging / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        return ["samples.csv", "summary.json", *_plots(staging, plan, results, scatter_metric)]

    folder = Path(folder)
    return [folder / name
            for name in write_folder_atomically(folder, write_all, overwrite=overwrite)]


def _write_samples(path: Path, plan: SweepPlan, results: Sequence[SampleResult]) -> None:
    columns = metric_columns(results, [run.name for run in plan.scenario.runs])
    with path.open("w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(["index", *plan.names, *(f"{r}.{m}" for r, m in columns), "error"])
        for result in results:
            cells = [_cell(result.metrics.get(run, {}).get(metric)) for run, metric in columns]
            writer.writerow([result.index, *(repr(float(v)) for v in plan.values[result.index]),
                             *cells, result.error or ""])


def _cell(value: float | None) -> str:
    return "" if value is None or not math.isfinite(value) else repr(float(value))


def format_summary(summary: dict[str, Any]) -> str:
    """The printed table: per run and metric the median, 5th and 95th percentile and the
    samples with no such time; then per run the fraction meeting each spec."""
    vary = ", ".join(f"{name} {_range(v)}" for name, v in summary["vary"].items())
    heading = (f"sweep {summary['scenario']}: {summary['samples']} samples "
               f"({summary['method']}, seed {summary['seed']}); {vary}")
    lines = [heading]
    rows = [["run", "metric", *_STAT_HEADINGS, "never"]]
    for run, data in summary["runs"].items():
        for metric, stats in data["metrics"].items():
            rows.append([run, metric, *(_number(stats[h]) for h in _STAT_HEADINGS),
                         str(stats["never"])])
    lines += _table(rows)
    if summary["specs"]:
        heads = [*summary["specs"], *(["all"] if len(summary["specs"]) > 1 else [])]
        spec_rows = [["run", *(f"meets {h}" for h in heads)]]
        for run, data in summary["runs"].items():
            fractions = [data["specs"][s] for s in summary["specs"]]
            if len(summary["specs"]) > 1:
                fractions.append(data["all_specs"])
            spec_rows.append([run, *(f"{100 * f:.1f} %" for f in fractions)])
        lines += ["", *_table(spec_rows)]
    if summary["failed_samples"]:
        lines.append(f"samples an FMU refused: {summary['failed_samples']} (see samples.csv)")
    return "\n".join(lines)


def _range(v: dict[str, Any]) -> str:
    if v["relative"]:
        return f"x{v['low']:g}..{v['high']:g} of {v['nominal']:g}"
    return f"{v['low']:g}..{v['high']:g}"


def _number(value: float | None) -> str:
    return "never" if value is None else f"{value:.4g}"


def _table(rows: list[list[str]]) -> list[str]:
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = []
    for number, row in enumerate(rows):
        lines.append("  ".join(c.ljust(w) if i < 2 else c.rjust(w)
                               for i, (c, w) in enumerate(zip(row, widths))).rstrip())
        if number == 0:
            lines.append("  ".join("-" * w for w in widths))
    return lines


def _plots(staging: Path, plan: SweepPlan, results: Sequence[SampleResult],
           scatter_metric: str) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_names = [run.name for run in plan.scenario.runs]
    labels = {run.name: run.label for run in plan.scenario.runs}
    columns = metric_columns(results, run_names)
    metrics = list(dict.fromkeys(m for _, m in columns))
    names = []
    if metrics:
        _box_plots(plt, staging / "boxplots.png", plan, results, metrics, labels)
        names.append("boxplots.png")
    if scatter_metric in metrics:
        _scatter(plt, staging / "scatter.png", plan, results, scatter_metric, labels)
        names.append("scatter.png")
    return names


def _values(results: Sequence[SampleResult], run: str, metric: str) -> list[float]:
    values = (r.metrics.get(run, {}).get(metric) for r in results)
    return [v for v in values if v is not None and math.isfinite(v)]


def _box_plots(plt: Any, path: Path, plan: SweepPlan, results: Sequence[SampleResult],
               metrics: list[str], labels: dict[str, str]) -> None:
    columns = min(3, len(metrics))
    rows = math.ceil(len(metrics) / columns)
    figure, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 3.4 * rows),
                                squeeze=False)
    for axis, metric in zip(axes.flat, metrics):
        runs = [r for r in labels if _values(results, r, metric)]
        if runs:
            axis.boxplot([_values(results, r, metric) for r in runs], whis=(5, 95),
                         tick_labels=[labels[r] for r in runs], showfliers=True)
        else:  # every run never reached it (or failed): nothing to draw, and it says so
            _no_value(axis)
        never = {r: len(results) - len(_values(results, r, metric)) for r in labels}
        note = ", ".join(f"{labels[r]}: {n}" for r, n in never.items() if n)
        note = textwrap.fill(f"(never: {note})", 48) if note else ""
        axis.set_title(f"{metric}\n{note}".strip(), fontsize=9)
        axis.grid(True, axis="y", alpha=0.3)
        axis.tick_params(axis="x", labelsize=8)
    for axis in list(axes.flat)[len(metrics):]:
        axis.set_visible(False)
    figure.suptitle(f"{plan.scenario.name}: {len(results)} samples (whiskers 5-95 %)")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def _no_value(axis: Any) -> None:
    """Mark a panel that has nothing to draw: no sample gave the metric a finite value."""
    axis.text(0.5, 0.5, "no sample has a finite value", ha="center", va="center",
              transform=axis.transAxes, fontsize=9, color="0.4")
    axis.set_xticks([])
    axis.set_yticks([])


def _scatter(plt: Any, path: Path, plan: SweepPlan, results: Sequence[SampleResult],
             metric: str, labels: dict[str, str]) -> None:
    figure, axes = plt.subplots(1, len(plan.names), figsize=(4.5 * len(plan.names), 3.6),
                                squeeze=False)
    drawn = False
    for column, (axis, name) in enumerate(zip(axes.flat, plan.names)):
        for run, label in labels.items():
            points = [(plan.values[r.index][column], value) for r in results
                      for value in [r.metrics.get(run, {}).get(metric)]
                      if value is not None and math.isfinite(value)]
            if points:
                x, y = zip(*points)
                axis.scatter(x, y, s=10, label=label, alpha=0.7)
                drawn = True
        axis.set_xlabel(f"{name} (SI)")
        axis.set_ylabel(metric)
        axis.grid(True, alpha=0.3)
    if drawn:
        axes.flat[0].legend(fontsize=8)
    else:
        for axis in axes.flat:
            _no_value(axis)
    figure.suptitle(textwrap.fill(f"{plan.scenario.name}: {metric} against each varied "
                                  f"parameter", 24 + 40 * len(plan.names)), fontsize=11)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
