"""A sweep from start to end: check, sample, run on an executor, summarize, write the folder.

The library behind ``flexjoint sweep``; the pieces are in :mod:`flexjoint.studies.sweep`
(sampling, the plan, one sample), :mod:`flexjoint.studies.executors` (where the samples run)
and :mod:`flexjoint.studies.sweep_outputs` (``summary.json``, ``samples.csv``, plots).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flexjoint.atomic import check_output_folder
from flexjoint.build import FMU_DIR
from flexjoint.errors import UserError
from flexjoint.studies.sweep import ENGINES, METHODS, SampleResult, Spec, SweepPlan, Variation

__all__ = ["DEFAULT_SCATTER", "SweepResult", "run_sweep"]

DEFAULT_SCATTER = "settling_time_s"
"""The metric of ``scatter.png`` when no spec and no scatter metric is given."""


@dataclass(frozen=True)
class SweepResult:
    """A finished sweep: its summary (as in ``summary.json``), its samples and its folder."""

    summary: dict[str, Any]
    samples: list[SampleResult]
    folder: Path


def run_sweep(scenario: str | Path, variations: Sequence[Variation], *, samples: int = 100,
              seed: int = 1, method: str = "lhs", specs: Sequence[Spec] = (),
              output_dir: str | Path | None = None, workers: int | None = None,
              in_process: bool = False, scheduler: str | None = None,
              ordering: str | None = None, fmu_dir: str | Path = FMU_DIR,
              scatter_metric: str | None = None, overwrite: bool = False,
              engine: str = "fmu", chunk: int | None = None,
              on_sample: Callable[[SampleResult], object] | None = None) -> SweepResult:
    """Run every run of a scenario for sampled parameter values and write the sweep's folder.

    Parameters
    ----------
    scenario : str or Path
        The scenario file; it needs a ``[setpoint]`` and a ``[metrics]`` output.
    variations : sequence of Variation
        The varied parameters and their ranges, each named ``instance.variable`` once.
    samples : int
        Number of samples, >= 1.
    seed : int
        Seed of the sampler and of every sample's noise, >= 0.
    method : {"lhs", "mc"}
        Latin hypercube or plain Monte Carlo.
    specs : sequence of Spec
        Requirements whose fraction of samples met is reported.
    output_dir : str or Path, optional
        The folder to write (default ``results/sweep_<scenario name>``).
    workers : int, optional
        Local worker processes (default: the number of cores).
    in_process : bool
        Run every sample in this process instead of a pool.
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://HOST:PORT``) to run on instead.
    ordering : str, optional
        Overrides the scenario's ordering.
    fmu_dir : str or Path
        Where the FMUs are (built when missing or outdated).
    scatter_metric : str, optional
        The metric of ``scatter.png`` (default: the first spec's, else settling time).
    overwrite : bool
        Write even when the folder holds files the tool did not write (beside them, never
        over them).
    engine : {"fmu", "batch"}
        What runs the samples: the FMUs through the master, or the batch engine (the model
        cores, the same metrics; it refuses a scenario it does not model).
    chunk : int, optional
        Batch engine: the samples of one batch (default: the samples shared out over the
        workers, at most :data:`flexjoint.studies.batch_runs.DEFAULT_CHUNK`).
    on_sample : callable, optional
        Called with each finished sample (for a progress display).

    Returns
    -------
    SweepResult

    Raises
    ------
    UserError
        A bad scenario, range or setting, a sample an FMU would refuse (an impossible value,
        a plant outside its range of validity), an output folder that holds files the tool
        did not write, or (batch engine) a scenario feature the batch engine does not model,
        before anything runs.

    Examples
    --------
    >>> from flexjoint.studies.sweep import Variation
    >>> result = run_sweep("scenarios/fig8_step.toml", [Variation("plant.K", 0.7, 1.3)],
    ...                    samples=4, in_process=True, output_dir="results/sweep_k")
    ... # doctest: +SKIP
    """
    from flexjoint.scenarios.metrics import METRIC_NAMES
    from flexjoint.scenarios.runner import prepare
    from flexjoint.studies.sweep import (
        check_samples,
        make_plan,
        nominal_value,
        sample_table,
        summarize,
    )
    from flexjoint.studies.sweep_outputs import write_sweep

    _check_settings(samples, seed, method, workers, [v.name for v in variations], engine,
                    chunk)
    scatter = scatter_metric or (specs[0].metric if specs else DEFAULT_SCATTER)
    if scatter not in METRIC_NAMES:
        raise UserError(f"scatter metric {scatter}: unknown metric (one of "
                        f"{', '.join(METRIC_NAMES)})")
    [(loaded, infos)] = prepare([scenario], Path(fmu_dir))
    if loaded.metrics_output is None or loaded.setpoint is None:
        raise UserError(f"{loaded.source}: metrics: a sweep needs [setpoint] and "
                        "[metrics] output to measure the runs")
    folder = Path(output_dir) if output_dir is not None else (
        Path("results") / f"sweep_{loaded.name}")
    check_output_folder(folder, overwrite)
    names = [v.name for v in variations]
    nominals = [nominal_value(loaded, infos, name) for name in names]
    values = sample_table(variations, nominals, samples, seed, method)
    check_samples(loaded, infos, names, values)
    if engine == "batch":
        from flexjoint.studies.batch_runs import exact_start_values, unsupported

        problems = unsupported(loaded, infos, ordering)
        if problems:
            raise UserError("; ".join(problems))
        infos = exact_start_values(infos)
    plan = make_plan(loaded, infos, names, values, ordering, engine,
                     chunk or _chunk(samples, workers, in_process or bool(scheduler)))
    results = _execute(plan, workers, in_process, scheduler, on_sample or (lambda _: None))
    summary = summarize(plan, results, specs, variations, nominals, seed, method)
    write_sweep(folder, plan, results, summary, scatter, overwrite)
    return SweepResult(summary, results, folder)


def _chunk(samples: int, workers: int | None, single: bool) -> int:
    """The batch engine's samples per task: shared out over the local workers (one batch
    each), at most ``DEFAULT_CHUNK``."""
    from flexjoint.studies.batch_runs import DEFAULT_CHUNK

    share = samples if single else math.ceil(samples / (workers or os.cpu_count() or 1))
    return max(1, min(DEFAULT_CHUNK, share))


def _check_settings(samples: int, seed: int, method: str, workers: int | None,
                    names: Sequence[str], engine: str = "fmu", chunk: int | None = None
                    ) -> None:
    if samples < 1 or seed < 0 or (workers is not None and workers < 1):
        raise UserError("the number of samples and of workers must be >= 1 and the seed "
                        ">= 0")
    if engine not in ENGINES:
        raise UserError(f"engine {engine!r}: one of {', '.join(ENGINES)}")
    if chunk is not None and chunk < 1:
        raise UserError(f"batch chunk {chunk!r}: the samples of a batch must be >= 1")
    if method not in METHODS:
        raise UserError(f"sampling method {method!r}: one of {', '.join(METHODS)}")
    if not names:
        raise UserError("a sweep varies at least one parameter")
    if len(set(names)) < len(names):
        raise UserError(f"a parameter is varied twice: {', '.join(names)}")


def _execute(plan: SweepPlan, workers: int | None, in_process: bool, scheduler: str | None,
             done: Callable[[SampleResult], object]) -> list[SampleResult]:
    from flexjoint.studies.executors import LocalPool, run_in_process, run_on_dask

    if in_process:
        return run_in_process(plan, done)
    if scheduler:
        return run_on_dask(plan, scheduler, done)
    return LocalPool(workers).run(plan, done)
