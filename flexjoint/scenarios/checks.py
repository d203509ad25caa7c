"""Checking a scenario against its FMUs: each FMU found, each variable there, of the right kind.

A scenario names its FMUs by model name (an FMU that ``flexjoint build`` makes, found in the
FMU folder) or by a path to any FMI 2.0 co-simulation ``.fmu`` (relative to the scenario
file).  :func:`check_against_fmus` returns every problem, each naming the file and key.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from fmpy import read_model_description

from flexjoint.build import SPEC_FACTORIES, specs
from flexjoint.cosim.names import instance_of, split_name, values_of
from flexjoint.scenarios.baselines import check_baseline
from flexjoint.scenarios.requirements import check_requirements
from flexjoint.scenarios.schema import Run, Scenario, VarRef

__all__ = ["FmuInfo", "buildable_models", "check_against_fmus", "fmu_path"]

STEADY_STATE_MODEL = "FlexibleJointPlant"
"""The model whose steady-state voltage ``steady_state_input`` uses (flexjoint.fmu.plant.core)."""


@dataclass(frozen=True)
class FmuInfo:
    """What the checks and the runner need of one FMU file.

    Attributes
    ----------
    path : Path
        The FMU file.
    model_name : str
        Its model name.
    variables : dict
        Variable name -> (causality, type, unit or None, start or None).
    """

    path: Path
    model_name: str
    variables: dict[str, tuple[str, str, str | None, float | None]]

    @classmethod
    def read(cls, path: Path) -> FmuInfo:
        """Read the model description of an FMI 2.0 co-simulation FMU (ValueError if not)."""
        md = read_model_description(str(path))
        if md.fmiVersion != "2.0" or md.coSimulation is None:
            raise ValueError(f"{path} is not an FMI 2.0 co-simulation FMU")
        variables = {}
        for v in md.modelVariables:
            start = float(v.start) if v.type == "Real" and v.start is not None else None
            variables[v.name] = (v.causality, v.type, v.unit, start)
        return cls(Path(path), md.modelName, variables)

    def start_values(self, causality: str = "parameter") -> dict[str, float]:
        """The start values of the Real variables of one causality, by name."""
        return {name: start for name, (c, _t, _u, start) in self.variables.items()
                if c == causality and start is not None}


def fmu_path(fmu: str, scenario_dir: Path, fmu_dir: Path) -> Path | None:
    """The file an ``fmus`` entry names: a built model in ``fmu_dir`` or a ``.fmu`` path.

    Parameters
    ----------
    fmu : str
        A model name of ``flexjoint build`` or a path ending in ``.fmu``.
    scenario_dir, fmu_dir : Path
        The folder of the scenario file (for relative paths) and the FMU folder.

    Returns
    -------
    Path or None
        None when the entry names no known model and no existing file.
    """
    if fmu.endswith(".fmu"):
        path = Path(fmu) if Path(fmu).is_absolute() else scenario_dir / fmu
        return path if path.is_file() else None
    if fmu in SPEC_FACTORIES:
        return Path(fmu_dir) / f"{fmu}.fmu"
    return None


def buildable_models(scenarios: Iterable[Scenario]) -> list[str]:
    """The models of ``flexjoint build`` that the scenarios use, in order of appearance."""
    names = [fmu for s in scenarios for run in s.runs for fmu in run.fmus.values()
             if fmu in SPEC_FACTORIES]
    return list(dict.fromkeys(names))


def check_against_fmus(scenario: Scenario, fmu_dir: Path
                       ) -> tuple[dict[str, dict[str, FmuInfo]], list[str]]:
    """Check every FMU and variable a scenario names; return each run's FMUs and the problems.

    Parameters
    ----------
    scenario : Scenario
        A scenario that passed :func:`flexjoint.scenarios.schema.parse_scenario`.
    fmu_dir : Path
        Where the built FMUs are.

    Returns
    -------
    tuple of (dict, list of str)
        Run name -> instance -> :class:`FmuInfo`, and the problems (``FILE: KEY: ...``).
    """
    checker = _Checker(scenario, Path(fmu_dir))
    runs = {run.name: checker.fmus_of(run) for run in scenario.runs}
    if not checker.problems:
        for run in scenario.runs:
            checker.check_run(run, runs[run.name])
        checker.check_record(runs)
        checker.problems += check_requirements(scenario, runs) + check_baseline(scenario, runs)
    return runs, list(dict.fromkeys(checker.problems))


class _Checker:
    def __init__(self, scenario: Scenario, fmu_dir: Path) -> None:
        self.scenario = scenario
        self.fmu_dir = fmu_dir
        self.problems: list[str] = []
        self.cache: dict[Path, FmuInfo | str] = {}

    def problem(self, key: str, text: str) -> None:
        self.problems.append(f"{self.scenario.source}: {key}: {text}")

    def fmus_of(self, run: Run) -> dict[str, FmuInfo]:
        infos = {}
        for instance, fmu in run.fmus.items():
            key = self.scenario.fmu_keys.get((run.name, instance)) or \
                self.scenario.fmu_keys[(None, instance)]
            info = self.info(fmu, key)
            if info is not None:
                infos[instance] = info
        return infos

    def info(self, fmu: str, key: str) -> FmuInfo | None:
        path = fmu_path(fmu, self.scenario.source.parent, self.fmu_dir)
        if path is None:
            self.problem(key, f"unknown FMU '{fmu}' (models: {', '.join(SPEC_FACTORIES)}; "
                         "or the path of a .fmu file)")
            return None
        if path not in self.cache:
            try:
                self.cache[path] = FmuInfo.read(path)
            except Exception as exc:  # noqa: BLE001 - any unreadable file is a user error
                self.cache[path] = f"cannot read the FMU {path} ({exc})"
        found = self.cache[path]
        if isinstance(found, str):
            self.problem(key, found)
            return None
        return found

    def check_run(self, run: Run, infos: Mapping[str, FmuInfo]) -> None:
        for ref in self.scenario.refs:
            if ref.run in (None, run.name) and instance_of(ref.name) in infos:
                self.check_ref(ref, infos)
        if run.steady_state_input:
            owner = infos[instance_of(run.steady_state_input)]
            if owner.model_name != STEADY_STATE_MODEL:
                self.problem(f"runs.{run.name}.steady_state_input",
                             f"needs an instance of {STEADY_STATE_MODEL} (it is "
                             f"{owner.model_name})")
        self.check_physics(run, infos)

    def check_ref(self, ref: VarRef, infos: Mapping[str, FmuInfo]) -> None:
        instance, variable = split_name(ref.name)
        info = infos[instance]
        if variable not in info.variables:
            self.problem(ref.key, f"'{ref.name}': {info.model_name} has no variable "
                         f"'{variable}'")
            return
        causality, kind, unit, _ = info.variables[variable]
        if kind != "Real":
            self.problem(ref.key, f"'{ref.name}' is {kind}; the master exchanges Real only")
        elif ref.causality and causality != ref.causality:
            self.problem(ref.key, f"'{ref.name}' is {_article(causality)} {causality}, not "
                         f"{_article(ref.causality)} {ref.causality}"
                         + (" (a connection reads input = \"output\")"
                            if ref.key.startswith("connections") else ""))
        elif ref.unit and unit and ref.unit != unit:
            self.problem(ref.key, f"the unit given is in {ref.unit}, but '{ref.name}' is in "
                         f"{unit}")

    def check_record(self, runs: Mapping[str, Mapping[str, FmuInfo]]) -> None:
        for ref in self.scenario.refs:
            if ref.run != "*":
                continue
            instance, variable = split_name(ref.name)
            owners = [infos[instance] for infos in runs.values() if instance in infos]
            if owners and not any(variable in info.variables for info in owners):
                self.problem(ref.key, f"'{ref.name}': no run's FMU of '{instance}' has "
                             f"a variable '{variable}'")

    def check_physics(self, run: Run, infos: Mapping[str, FmuInfo]) -> None:
        """Impossible parameters of the models of ``flexjoint build`` (J2 <= 0 ...)."""
        known = specs()
        for instance, info in infos.items():
            spec = known.get(info.model_name)
            if spec is None or spec.validate is None:
                continue
            parameters = {name for name, (causality, *_) in info.variables.items()
                          if causality == "parameter"}
            given = {k: v for k, v in values_of(instance, run.parameters).items()
                     if k in parameters}  # the others: said already
            merged = {**info.start_values(), **given}
            for problem in spec.validate(merged):
                name = f"{instance}.{problem.split(' ', 1)[0]}"
                self.problem(self.key_of(name, run), problem)

    def key_of(self, name: str, run: Run) -> str:
        keys = [ref.key for ref in self.scenario.refs
                if ref.name == name and ref.run in (None, run.name)
                and ".parameters." in f".{ref.key}"]
        return keys[-1] if keys else f"runs.{run.name}.parameters"


def _article(word: str) -> str:
    """``a`` or ``an`` before ``word`` (an input, an output, a parameter)."""
    return "an" if word[:1] in ("a", "e", "i", "o", "u") else "a"
