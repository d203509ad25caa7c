"""JUnit XML of scenario tests, the format Jenkins, GitLab and GitHub Actions display.

One ``testsuite`` per scenario, one ``testcase`` per run x requirement and per run x
baseline signal (``classname`` ``SCENARIO.RUN``, ``name`` the check's name); a failing check
has a ``failure`` element whose ``message`` reads ``measured M against B`` and whose text is
the detail (the first and the worst time outside, the value and the allowed band).
"""

from __future__ import annotations

import datetime
import socket
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

from flexjoint.atomic import write_text_atomically
from flexjoint.scenarios.assessment import Assessment

__all__ = ["junit_xml", "write_junit"]


def junit_xml(assessments: Sequence[Assessment], name: str = "flexjoint test") -> str:
    """The JUnit XML document of some scenario tests.

    Parameters
    ----------
    assessments : sequence of Assessment
        The judged scenarios.
    name : str
        The ``testsuites`` element's name.

    Returns
    -------
    str
        UTF-8 XML with its declaration.
    """
    stamp = datetime.datetime.now(datetime.UTC).replace(microsecond=0).isoformat()
    verdicts = [v for a in assessments for v in a.verdicts]
    root = ET.Element("testsuites", {
        "name": name, "tests": str(len(verdicts)),
        "failures": str(sum(not v.passed for v in verdicts)), "errors": "0",
        "time": f"{sum(a.seconds for a in assessments):.3f}"})
    for assessment in assessments:
        scenario = assessment.result.scenario
        suite = ET.SubElement(root, "testsuite", {
            "name": scenario.name, "tests": str(len(assessment.verdicts)),
            "failures": str(sum(not v.passed for v in assessment.verdicts)), "errors": "0",
            "skipped": "0", "time": f"{assessment.seconds:.3f}", "timestamp": stamp,
            "hostname": socket.gethostname(), "file": str(scenario.source)})
        properties = ET.SubElement(suite, "properties")
        ET.SubElement(properties, "property", {"name": "description",
                                               "value": scenario.description})
        ET.SubElement(properties, "property", {"name": "results",
                                               "value": str(assessment.result.folder)})
        for verdict in assessment.verdicts:
            case = ET.SubElement(suite, "testcase", {
                "classname": f"{verdict.scenario}.{verdict.run}", "name": verdict.name,
                "time": "0"})
            if not verdict.passed:
                failure = ET.SubElement(case, "failure", {
                    "message": f"measured {verdict.measured} against {verdict.bound}",
                    "type": verdict.kind})
                failure.text = verdict.detail
        if assessment.notes:
            ET.SubElement(suite, "system-out").text = "\n".join(assessment.notes)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, "unicode") + "\n"


def write_junit(path: str | Path, assessments: Sequence[Assessment]) -> Path:
    """Write :func:`junit_xml` to ``path`` atomically (its folder created when missing).

    Parameters
    ----------
    path : str or Path
        The XML file.
    assessments : sequence of Assessment
        The judged scenarios.

    Returns
    -------
    Path
    """
    return write_text_atomically(path, junit_xml(assessments))
