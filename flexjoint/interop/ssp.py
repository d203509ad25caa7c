"""SSP 1.0 export of one co-simulation experiment: ``SystemStructure.ssd`` and the FMUs.

The archive holds ``SystemStructure.ssd`` and each FMU under ``resources/``.  The SSD has one
component per instance with its connectors (every input, output and parameter, typed and
with units), the connections, the experiment's parameter values and held inputs as inline
parameter bindings, and the default experiment with the fixed step as the OSP annotation
that libcosim reads (``osp:FixedStepAlgorithm baseStepSize``, namespace
:data:`OSP_NAMESPACE`).  It knows FMI and SSP, not physics or scenarios.

SSP 1.0 has no signal sources and no time events.  An experiment with noise cannot be
exported: :func:`export_problems` says so and :func:`export_ssp` refuses.  Step events go
beside the archive, into a libcosim scenario file (``<archive>.events.json``: JSON of
``description``, ``defaults``, ``events`` of ``time``, ``model``, ``variable``, ``action``
``override`` and ``value``, and ``end``), which libcosim's scenario manager runs with the
archive (``CosimExecution.load_scenario``).  libcosim's fixed-step master is Jacobi: the
exported system runs like ``--ordering jacobi``.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Mapping
from pathlib import Path
from xml.etree import ElementTree as ET

from fmpy import read_model_description

from flexjoint.atomic import write_atomically
from flexjoint.build import FMU_DIR
from flexjoint.cosim.events import first_step_at
from flexjoint.cosim.master import Experiment
from flexjoint.cosim.names import split_name, values_of
from flexjoint.errors import UserError
from flexjoint.scenarios.schema import Run, Scenario

__all__ = ["NAMESPACES", "OSP_NAMESPACE", "events_path", "export_problems", "export_scenario",
           "export_ssp", "libcosim_events", "pick_run", "system_structure"]

OSP_NAMESPACE = "http://opensimulationplatform.com/SSP/OSPAnnotations"
NAMESPACES = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": OSP_NAMESPACE,
}
"""The prefixes are fixed: libcosim's parser matches ``ssd:``, ``ssv:``, ``osp:`` literally."""
OSP_ANNOTATION = "com.opensimulationplatform"
SSD_NAME = "SystemStructure.ssd"
_KINDS = ("input", "output", "parameter")
_TYPES = ("Real", "Integer", "Boolean", "String")
_BASE_UNIT = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

for _prefix, _uri in NAMESPACES.items():
    ET.register_namespace(_prefix, _uri)


def _tag(prefixed: str) -> str:
    prefix, name = prefixed.split(":")
    return f"{{{NAMESPACES[prefix]}}}{name}"


def _sub(parent: ET.Element, prefixed: str, **attrib: str) -> ET.Element:
    return ET.SubElement(parent, _tag(prefixed), attrib)


def export_problems(experiment: Experiment) -> list[str]:
    """What of the experiment SSP 1.0 cannot express (empty: it can be exported).

    Parameters
    ----------
    experiment : Experiment
        The experiment to export.

    Returns
    -------
    list of str
        One line per noise source (step events go into :func:`libcosim_events`).
    """
    return [f"noise on {n.variable} from {n.start} s cannot be exported: SSP 1.0 has no "
            "signal sources (remove the noise event to export the rest)"
            for n in experiment.noises]


def events_path(target: Path) -> Path:
    """Where the step events of the archive ``target`` go: ``X.ssp`` -> ``X.events.json``.

    Parameters
    ----------
    target : Path
        The archive.

    Returns
    -------
    Path
    """
    target = Path(target)
    return target.with_name(f"{target.stem}.events.json")


def libcosim_events(experiment: Experiment, name: str = "system") -> dict[str, object] | None:
    """The experiment's step events as a libcosim scenario (None when it has none).

    Each step becomes an ``override`` of its input from the communication point at which
    the master applies it (the first at or after the step's time), to the step's value.

    Parameters
    ----------
    experiment : Experiment
        The experiment.
    name : str
        Named in the scenario's description.

    Returns
    -------
    dict or None
        The JSON document libcosim's ``load_scenario`` reads.
    """
    if not experiment.steps:
        return None
    e = experiment
    events = []
    for step in sorted(e.steps, key=lambda event: event.time):
        instance, variable = split_name(step.variable)
        at = e.start_time + first_step_at(step.time, e.start_time, e.step_size) * e.step_size
        events.append({"time": at - e.start_time, "model": instance, "variable": variable,
                       "action": "override", "value": float(step.value)})
    return {"description": f"the step events of {name}", "defaults": {"action": "override"},
            "events": events, "end": e.stop_time - e.start_time}


def export_ssp(experiment: Experiment, target: Path, name: str = "system") -> Path:
    """Write the experiment as an SSP 1.0 archive, its step events beside it; return its path.

    With step events, :func:`events_path` of ``target`` receives them as a libcosim
    scenario (:func:`libcosim_events`); the archive is written first, and removed again if
    that file cannot be.

    Parameters
    ----------
    experiment : Experiment
        Instances (in stepping order), connections, parameters and held inputs, times.
    target : Path
        The ``.ssp`` file; it appears whole or not at all.
    name : str
        The name of the system structure and of its system.

    Raises
    ------
    ValueError
        If the experiment has something SSP 1.0 cannot express (see :func:`export_problems`).
    """
    problems = export_problems(experiment)
    if problems:
        raise ValueError("; ".join(problems))
    sources = _resource_names(experiment.instances)
    ssd = system_structure(experiment, sources, name)
    events = libcosim_events(experiment, name)

    def write(partial: Path) -> None:
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(SSD_NAME, ssd)
            for path, resource in sources.items():
                archive.write(path, resource)

    archive = write_atomically(target, write)
    if events is not None:
        text = json.dumps(events, indent=1) + "\n"
        try:
            write_atomically(events_path(target), lambda partial: partial.write_text(text))
        except BaseException:
            Path(archive).unlink(missing_ok=True)
            raise
    return archive


def system_structure(experiment: Experiment, sources: Mapping[Path, str],
                     name: str = "system") -> bytes:
    """The ``SystemStructure.ssd`` document of the experiment.

    Parameters
    ----------
    experiment : Experiment
        What to describe.
    sources : mapping
        FMU file (resolved) -> its path inside the archive (``resources/...``).
    name : str
        The name of the system structure and of its system.

    Returns
    -------
    bytes
        UTF-8 XML.
    """
    root = ET.Element(_tag("ssd:SystemStructureDescription"), {"version": "1.0", "name": name})
    system = _sub(root, "ssd:System", name=name)
    elements = _sub(system, "ssd:Elements")
    units: dict[str, object] = {}
    for instance, path in experiment.instances.items():
        md = read_model_description(str(path))
        units.update({u.name: u.baseUnit for u in md.unitDefinitions})
        _component(elements, instance, sources[Path(path).resolve()], md,
                   values_of(instance, {**experiment.parameters, **experiment.inputs}))
    if experiment.connections:
        connections = _sub(system, "ssd:Connections")
        for end, start in experiment.connections.items():
            (start_element, start_connector), (end_element, end_connector) = (
                split_name(start), split_name(end))
            _sub(connections, "ssd:Connection", startElement=start_element,
                 startConnector=start_connector, endElement=end_element,
                 endConnector=end_connector)
    _units(root, units)
    _default_experiment(root, experiment)
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _resource_names(instances: Mapping[str, str | Path]) -> dict[Path, str]:
    """Each FMU file once, as ``resources/<file name>`` (prefixed by the instance on a clash)."""
    names: dict[Path, str] = {}
    for instance, path in instances.items():
        path = Path(path).resolve()
        if path not in names:
            name = f"resources/{path.name}"
            taken = name in names.values()
            names[path] = f"resources/{instance}_{path.name}" if taken else name
    return names


def _component(elements: ET.Element, instance: str, source: str, md: object,
               values: Mapping[str, float]) -> None:
    component = _sub(elements, "ssd:Component", name=instance, source=source,
                     type="application/x-fmu-sharedlibrary", implementation="CoSimulation")
    variables = [v for v in md.modelVariables if v.causality in _KINDS and v.type in _TYPES]
    if variables:
        connectors = _sub(component, "ssd:Connectors")
        for v in variables:
            connector = _sub(connectors, "ssd:Connector", name=v.name, kind=v.causality)
            _sub(connector, f"ssc:{v.type}", **({"unit": v.unit} if v.unit else {}))
    if values:
        _parameter_binding(component, instance, values, {v.name: v for v in md.modelVariables})


def _parameter_binding(component: ET.Element, instance: str, values: Mapping[str, float],
                       variables: Mapping[str, object]) -> None:
    bindings = _sub(component, "ssd:ParameterBindings")
    binding = _sub(_sub(bindings, "ssd:ParameterBinding"), "ssd:ParameterValues")
    parameter_set = _sub(binding, "ssv:ParameterSet", version="1.0", name=f"{instance}_values")
    parameters = _sub(parameter_set, "ssv:Parameters")
    for name, value in values.items():
        variable = variables[name]
        typed = _sub(_sub(parameters, "ssv:Parameter", name=name), f"ssv:{variable.type}",
                     value=_literal(variable.type, value))
        if variable.type == "Real" and variable.unit:
            typed.set("unit", variable.unit)


def _literal(type_name: str, value: float) -> str:
    if type_name == "Boolean":
        return "true" if value else "false"
    if type_name == "Integer":
        return str(int(value))
    return repr(float(value))


def _units(root: ET.Element, units: Mapping[str, object]) -> None:
    if not units:
        return
    element = _sub(root, "ssd:Units")
    for name, base in sorted(units.items()):
        attrib = {k: str(getattr(base, k)) for k in _BASE_UNIT if getattr(base, k, 0)}
        if base is not None and base.factor != 1.0:
            attrib["factor"] = repr(float(base.factor))
        if base is not None and base.offset != 0.0:
            attrib["offset"] = repr(float(base.offset))
        _sub(_sub(element, "ssc:Unit", name=name), "ssc:BaseUnit", **attrib)


def _default_experiment(root: ET.Element, experiment: Experiment) -> None:
    default = _sub(root, "ssd:DefaultExperiment", startTime=repr(float(experiment.start_time)),
                   stopTime=repr(float(experiment.stop_time)))
    annotation = _sub(_sub(default, "ssd:Annotations"), "ssc:Annotation", type=OSP_ANNOTATION)
    _sub(_sub(annotation, "osp:Algorithm"), "osp:FixedStepAlgorithm",
         baseStepSize=repr(float(experiment.step_size)))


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
                        f"({', '.join(names)}); name the one to export")
    for run in scenario.runs:
        if run.name == name:
            return run
    raise UserError(f"{scenario.source}: runs: no run '{name}' (runs: {', '.join(names)})")


def export_scenario(path: Path, run_name: str | None = None, output: Path | None = None,
                    fmu_dir: Path = FMU_DIR) -> Path:
    """Export one run of a scenario file as an SSP 1.0 archive; return the archive's path.

    The run is turned into the master's experiment
    (:func:`flexjoint.scenarios.runner.experiment_for`), so the archive holds exactly the FMUs,
    wiring, parameter values and held inputs that ``flexjoint run`` uses; its step events go
    into the libcosim scenario file beside it (:func:`events_path`).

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

    Returns
    -------
    Path

    Raises
    ------
    UserError
        A bad scenario, an unknown run, or a run that SSP 1.0 cannot express (noise).
    """
    from flexjoint.scenarios.runner import experiment_for, prepare

    scenario, infos = prepare([path], Path(fmu_dir))[0]
    run = pick_run(scenario, run_name)
    experiment = experiment_for(scenario, run, infos[run.name])
    problems = export_problems(experiment)
    if problems:
        raise UserError(f"{scenario.source}: runs.{run.name}: " + "; ".join(problems))
    target = output or Path(f"{scenario.name}_{run.name}.ssp")
    return export_ssp(experiment, target, f"{scenario.name}_{run.name}")
