"""``flexjoint test --html``: one self-contained report, read as HTML and opened in Chromium.

The structure test reads the file with lxml (the verdicts match the JUnit XML written by the
same run; nothing is loaded from elsewhere).  The browser test opens it in a real headless
Chromium (Debian's ``chromium``, which ``.ci/run`` installs): no console error, no request
but the file itself, the verdicts and run names in the rendered DOM, interactive plots whose
buttons zoom into the transient, and a screenshot that is not blank.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from headless_chromium import chromium_binary, open_page
from junitparser import JUnitXml
from lxml import html as lxml_html
from PIL import Image

from flexjoint.cli.main import main

ROOT = Path(__file__).resolve().parents[1]

SCENARIO = """\
name = "report_case"
description = "joint II speed step, then a load step (report test)"
stop_time = 1.0
step_size = 0.005

[fmus]
controller = "FuzzyPID"
plant = "FlexibleJointPlant"

[connections]
plant.e_a = "controller.e_a"
controller.omega2 = "plant.omega2"
controller.omega1 = "plant.omega1"

[inputs]
plant.tau_d2 = 0.0

[setpoint]
input = "controller.omega_ref"
value = 2000.0
unit = "deg/s"

[metrics]
output = "plant.omega2"

[[events]]
type = "step"
input = "plant.tau_d2"
time = 0.5
value = -1.0e-3

[runs.fuzzy_pid]
label = "fuzzy PID"
fmus.controller = "FuzzyPID"
paper = { settling_time_s = 0.5 }

[runs.pid]
label = "PID"
fmus.controller = "PID"

[[requirements]]
metric = "settling_time_s"
max = 0.5

[[requirements]]
name = "below 20 V"
runs = ["pid"]
signal = "plant.e_a"
max = 20.0
unit = "V"
"""


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> tuple[Path, Path]:
    """The HTML report and the JUnit XML of one ``flexjoint test`` run (one check fails)."""
    folder = tmp_path_factory.mktemp("report")
    path = folder / "report_case.toml"
    path.write_text(SCENARIO)
    page, xml = folder / "report.html", folder / "report.xml"
    status = main(["test", str(path), "-o", str(folder / "out"), "--fmu-dir", str(fmu_dir),
                   "--html", str(page), "--junit", str(xml)])
    assert status == 1
    return page, xml


def test_report_holds_the_verdicts_and_loads_nothing_from_elsewhere(report) -> None:
    page, xml = report
    tree = lxml_html.parse(str(page))
    rows = tree.xpath('//table[@id="verdicts"]/tbody/tr')
    cases = list(next(iter(JUnitXml.fromfile(str(xml)))))
    seen = [(r.xpath("td")[1].text_content(), r.xpath("td")[2].text_content(),
             r.xpath("td")[5].text_content()) for r in rows]
    assert seen == [(c.classname.split(".")[1], c.name, "pass" if c.is_passed else "FAIL")
                    for c in cases]
    assert [s[2] for s in seen] == ["pass", "pass", "FAIL"]
    assert tree.xpath('//*[@id="overall"]')[0].text_content() == "FAIL"
    failing = rows[2].xpath("td")[6].text_content()
    assert failing.startswith("plant.e_a outside <= 20 V in ") and "first at" in failing
    metrics = tree.xpath('//section[@id="scenario-report_case"]//table[@class="metrics"]')[0]
    assert "(paper: 0.5)" in metrics.text_content()
    assert tree.xpath("//script[@src] | //link[@href] | //img[@src] | //iframe")== []
    assert len(tree.xpath('//div[contains(@class, "plotly-graph-div")]')) == 2
    assert page.stat().st_size > 3_000_000  # plotly.js is inside


@pytest.mark.slow
@pytest.mark.skipif(chromium_binary() is None,
                    reason="Debian's chromium is not installed (apt-get install chromium; "
                           ".ci/run installs it)")
def test_report_in_a_real_browser(report, tmp_path) -> None:
    page, _ = report
    probes = {
        "plots": "document.querySelectorAll('.js-plotly-plot').length",
        "drawn": "document.querySelectorAll('.js-plotly-plot .main-svg').length",
        "traces": "Array.from(document.querySelectorAll('.js-plotly-plot'))"
                  ".map(d => d.data.length)",
        "zoomed": """(() => {
            const plot = document.querySelector('.js-plotly-plot');
            const buttons = plot.querySelectorAll('.updatemenu-button');
            buttons[1].dispatchEvent(new MouseEvent('click', {bubbles: true}));
            const start = plot.layout.xaxis.range.slice();
            buttons[2].dispatchEvent(new MouseEvent('click', {bubbles: true}));
            return [buttons.length, start, plot.layout.xaxis.range.slice(),
                    plot.layout.yaxis.range.slice()];
        })()""",
    }
    visit = open_page(page.as_uri(), probes)
    assert visit.errors == []
    assert visit.requests == [page.as_uri()]  # nothing but the file itself
    assert visit.probes["plots"] == 2 and visit.probes["drawn"] >= 2
    assert visit.probes["traces"] == [2, 2]
    count, start, event, values = visit.probes["zoomed"]
    assert count == 3 and start == [0, 0.5] and event == [0.4, 1.0]
    assert 1800 < values[0] < 1960 and 2000 < values[1] < 2100  # fitted to the dip
    for text in ("fuzzy_pid", "pid", "settling_time_s<=0.5", "below 20 V", "FAIL", "pass",
                 "report_case", "fuzzy PID"):
        assert text in visit.text, text
    shot = tmp_path / "report.png"
    shot.write_bytes(visit.screenshot)
    image = np.asarray(Image.open(io.BytesIO(visit.screenshot)).convert("RGB"))
    assert image.shape[0] > 500 and image.shape[1] > 1000
    ink = np.any(image < 200, axis=2).mean()  # darker than the page's light greys
    assert ink > 0.02, f"screenshot {shot} is nearly blank ({ink:.1%} ink)"
    colours = len(np.unique(image.reshape(-1, 3)[::7], axis=0))
    assert colours > 50  # text, the verdict badges and the plotted curves


@pytest.mark.slow
@pytest.mark.skipif(chromium_binary() is None,
                    reason="Debian's chromium is not installed (apt-get install chromium; "
                           ".ci/run installs it)")
def test_the_browser_check_sees_errors_and_requests(tmp_path) -> None:
    page = tmp_path / "broken.html"
    page.write_text('<!DOCTYPE html><html><body><p>broken</p>'
                    '<img src="http://127.0.0.1:9/missing.png">'
                    '<script>console.error("logged error"); undefinedFunction();</script>'
                    "</body></html>")
    visit = open_page(page.as_uri(), {})
    assert any("logged error" in e for e in visit.errors), visit.errors
    assert any("undefinedFunction" in e for e in visit.errors), visit.errors
    assert "http://127.0.0.1:9/missing.png" in visit.requests
