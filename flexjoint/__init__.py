"""flexjoint: a flexible-joint robot and its fuzzy PID as FMI 2.0 FMUs, with an fmpy master.

The public API, by task (each name is documented where it is defined; ``docs/api.md``
shows them at work):

=====================  ===============================================================
scenarios              :func:`load_scenario`, :func:`check_scenario`, :func:`run_scenarios`,
                       :func:`read_results`, :class:`Scenario`, :class:`ScenarioResult`,
                       :class:`RunResult`, :class:`SavedResults`
co-simulation          :class:`Master`, :class:`Experiment`, :class:`StepEvent`,
                       :class:`NoiseEvent`, :class:`SimulationError`
FMUs                   :func:`build_fmus`, :func:`ensure_built`, :func:`export_scenario`
identification         :class:`RigTest`, :func:`run_rig_test`, :func:`write_record`,
                       :func:`read_record`, :func:`identify`
studies                :func:`run_sweep`, :class:`Variation`, :class:`Spec`,
                       :func:`tune_controller`
errors                 :class:`UserError`
=====================  ===============================================================

The names load on first use, so ``import flexjoint`` stays cheap (the command line imports
it before it knows which subcommand runs).
"""

from __future__ import annotations

import importlib
from importlib import metadata
from typing import Any

__all__ = [
    "Experiment",
    "Master",
    "NoiseEvent",
    "RigTest",
    "RunResult",
    "SavedResults",
    "Scenario",
    "ScenarioResult",
    "SimulationError",
    "Spec",
    "StepEvent",
    "UserError",
    "Variation",
    "__version__",
    "build_fmus",
    "check_scenario",
    "ensure_built",
    "export_scenario",
    "identify",
    "load_scenario",
    "read_record",
    "read_results",
    "run_rig_test",
    "run_scenarios",
    "run_sweep",
    "tune_controller",
    "write_record",
]

try:
    __version__ = metadata.version("flexjoint")
except metadata.PackageNotFoundError:  # a checkout that is not installed
    __version__ = "0+unknown"

_HOMES = {
    "Experiment": "flexjoint.cosim.master",
    "Master": "flexjoint.cosim.master",
    "SimulationError": "flexjoint.cosim.master",
    "StepEvent": "flexjoint.cosim.events",
    "NoiseEvent": "flexjoint.cosim.events",
    "export_scenario": "flexjoint.interop.ssp",
    "write_record": "flexjoint.identification.rig_test",
    "RigTest": "flexjoint.identification.rig_test",
    "run_rig_test": "flexjoint.identification.rig_test",
    "read_record": "flexjoint.identification.records",
    "identify": "flexjoint.identification.fit",
    "RunResult": "flexjoint.scenarios.runner",
    "Scenario": "flexjoint.scenarios.schema",
    "load_scenario": "flexjoint.scenarios.schema",
    "SavedResults": "flexjoint.scenarios.suite",
    "ScenarioResult": "flexjoint.scenarios.suite",
    "check_scenario": "flexjoint.scenarios.suite",
    "read_results": "flexjoint.scenarios.suite",
    "run_scenarios": "flexjoint.scenarios.suite",
    "Spec": "flexjoint.studies.sweep",
    "Variation": "flexjoint.studies.sweep",
    "run_sweep": "flexjoint.studies.sweep_run",
    "tune_controller": "flexjoint.studies.tuning_cases",
    "UserError": "flexjoint.errors",
    "build_fmus": "flexjoint.build",
    "ensure_built": "flexjoint.build",
}
"""Public name -> the module that defines it."""


def __getattr__(name: str) -> Any:
    """Import a public name from its module on first use."""
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'flexjoint' has no attribute {name!r}")
    value = getattr(importlib.import_module(home), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The public names, beside the module's own."""
    return sorted(set(globals()) | set(__all__))
