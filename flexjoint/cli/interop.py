"""``flexjoint export-ssp SCENARIO [--run NAME] [-o system.ssp]``: a scenario run as an SSP archive.

The run is turned into the master's experiment (:func:`flexjoint.scenarios.runner.experiment_for`, so
the archive holds exactly the FMUs, wiring, parameter values and held inputs that ``flexjoint
run`` uses) and written by :func:`flexjoint.interop.ssp.export_ssp`.  A run with something SSP
1.0 cannot express (a noise source, a step event) is refused with exit status 2 and a message
naming the file, the run and what cannot be exported; nothing is written.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flexjoint.build import FMU_DIR
from flexjoint.errors import UserError

if TYPE_CHECKING:
    from flexjoint.scenarios.schema import Run, Scenario

__all__ = ["add_parsers", "export_scenario", "pick_run"]


def add_parsers(subparsers: Any) -> None:
    """Add the interoperability subcommands (``export-ssp``) to the ``flexjoint`` parser.

    Parameters
    ----------
    subparsers : argparse subparsers action
        What ``ArgumentParser.add_subparsers`` returned.
    """
    ssp = subparsers.add_parser(
        "export-ssp", help="write a scenario run as an SSP 1.0 archive (libcosim runs it)",
        description="Write one run of a scenario as an SSP 1.0 archive: SystemStructure.ssd "
                    "(components, connectors, connections, parameter values, the fixed step "
                    "as the OSP annotation) and the FMUs under resources/.")
    ssp.add_argument("scenario", type=Path, metavar="SCENARIO", help="scenario file (TOML)")
    ssp.add_argument("--run", default=None, metavar="NAME",
                     help="the run to export (needed when the scenario has several)")
    ssp.add_argument("-o", "--output", type=Path, default=None, metavar="FILE.ssp",
                     help="the archive (default: <scenario name>_<run>.ssp)")
    ssp.add_argument("--fmu-dir", type=Path, default=FMU_DIR,
                     help="where the FMUs are (built when missing or outdated; default fmus)")
    ssp.set_defaults(func=_cmd_export_ssp)


def _cmd_export_ssp(args: argparse.Namespace) -> int:
    print(export_scenario(args.scenario, args.run, args.output, args.fmu_dir))
    return 0


def pick_run(scenario: Scenario, name: str | None) -> Run:
    """The run called ``name``, or the only run when ``name`` is None.

    Raises
    ------
    UserError
        No such run, or several runs and no name.
    """
    names = [run.name for run in scenario.runs]
    if name is None and len(names) == 1:
        return scenario.runs[0]
    if name is None:
        raise UserError(f"{scenario.source}: runs: the scenario has several runs "
                        f"({', '.join(names)}); choose one with --run")
    for run in scenario.runs:
        if run.name == name:
            return run
    raise UserError(f"{scenario.source}: runs: no run '{name}' (runs: {', '.join(names)})")


def export_scenario(path: Path, run_name: str | None = None, output: Path | None = None,
                    fmu_dir: Path = FMU_DIR) -> Path:
    """Export one run of a scenario file as an SSP 1.0 archive; return the archive's path.

    Parameters
    ----------
    path : Path
        The scenario file.
    run_name : str, optional
        The run (needed when the scenario has several).
    output : Path, optional
        The archive (default ``<scenario name>_<run>.ssp`` in the current folder).
    fmu_dir : Path
        Where the scenario's FMUs are; missing or outdated ones are built.

    Raises
    ------
    UserError
        A bad scenario, an unknown run, or a run that SSP 1.0 cannot express.
    """
    from flexjoint.interop.ssp import export_problems, export_ssp
    from flexjoint.scenarios.runner import experiment_for, prepare

    scenario, infos = prepare([path], Path(fmu_dir))[0]
    run = pick_run(scenario, run_name)
    experiment = experiment_for(scenario, run, infos[run.name])
    problems = export_problems(experiment)
    if problems:
        raise UserError(f"{scenario.source}: runs.{run.name}: " + "; ".join(problems))
    target = output or Path(f"{scenario.name}_{run.name}.ssp")
    return export_ssp(experiment, target, f"{scenario.name}_{run.name}")
