"""``flexjoint build``: bundle the cores into FMI 2.0 co-simulation FMUs with pythonfmu.

Each FMU carries its own copy of the code under a package name unique to the model and
to the content (``<Model>_<hash>``), so two FMUs, or two builds of one FMU, never share a
Python module in one process (pythonfmu imports by module name).  pythonfmu's own
``modelDescription.xml`` has no units and no ``InitialUnknowns``; :func:`complete_model_description`
adds units with their SI base units, ``InitialUnknowns`` and the default experiment, so
that ``fmpy validate`` reports nothing.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import logging
import shutil
import sys
import tempfile
import zipfile
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree as ET

import flexjoint.fmu as fmu_package
from flexjoint.atomic import write_atomically
from flexjoint.errors import UserError
from flexjoint.fmu.variable_table import VariableRow
from flexjoint.interop.fmu_docs import write_documentation
from flexjoint.params import ParameterSet, check_parameter_table, load_parameter_file

__all__ = [
    "FMU_DIR",
    "SPEC_FACTORIES",
    "FmuSpec",
    "baked_values",
    "build_fmu",
    "build_fmus",
    "build_script_fmu",
    "bundle_name",
    "bundle_name_in",
    "code_digest",
    "complete_model_description",
    "ensure_built",
    "is_current",
    "specs",
]

_log = logging.getLogger(__name__)

FMU_DIR = Path("fmus")
"""Where FMUs are written by default: ``fmus/`` in the current directory."""
SHELL_FILES = ("shell.py", "variable_table.py")
"""The FMI shell and the variable row: the modules of ``flexjoint.fmu`` beside its cores."""

DEFAULT_EXPERIMENT = {"startTime": "0.0", "stopTime": "10.0", "stepSize": "0.005"}

SI_BASE_UNITS: dict[str, dict[str, str]] = {
    "1": {},
    "s": {"s": "1"},
    "rad": {"rad": "1"},
    "rad/s": {"rad": "1", "s": "-1"},
    "A": {"A": "1"},
    "V": {"kg": "1", "m": "2", "s": "-3", "A": "-1"},
    "Ohm": {"kg": "1", "m": "2", "s": "-3", "A": "-2"},
    "H": {"kg": "1", "m": "2", "s": "-2", "A": "-2"},
    "N.m": {"kg": "1", "m": "2", "s": "-2"},
    "kg.m2": {"kg": "1", "m": "2"},
    "N.m/rad": {"kg": "1", "m": "2", "s": "-2", "rad": "-1"},
    "N.m.s/rad": {"kg": "1", "m": "2", "s": "-1", "rad": "-1"},
    "N.m/A": {"kg": "1", "m": "2", "s": "-2", "A": "-1"},
    "V.s/rad": {"kg": "1", "m": "2", "s": "-2", "A": "-1", "rad": "-1"},
    "V/rad": {"kg": "1", "m": "2", "s": "-3", "A": "-1", "rad": "-1"},
    "V.s2/rad": {"kg": "1", "m": "2", "s": "-1", "A": "-1", "rad": "-1"},
    "s/rad": {"s": "1", "rad": "-1"},
    "s2/rad": {"s": "2", "rad": "-1"},
}
"""Unit name -> exponents of the SI base units (the FMI 2.0 ``BaseUnit`` attributes)."""

Table = tuple[VariableRow, ...]

_CONTROLLER_EQUATIONS = ("controller/fuzzy_pid.py", "controller/fuzzy.py", "controller/pid.py")


@dataclass(frozen=True)
class FmuSpec:
    """What goes into one FMU.

    Attributes
    ----------
    model_name : str
        The FMU's model name and identifier.
    packages : tuple of str
        Core packages of :mod:`flexjoint.fmu` (``plant``, ``controller``, ``loop``,
        ``encoder``) bundled into the FMU beside the FMI shell.
    slave : str
        ``package.module`` of the slave class inside the bundle.
    variables : tuple of VariableRow
        The variable table.
    defaults : dict
        Parameter defaults, by name.
    validate : callable, optional
        Physical checks of a merged parameter set (returns problems).
    data_suffixes : tuple of str
        The files of a core package that are bundled.
    description : str
        One paragraph on the model, for its documentation page.
    equations : tuple of str
        Source files (paths inside :mod:`flexjoint.fmu`) whose docstrings give the model's
        equations, shown on its documentation page.
    parts : tuple of str
        Models whose tables of a parameter file also apply to this FMU (the loop FMU takes
        ``[FlexibleJointPlant]`` and ``[FuzzyPID]``; its own table wins).
    """

    model_name: str
    packages: tuple[str, ...]
    slave: str
    variables: Table
    defaults: dict[str, float]
    validate: Callable[[dict[str, float]], list[str]] | None = None
    data_suffixes: tuple[str, ...] = field(default=(".py", ".txt"))
    description: str = ""
    equations: tuple[str, ...] = ()
    parts: tuple[str, ...] = ()

    def parameter_names(self) -> list[str]:
        """The names of the FMU's parameters, in table order."""
        return [row.name for row in self.variables if row.causality == "parameter"]

    def equation_files(self) -> list[Path]:
        """The files named by :attr:`equations`, where this installation holds them."""
        return [fmu_source(path) for path in self.equations]


def fmu_source(path: str) -> Path:
    """The file ``path`` (``"plant/core.py"``, ``"shell.py"``) of :mod:`flexjoint.fmu`.

    The core packages may live elsewhere than under ``flexjoint/fmu/`` (a checkout keeps them
    in ``plant_src/`` and ``controller_src/``): each is found through its import.
    """
    package, _, name = path.rpartition("/")
    if not package:
        return Path(fmu_package.__file__).parent / name
    module = importlib.import_module(f"flexjoint.fmu.{package}")
    return Path(module.__file__).parent / name


def _plant_spec() -> FmuSpec:
    from flexjoint.fmu.plant import parameters, variables

    return FmuSpec(variables.MODEL_NAME, ("plant",), "plant.fmu_slave",
                   variables.VARIABLES, variables.START_VALUES, parameters.validate,
                   description=variables.DESCRIPTION, equations=("plant/core.py",))


def _pid_spec() -> FmuSpec:
    from flexjoint.fmu.controller import pid, variables

    return FmuSpec("PID", ("controller",), "controller.fmu_slave",
                   variables.PID_VARIABLES, variables.PID_DEFAULTS, pid.validate_parameters,
                   description=variables.PID_DESCRIPTION, equations=("controller/pid.py",))


def _fuzzy_pid_spec() -> FmuSpec:
    from flexjoint.fmu.controller import fuzzy_pid, variables

    return FmuSpec("FuzzyPID", ("controller",), "controller.fmu_slave",
                   variables.FUZZY_VARIABLES, variables.FUZZY_DEFAULTS,
                   fuzzy_pid.validate_fuzzy_pid_parameters,
                   description=variables.FUZZY_DESCRIPTION, equations=_CONTROLLER_EQUATIONS)


def _loop_spec() -> FmuSpec:
    from flexjoint.fmu.controller import variables as controller
    from flexjoint.fmu.loop import variables as loop
    from flexjoint.fmu.plant import variables as plant

    return FmuSpec(loop.MODEL_NAME, ("plant", "controller", "loop"), "loop.fmu_slave",
                   loop.loop_variables(plant.VARIABLES, controller.FUZZY_VARIABLES),
                   loop.loop_defaults(plant.START_VALUES, controller.FUZZY_DEFAULTS),
                   _validate_loop, description=loop.DESCRIPTION,
                   equations=("loop/closed_loop.py", "plant/core.py", *_CONTROLLER_EQUATIONS),
                   parts=(plant.MODEL_NAME, "FuzzyPID"))


def _encoder_spec() -> FmuSpec:
    from flexjoint.fmu.encoder import core, variables

    return FmuSpec(variables.MODEL_NAME, ("encoder",), "encoder.fmu_slave", variables.VARIABLES,
                   variables.DEFAULTS, core.validate, description=variables.DESCRIPTION,
                   equations=("encoder/core.py",))


def _validate_loop(values: dict[str, float]) -> list[str]:
    """The loop FMU's own checks (:func:`flexjoint.fmu.loop.variables.check_loop`)."""
    from flexjoint.fmu.controller.fuzzy_pid import validate_fuzzy_pid_parameters
    from flexjoint.fmu.loop.variables import check_loop
    from flexjoint.fmu.plant.parameters import DEFAULTS, validate

    return check_loop(values, list(DEFAULTS), validate, validate_fuzzy_pid_parameters)


SPEC_FACTORIES: dict[str, Callable[[], FmuSpec]] = {
    "FlexibleJointPlant": _plant_spec,
    "FuzzyPID": _fuzzy_pid_spec,
    "PID": _pid_spec,
    "FlexibleJointLoop": _loop_spec,
    "EncoderSpeed": _encoder_spec,
}
"""Every FMU that ``flexjoint build`` makes, by model name."""


def specs() -> dict[str, FmuSpec]:
    """Return the spec of every FMU, by model name."""
    return {name: factory() for name, factory in SPEC_FACTORIES.items()}


def _source_files(spec: FmuSpec) -> list[tuple[str, Path]]:
    """``(path in the bundle, file)`` of the shell files, then of each core package's files."""
    files = [(name, fmu_source(name)) for name in SHELL_FILES]
    for package in spec.packages:
        folder = fmu_source(f"{package}/__init__.py").parent
        files += [(f"{package}/{p.name}", p) for p in sorted(folder.iterdir())
                  if p.is_file() and p.suffix in spec.data_suffixes]
    return files


def code_digest(spec: FmuSpec) -> str:
    """A short hash of the FMU's code and data files."""
    digest = hashlib.sha256()
    for name, path in _source_files(spec):
        digest.update(name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:10]


def bundle_name(spec: FmuSpec, start_values: Mapping[str, float]) -> str:
    """``<Model>_<code hash>_<start values hash>``: unique per code and per baked values."""
    values = hashlib.sha256(json.dumps(dict(start_values), sort_keys=True).encode())
    return f"{spec.model_name}_{code_digest(spec)}_{values.hexdigest()[:6]}"


def _stage_bundle(spec: FmuSpec, staging: Path, bundle: str, starts: dict[str, float]) -> Path:
    """Write the bundle package and the pythonfmu entry script; return the entry script."""
    package = staging / bundle
    package.mkdir(parents=True)
    (package / "__init__.py").write_text(
        f'"""Code of the FMU {spec.model_name}, bundled by flexjoint build."""\n'
        "import os\nimport sys\n\n"
        "# numpy's OpenBLAS threads crash a C host at exit (docs/fmus.md, robustness)\n"
        "if 'numpy' not in sys.modules:\n"
        "    os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')\n"
    )
    for core in spec.packages:
        (package / core).mkdir()
    for name, path in _source_files(spec):
        shutil.copy2(path, package / name)
    (package / "start_values.json").write_text(json.dumps({spec.model_name: starts}, indent=1))
    for folder in (package, staging):  # resources/requirements.txt is what pythonfmu deploy reads
        (folder / "requirements.txt").write_text("numpy\n")
    write_documentation(staging.parent / "documentation", spec.model_name, spec.description,
                        spec.variables, starts, spec.equation_files())
    module, class_name = spec.slave, spec.model_name
    entry = staging / f"{bundle}_fmu.py"
    entry.write_text(
        f'"""pythonfmu entry point of the FMU {spec.model_name} (written by flexjoint build)."""\n'
        "import ctypes as _ctypes\n\n"
        "# pythonfmu 0.7 runs this file at every fmi2Instantiate with this module's namespace as\n"
        "# globals and then releases a reference to that namespace that it never took; without\n"
        "# this matching reference the namespace is freed and the next instance crashes.\n"
        "_ctypes.pythonapi.Py_IncRef(_ctypes.py_object(globals()))\n"
        f"from {bundle}.{module} import {class_name}  # noqa: E402, F401\n"
    )
    return entry


def build_fmu(spec: FmuSpec, out_dir: Path = FMU_DIR,
              start_values: Mapping[str, float] | None = None) -> Path:
    """Build ``out_dir/<model>.fmu`` with the given parameter start values baked in.

    The file appears atomically: a failed build leaves the previous FMU in place.
    """
    from pythonfmu import FmuBuilder

    starts = {**spec.defaults, **(start_values or {})}
    bundle = bundle_name(spec, starts)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{spec.model_name}.fmu"
    with tempfile.TemporaryDirectory(prefix="flexjoint_build_") as tmp:
        staging = Path(tmp) / "src"
        entry = _stage_bundle(spec, staging, bundle, starts)
        raw = FmuBuilder.build_FMU(entry, dest=Path(tmp) / "raw.fmu",
                                   project_files=[staging / bundle, staging / "requirements.txt"],
                                   documentation_folder=Path(tmp) / "documentation",
                                   canGetAndSetFMUstate=True, canSerializeFMUstate=True)
        _forget_modules(bundle)
        write_atomically(target, lambda partial: _rewrite_archive(Path(raw), partial,
                                                                  spec.variables))
    return target


def build_script_fmu(source: str, name: str, out_dir: Path) -> Path:
    """Build a plain pythonfmu FMU from the text of a slave script (test and baseline FMUs).

    ``source`` defines a ``pythonfmu.Fmi2Slave`` subclass called ``name``; the FMU is written
    to ``out_dir/<name>.fmu`` as pythonfmu makes it, without flexjoint's completion.
    """
    from pythonfmu import FmuBuilder

    with tempfile.TemporaryDirectory() as tmp:
        script = Path(tmp) / f"{name}.py"
        script.write_text(source)
        return Path(FmuBuilder.build_FMU(script, dest=out_dir))


def _forget_modules(bundle: str) -> None:
    """Drop the bundle's modules that pythonfmu imported into this process while building."""
    for name in [m for m in sys.modules if m == bundle or m.startswith(bundle + ".")
                 or m == f"{bundle}_fmu"]:
        del sys.modules[name]


def _rewrite_archive(raw: Path, target: Path, variables: Table) -> None:
    with zipfile.ZipFile(raw) as src, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            data = src.read(info.filename)
            if info.filename == "modelDescription.xml":
                data = complete_model_description(data, variables)
            dst.writestr(info.filename, data)


def complete_model_description(xml: bytes, variables: Table) -> bytes:
    """Add units, unit definitions, ``InitialUnknowns`` and the default experiment."""
    root = ET.fromstring(xml)
    units = {row.name: row.unit for row in variables}
    model_variables = root.find("ModelVariables")
    outputs = []
    for index, scalar in enumerate(model_variables.findall("ScalarVariable"), start=1):
        real = scalar.find("Real")
        unit = units.get(scalar.get("name"))
        if real is not None and unit:
            real.set("unit", unit)
        if scalar.get("causality") == "output":
            outputs.append(index)
    _insert_after(root, "CoSimulation", _unit_definitions(sorted(set(units.values()))))
    for old in root.findall("DefaultExperiment"):
        root.remove(old)
    _insert_before(root, "ModelVariables", ET.Element("DefaultExperiment", DEFAULT_EXPERIMENT))
    structure = root.find("ModelStructure")
    for old in structure.findall("InitialUnknowns"):
        structure.remove(old)
    if outputs:
        initial = ET.SubElement(structure, "InitialUnknowns")
        for index in outputs:
            ET.SubElement(initial, "Unknown", {"index": str(index), "dependencies": ""})
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _unit_definitions(names: Iterable[str]) -> ET.Element:
    element = ET.Element("UnitDefinitions")
    for name in names:
        if name not in SI_BASE_UNITS:
            raise ValueError(f"unit '{name}' has no SI definition in "
                             "flexjoint.build.SI_BASE_UNITS")
        unit = ET.SubElement(element, "Unit", {"name": name})
        ET.SubElement(unit, "BaseUnit", SI_BASE_UNITS[name])
    return element


def _insert_after(root: ET.Element, tag: str, element: ET.Element) -> None:
    children = list(root)
    position = next(i for i, child in enumerate(children) if child.tag == tag)
    root.insert(position + 1, element)


def _insert_before(root: ET.Element, tag: str, element: ET.Element) -> None:
    children = list(root)
    position = next(i for i, child in enumerate(children) if child.tag == tag)
    root.insert(position, element)


def baked_values(parameter_file: Path | None) -> ParameterSet:
    """Read and check a ``--params`` file against every FMU's parameters."""
    if parameter_file is None:
        return {}
    tables = load_parameter_file(parameter_file)
    all_specs = specs()
    result: ParameterSet = {}
    for model_name, table in tables.items():
        spec = all_specs.get(model_name)
        if spec is None:
            raise UserError(f"{parameter_file}: [{model_name}]: no FMU of that name "
                            f"(known: {', '.join(all_specs)})")
        known = {name: spec.defaults[name] for name in spec.parameter_names()}
        result[model_name] = check_parameter_table(
            str(parameter_file), model_name, table, known, spec.validate)
    return result


def bundle_name_in(fmu_path: Path) -> str | None:
    """The bundle package name inside a built FMU (it carries the source digest), or None."""
    try:
        with zipfile.ZipFile(fmu_path) as archive:
            module = archive.read("resources/slavemodule.txt").decode().strip()
    except (OSError, KeyError, zipfile.BadZipFile):
        return None
    return module.removesuffix("_fmu")


def is_current(spec: FmuSpec, fmu_path: Path) -> bool:
    """True when ``fmu_path`` was built from the present code (whatever values it bakes in)."""
    name = bundle_name_in(fmu_path)
    return name is not None and name.startswith(f"{spec.model_name}_{code_digest(spec)}_")


def ensure_built(out_dir: Path = FMU_DIR, models: Iterable[str] | None = None) -> dict[str, Path]:
    """Build the FMUs that are missing or outdated (with their default parameters).

    An FMU built from the present code with a parameter file (``flexjoint build --params``)
    counts as current: its baked values are kept.

    Parameters
    ----------
    out_dir : Path
        The folder of the FMUs (default ``fmus``).
    models : iterable of str, optional
        Model names (default: every FMU of :data:`SPEC_FACTORIES`).

    Returns
    -------
    dict
        Model name -> path of its FMU.

    Notes
    -----
    What it builds, and where, is logged (logger ``flexjoint.build``, level INFO); the
    ``flexjoint`` command prints it on stderr.
    """
    all_specs = specs()
    paths = {name: Path(out_dir) / f"{name}.fmu" for name in models or all_specs}
    missing = [name for name, path in paths.items() if not is_current(all_specs[name], path)]
    if missing:
        _log.info("building %s into %s/ (missing or outdated)",
                  ", ".join(f"{name}.fmu" for name in missing), Path(out_dir).resolve())
    for name in missing:
        build_fmu(all_specs[name], out_dir)
    return paths


def build_fmus(out_dir: Path = FMU_DIR, parameter_file: Path | None = None,
              models: Iterable[str] | None = None,
              on_built: Callable[[Path], object] | None = None) -> list[Path]:
    """Build every FMU (or the named ones) into ``out_dir``; return their paths.

    Parameters
    ----------
    out_dir : Path
        The folder to write ``<model>.fmu`` into (default ``fmus``).
    parameter_file : Path, optional
        A parameter file (one table per model) whose values become the FMUs' start values;
        it is read and checked once, before anything is built.
    models : iterable of str, optional
        Model names (default: every FMU of :data:`SPEC_FACTORIES`).
    on_built : callable, optional
        Called with each FMU's path as it is written (for a progress display).

    Returns
    -------
    list of Path

    Raises
    ------
    UserError
        A bad parameter file (a value outside any table, an impossible parameter ...).

    Examples
    --------
    >>> build_fmus("fmus", models=["PID"])  # doctest: +SKIP
    [PosixPath('fmus/PID.fmu')]
    """
    baked = baked_values(parameter_file)
    all_specs = specs()
    paths = []
    for name in list(models) if models else list(all_specs):
        paths.append(build_fmu(all_specs[name], out_dir, _start_values(all_specs[name], baked)))
        if on_built is not None:
            on_built(paths[-1])
    return paths


def _start_values(spec: FmuSpec, baked: ParameterSet) -> dict[str, float]:
    """The baked values of one FMU: those of its parts, then its own."""
    values: dict[str, float] = {}
    for model in (*spec.parts, spec.model_name):
        values.update(baked.get(model, {}))
    return values
