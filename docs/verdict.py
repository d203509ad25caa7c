"""The verdict: the fuzzy PID against the PID, shipped defaults, nominal plant and plant spread.

Runs, for both controllers with the shipped defaults (``controller_src/tuned.py``):

* the nominal plant: ``scenarios/fig8_step.toml``, ``fig9a_step_disturbance.toml`` and
  ``fig9b_white_noise.toml`` as ``flexjoint run`` runs them (the FMUs through the master,
  the scenarios' own noise seed), written to ``DIR/nominal/``;
* two studies, each a Latin hypercube sweep (seed 1) of the three scenarios on the batch
  engine, ``--samples`` plants each (default 10,000), written to ``DIR/<study>_<scenario>/``
  as ``flexjoint sweep`` writes them: ``KJ2``, the spring stiffness ``plant.K`` and joint II's
  inertia ``plant.J2`` within factors 0.7..1.3, and ``friction``, the Coulomb friction
  torques ``plant.f1`` and ``plant.f2`` within 0.5..1.5.

The specs are the project's: at most 1 % overshoot and 0.3 s settling on the step (the
rig's tuning requirements, ``scenarios/tune_rig.toml``), recovery from the load step within
0.6 s (Fig. 9a's requirement), and under Fig. 9b's noise an RMS deviation of at most 0.2 %
(the fuzzy PID's tuning limit, ``docs/controllers.md``) and joint II within +-2 % (Fig. 9b's
requirement).

Prints on stdout, per study, two markdown tables: one row per metric of :data:`ROWS` (with
its scenario and unit), the fuzzy PID's and the PID's value at the nominal plant and median
[5 %, 95 %] over the plants, the fuzzy PID's median against the PID's in percent of the
PID's (negative: lower, which is better on every metric here) and the same at the nominal
plant; then, per spec, the fraction of plants on which each controller meets it, and all the
scenario's specs together. Writes one box-plot figure per study, ``docs/verdict_KJ2.png`` and
``docs/verdict_friction.png`` (``--plots``): one panel per metric, both controllers side by
side, box 25-75 %, whiskers 5-95 %, the nominal plant marked. Progress goes to stderr.

Run from the repository root: ``python docs/verdict.py [--samples 10000] [-o DIR]
[--workers N] [--plots DIR]`` (default ``DIR`` ``results/verdict``).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flexjoint import Spec, Variation
from flexjoint.build import FMU_DIR
from flexjoint.process_exit import run_then_exit
from flexjoint.progress import Progress
from flexjoint.studies.sweep import SampleResult

ROOT = Path(__file__).resolve().parents[1]
RUNS = ("fuzzy_pid", "pid")
"""The two controllers' runs, as every scenario names them."""
LABELS = {"fuzzy_pid": "fuzzy PID", "pid": "PID"}


@dataclass(frozen=True)
class Case:
    """One scenario of the verdict: its file, a short title and its specs."""

    key: str
    path: Path
    title: str
    specs: tuple[Spec, ...]


@dataclass(frozen=True)
class Study:
    """One plant spread: the varied parameters and a title for the tables and figures."""

    key: str
    title: str
    variations: tuple[Variation, ...]


@dataclass(frozen=True)
class Row:
    """One metric of the tables and figures: which case, which metric, label and unit."""

    case: str
    metric: str
    label: str
    unit: str


CASES = (
    Case("fig8", ROOT / "scenarios" / "fig8_step.toml", "Fig. 8 step",
         (Spec("overshoot_pct", "<=", 1.0), Spec("settling_time_s", "<=", 0.3))),
    Case("fig9a", ROOT / "scenarios" / "fig9a_step_disturbance.toml", "Fig. 9a load step",
         (Spec("recovery_time_s", "<=", 0.6),)),
    Case("fig9b", ROOT / "scenarios" / "fig9b_white_noise.toml", "Fig. 9b noise",
         (Spec("rms_deviation_pct", "<=", 0.2), Spec("max_deviation_pct", "<=", 2.0))),
)

STUDIES = (
    Study("KJ2", "spring K and joint II inertia J2 within +-30 %",
          (Variation("plant.K", 0.7, 1.3), Variation("plant.J2", 0.7, 1.3))),
    Study("friction", "Coulomb friction f1 and f2 within +-50 %",
          (Variation("plant.f1", 0.5, 1.5), Variation("plant.f2", 0.5, 1.5))),
)

ROWS = (
    Row("fig8", "overshoot_pct", "Fig. 8 overshoot", "%"),
    Row("fig8", "settling_time_s", "Fig. 8 settling (+-2 %)", "s"),
    Row("fig8", "twist_peak_mrad", "Fig. 8 twist peak", "mrad"),
    Row("fig8", "twist_rms_mrad", "Fig. 8 twist RMS", "mrad"),
    Row("fig8", "effort_rms_v", "Fig. 8 effort (RMS change of e_a per step)", "V"),
    Row("fig9a", "recovery_time_s", "Fig. 9a recovery into +-2 %", "s"),
    Row("fig9a", "max_deviation_pct", "Fig. 9a peak deviation", "%"),
    Row("fig9a", "twist_peak_mrad", "Fig. 9a twist peak", "mrad"),
    Row("fig9a", "twist_rms_mrad", "Fig. 9a twist RMS", "mrad"),
    Row("fig9b", "rms_deviation_pct", "Fig. 9b RMS deviation", "%"),
    Row("fig9b", "max_deviation_pct", "Fig. 9b largest deviation", "%"),
    Row("fig9b", "effort_rms_v", "Fig. 9b effort (RMS change of e_a per step)", "V"),
)
"""The metrics compared, lower is better on each; the twist is measured on the step and on
the load step (the spring's vibration), the effort on the step and under noise."""

NOTE = ("fuzzy vs PID: the fuzzy PID's value less the PID's, in percent of the PID's "
        "(pt: percentage points); negative is better on every metric. Fig. 9b: every plant of "
        "a sweep has its own noise realisation (the same for both controllers), the nominal "
        "plant the scenario's.")
"""The legend printed under each metrics table."""

Nominal = dict[str, dict[str, dict[str, float | None]]]
"""case -> run -> metric -> value at the nominal plant."""
Sweeps = dict[str, Any]
"""case -> :class:`flexjoint.studies.sweep_run.SweepResult` of one study."""


def run_nominal(folder: Path, fmu_dir: Path = FMU_DIR) -> Nominal:
    """Run the three scenarios at the nominal plant as ``flexjoint run`` does.

    Parameters
    ----------
    folder : Path
        Each scenario's folder is written under it.
    fmu_dir : Path
        Where the FMUs are (built when missing or outdated).

    Returns
    -------
    dict
        case -> run -> metric -> value (None: the time does not exist).
    """
    from flexjoint import run_scenarios

    results = run_scenarios([case.path for case in CASES], output_dir=folder, fmu_dir=fmu_dir)
    return {case.key: {run.run.name: {k: _float(v) for k, v in run.metrics.items()}
                       for run in result.runs}
            for case, result in zip(CASES, results)}


def run_study(study: Study, samples: int, folder: Path, *, seed: int = 1,
              workers: int | None = None, in_process: bool = False,
              fmu_dir: Path = FMU_DIR) -> Sweeps:
    """Sweep the three scenarios over one study's plants on the batch engine.

    Parameters
    ----------
    study : Study
        The varied parameters.
    samples : int
        Plants per scenario (the same Latin hypercube for each, from ``seed``).
    folder : Path
        Each sweep writes ``folder/<study>_<case>/`` (summary.json, samples.csv, plots).
    seed : int
        The sampler's seed.
    workers : int, optional
        Local worker processes (default: one per core).
    in_process : bool
        Run every batch in this process instead.
    fmu_dir : Path
        Where the FMUs are.

    Returns
    -------
    dict
        case -> SweepResult.
    """
    from flexjoint import run_sweep

    sweeps: Sweeps = {}
    for case in CASES:
        started = time.monotonic()
        with Progress(samples, f"{study.key} {case.key}") as progress:
            sweeps[case.key] = run_sweep(
                case.path, study.variations, samples=samples, seed=seed, specs=case.specs,
                output_dir=folder / f"{study.key}_{case.key}", workers=workers,
                in_process=in_process, fmu_dir=fmu_dir, engine="batch",
                on_sample=_ticker(progress, samples))
        print(f"{study.key} {case.key}: {samples} plants in {time.monotonic() - started:.1f} s",
              file=sys.stderr, flush=True)
    return sweeps


def _ticker(progress: Progress, total: int) -> Callable[[SampleResult], None]:
    """A sweep's ``on_sample``: counts every sample, writes a line at each tenth done."""
    step = max(1, total // 10)

    def tick(_: SampleResult) -> None:
        done = progress.done + 1
        progress.advance("plants" if done % step == 0 or done == total else "")

    return tick


def values(sweep: Any, run: str, metric: str) -> list[float | None]:
    """One metric of one run over a sweep's samples, in sample order (None: no such time,
    or the sample failed)."""
    return [_float(sample.metrics.get(run, {}).get(metric)) for sample in sweep.samples]


def statistics(sweep: Any, run: str, metric: str) -> dict[str, float | None]:
    """The median, 5th and 95th percentile of one metric as the sweep's summary has them."""
    stats = sweep.summary["runs"][run]["metrics"].get(metric)
    if stats is None:
        return {"median": None, "p5": None, "p95": None, "never": len(sweep.samples)}
    return stats


def relative_difference(fuzzy: float | None, pid: float | None, unit: str) -> str:
    """The fuzzy PID's value against the PID's: in percent of the PID's, then in the metric's
    unit (``pt``, percentage points, for a metric in percent).

    Both equal: ``0``; the PID's zero alone: the difference in the unit; a value that does
    not exist: ``n/a``.
    """
    if fuzzy is None or pid is None:
        return "n/a"
    if fuzzy == pid:
        return "0"
    difference = fuzzy - pid
    absolute = f"{'+' if difference > 0 else '-'}{number(abs(difference))} " + (
        "pt" if unit == "%" else unit)
    if pid == 0:
        return f"{absolute} (PID 0)"
    relative = 100 * difference / abs(pid)
    return f"{relative:+.{1 if abs(relative) < 100 else 0}f} % ({absolute})"


def metrics_table(study: Study, sweeps: Sweeps, nominal: Nominal) -> str:
    """The study's markdown table of the metrics of :data:`ROWS`."""
    samples = len(next(iter(sweeps.values())).samples)
    heading = (f"| metric ({samples} plants) | fuzzy PID nominal | fuzzy PID median [p5, p95] "
               "| PID nominal | PID median [p5, p95] | fuzzy vs PID, median | at nominal |")
    lines = [heading, "| --- | --- | --- | --- | --- | --- | --- |"]
    for row in ROWS:
        cells = [f"{row.label} [{row.unit}]"]
        stats = {run: statistics(sweeps[row.case], run, row.metric) for run in RUNS}
        at = {run: nominal[row.case][run].get(row.metric) for run in RUNS}
        for run in RUNS:
            s = stats[run]
            never = f", {s['never']} never" if s["never"] else ""
            cells += [number(at[run]),
                      f"{number(s['median'])} [{number(s['p5'])}, {number(s['p95'])}]{never}"]
        cells += [relative_difference(stats["fuzzy_pid"]["median"], stats["pid"]["median"],
                                      row.unit),
                  relative_difference(at["fuzzy_pid"], at["pid"], row.unit)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def specs_table(sweeps: Sweeps, nominal: Nominal) -> str:
    """The study's markdown table of the fraction of plants meeting each spec (and all of a
    scenario's), and whether the nominal plant meets it."""
    lines = ["| scenario | spec | fuzzy PID | PID | nominal: fuzzy PID / PID |",
             "| --- | --- | --- | --- | --- |"]
    for case in CASES:
        runs = sweeps[case.key].summary["runs"]
        for spec in case.specs:
            met = [spec.met(nominal[case.key][run].get(spec.metric)) for run in RUNS]
            lines.append(f"| {case.title} | {spec.text()} | "
                         + " | ".join(percent(runs[run]["specs"][spec.text()]) for run in RUNS)
                         + f" | {' / '.join(_yes(m) for m in met)} |")
        if len(case.specs) > 1:
            met = [all(s.met(nominal[case.key][run].get(s.metric)) for s in case.specs)
                   for run in RUNS]
            lines.append(f"| {case.title} | all {len(case.specs)} specs | "
                         + " | ".join(percent(runs[run]["all_specs"]) for run in RUNS)
                         + f" | {' / '.join(_yes(m) for m in met)} |")
    return "\n".join(lines)


def box_plots(study: Study, sweeps: Sweeps, nominal: Nominal, path: Path) -> Path:
    """Write the study's figure: one panel per metric of :data:`ROWS`, both controllers side
    by side (box 25-75 %, whiskers 5-95 %, the nominal plant marked); return ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = 4
    rows = math.ceil(len(ROWS) / columns)
    figure, axes = plt.subplots(rows, columns, figsize=(3.6 * columns, 3.3 * rows + 0.6),
                                squeeze=False)
    colors = {"fuzzy_pid": "tab:blue", "pid": "tab:orange"}
    samples = len(next(iter(sweeps.values())).samples)
    for axis, row in zip(axes.flat, ROWS):
        data = {run: [v for v in values(sweeps[row.case], run, row.metric)
                      if v is not None and math.isfinite(v)] for run in RUNS}
        drawn = [run for run in RUNS if data[run]]
        if drawn:
            boxes = axis.boxplot([data[run] for run in drawn], whis=(5, 95), showfliers=False,
                                 widths=0.55, patch_artist=True,
                                 positions=[RUNS.index(run) + 1 for run in drawn],
                                 medianprops={"color": "black"})
            for patch, run in zip(boxes["boxes"], drawn):
                patch.set_facecolor(colors[run])
                patch.set_alpha(0.55)
        for position, run in enumerate(RUNS, 1):
            at = nominal[row.case][run].get(row.metric)
            if at is not None:
                axis.plot(position, at, marker="D", color="black", markersize=5, zorder=3)
        _spec_lines(axis, row)
        never = [f"{LABELS[run]} {samples - len(data[run])}" for run in RUNS
                 if len(data[run]) < samples]
        title = row.label.replace(" (RMS change of e_a per step)", "\n(RMS change of e_a/step)")
        axis.set_title(title + (f"\nnever: {', '.join(never)}" if never else ""), fontsize=10)
        axis.set_xticks([1, 2], [LABELS[run] for run in RUNS], fontsize=10)
        axis.set_xlim(0.4, 2.6)
        axis.set_ylabel(row.unit, fontsize=10)
        axis.tick_params(axis="y", labelsize=9)
        axis.grid(True, axis="y", alpha=0.3)
    for axis in list(axes.flat)[len(ROWS):]:
        axis.set_visible(False)
    figure.suptitle(f"Fuzzy PID against PID, shipped defaults: {samples} plants, "
                    f"{study.title}\nbox 25-75 %, line median, whiskers 5-95 %, "
                    "diamond the nominal plant, red dashes a spec's bound", fontsize=12)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path


def _spec_lines(axis: Any, row: Row) -> None:
    """Draw the bound of each spec on the row's metric that falls within the panel."""
    [case] = [c for c in CASES if c.key == row.case]
    low, high = axis.get_ylim()
    for spec in case.specs:
        if spec.metric == row.metric and low <= spec.bound <= high:
            axis.axhline(spec.bound, color="tab:red", linestyle="--", linewidth=1)
            axis.text(2.55, spec.bound, f"spec {spec.op} {spec.bound:g}", color="tab:red",
                      fontsize=8, ha="right", va="bottom")


def number(value: float | None) -> str:
    """A value to 3 significant digits without an exponent (``never`` for None)."""
    if value is None:
        return "never"
    if value == 0 or not math.isfinite(value):
        return f"{value:g}"
    if abs(value) < 1e-3:
        return f"{value:.2g}"
    decimals = max(0, 2 - math.floor(math.log10(abs(value))))
    return f"{value:.{decimals}f}"


def percent(fraction: float | None) -> str:
    """A fraction as a percentage to 0.1 %."""
    return "n/a" if fraction is None else f"{100 * fraction:.1f} %"


def _yes(met: bool) -> str:
    return "met" if met else "missed"


def _float(value: object) -> float | None:
    return None if value is None or not math.isfinite(float(value)) else float(value)


def report(study: Study, sweeps: Sweeps, nominal: Nominal) -> str:
    """The study's two tables under a heading."""
    samples = len(next(iter(sweeps.values())).samples)
    vary = ", ".join(v.text() for v in study.variations)
    seed = next(iter(sweeps.values())).summary["seed"]
    return (f"## {study.title} ({vary}; {samples} plants, Latin hypercube, seed {seed})\n\n"
            f"{metrics_table(study, sweeps, nominal)}\n\n{NOTE}\n\n"
            f"{specs_table(sweeps, nominal)}\n")


def verdict(samples: int, folder: Path, plots: Path, *, seed: int = 1,
            workers: int | None = None, in_process: bool = False, fmu_dir: Path = FMU_DIR,
            studies: Sequence[Study] = STUDIES) -> tuple[Nominal, dict[str, Sweeps], list[Path]]:
    """Run the nominal plant and every study, print the tables, write the figures.

    Returns
    -------
    tuple
        The nominal metrics, study -> its sweeps, and the figures written.
    """
    print("flexjoint verdict: nominal plant (flexjoint run of the three scenarios)",
          file=sys.stderr, flush=True)
    nominal = run_nominal(folder / "nominal", fmu_dir)
    done: dict[str, Sweeps] = {}
    figures = []
    for study in studies:
        sweeps = run_study(study, samples, folder, seed=seed, workers=workers,
                           in_process=in_process, fmu_dir=fmu_dir)
        done[study.key] = sweeps
        print(report(study, sweeps, nominal), flush=True)
        figures.append(box_plots(study, sweeps, nominal, plots / f"verdict_{study.key}.png"))
    return nominal, done, figures


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the arguments, run the verdict, print where everything went and the time."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=10_000,
                        help="plants per study and scenario (default 10000)")
    parser.add_argument("-o", "--output-dir", type=Path, default=Path("results/verdict"),
                        metavar="DIR", help="the runs' and sweeps' folders (default "
                                            "results/verdict)")
    parser.add_argument("--plots", type=Path, default=None, metavar="DIR",
                        help="where the box-plot figures go (default: the output folder; "
                             "docs/ for the figures of docs/results.md)")
    parser.add_argument("--workers", type=int, default=None,
                        help="local worker processes (default: one per core)")
    parser.add_argument("--seed", type=int, default=1, help="the sampler's seed (default 1)")
    parser.add_argument("--fmu-dir", type=Path, default=FMU_DIR,
                        help=f"where the FMUs are (default {FMU_DIR})")
    args = parser.parse_args(argv)
    started = time.monotonic()
    plots = args.plots if args.plots is not None else args.output_dir
    _, _, figures = verdict(args.samples, args.output_dir, plots, seed=args.seed,
                            workers=args.workers, fmu_dir=args.fmu_dir)
    print(f"figures: {', '.join(str(f) for f in figures)}; runs and sweeps: {args.output_dir}")
    print(f"run time: {time.monotonic() - started:.0f} s")
    return 0


if __name__ == "__main__":
    run_then_exit(main)
