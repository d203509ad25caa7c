"""The HTML report of scenario tests: one self-contained file a person opens, offline.

The page holds the verdict table (scenario, run, requirement, measured, bound, pass/FAIL and
the detail of each failure), then for each scenario its metrics beside the paper's figures
and interactive plots (plotly, as ``fmpy.util.create_plotly_figure`` uses): drag to zoom,
double-click to reset, and buttons that jump to the start transient and to the first event,
where a 10 s run hides a 0.2 s response.  plotly.js is embedded in the page, so it loads
nothing from anywhere.
"""

from __future__ import annotations

import datetime
import html
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from flexjoint.atomic import write_text_atomically
from flexjoint.scenarios.assessment import Assessment, all_verdicts
from flexjoint.scenarios.metrics import METRIC_NAMES, metric_unit
from flexjoint.scenarios.verdicts import Verdict

__all__ = ["html_report", "write_html_report"]

TITLE = "flexjoint scenario tests"
HEADINGS = {"overshoot_pct": "overshoot", "rise_time_s": "rise time",
            "settling_time_s": "settling time", "steady_state_error_pct": "steady-state error",
            "iae": "IAE", "recovery_time_s": "recovery time",
            "max_deviation_pct": "max deviation", "rms_deviation_pct": "RMS deviation",
            "twist_peak_mrad": "twist peak", "twist_rms_mrad": "twist RMS",
            "effort_rms_v": "effort (RMS voltage change per step)"}
DISPLAY = {"rad/s": ("deg/s", 180.0 / math.pi)}
"""SI unit -> (unit shown in the plots, factor), as the PNG plots show speeds."""
SIGNALS = {"plant.omega2": "Speed of joint II (plant.omega2)",
           "plant.omega1": "Speed of joint I (plant.omega1)",
           "plant.e_a": "Armature voltage (plant.e_a)",
           "controller.e_a": "Voltage command (controller.e_a)"}
"""Titles of the plots of the shipped scenarios' signals (others: the signal's name)."""
START_WINDOW = 0.5
"""s: the span of the "start" view (the paper's Fig. 8 settles within it)."""
EVENT_WINDOW = (-0.1, 0.6)
"""s around the first event: the span of the "event" view."""

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 78em;
       padding: 0 1em; color: #222; }
h1 { margin-bottom: 0.2em; }
.summary { font-size: 1.15em; margin: 0.3em 0 1em 0; }
.badge { display: inline-block; padding: 0.1em 0.6em; border-radius: 0.3em; color: white;
         font-weight: bold; }
.badge.pass, td.verdict.pass { background: #2e7d32; }
.badge.fail, td.verdict.fail { background: #c62828; }
td.verdict { color: white; font-weight: bold; text-align: center; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em 0; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th { background: #f0f0f0; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
td.detail { font-size: 0.85em; color: #555; max-width: 34em; }
.paper { color: #666; font-size: 0.9em; }
section { border-top: 2px solid #ddd; margin-top: 1.5em; padding-top: 0.5em; }
.note { color: #666; }
.plot { width: 100%; height: 430px; }
"""


def html_report(assessments: Sequence[Assessment], title: str = TITLE) -> str:
    """The report as one HTML document (plotly.js inlined).

    Parameters
    ----------
    assessments : sequence of Assessment
        The judged scenarios.
    title : str
        The page's title and heading.

    Returns
    -------
    str
    """
    from plotly.offline import get_plotlyjs

    verdicts = all_verdicts(assessments)
    failed = sum(not v.passed for v in verdicts)
    state = "pass" if failed == 0 else "fail"
    stamp = datetime.datetime.now().astimezone().replace(microsecond=0).isoformat(sep=" ")
    parts = [
        "<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
        f"<title>{_e(title)}</title>", f"<style>{_STYLE}</style>",
        f"<script>{get_plotlyjs()}</script>", "</head>", "<body>",
        f"<h1>{_e(title)}</h1>",
        (f'<p class="summary"><span class="badge {state}" id="overall">'
         f"{'PASS' if failed == 0 else 'FAIL'}</span> {len(verdicts)} checks: "
         f"{len(verdicts) - failed} passed, {failed} failed &middot; "
         f"{len(assessments)} scenario(s) &middot; {_e(stamp)}</p>"),
        "<h2>Verdicts</h2>", _verdict_table(verdicts)]
    for number, assessment in enumerate(assessments):
        parts.append(_scenario_section(assessment, number))
    parts += ["</body>", "</html>"]
    return "\n".join(parts) + "\n"


def write_html_report(path: str | Path, assessments: Sequence[Assessment]) -> Path:
    """Write :func:`html_report` to ``path`` atomically (its folder created when missing).

    Parameters
    ----------
    path : str or Path
        The HTML file.
    assessments : sequence of Assessment
        The judged scenarios.

    Returns
    -------
    Path
    """
    return write_text_atomically(path, html_report(assessments))


def _e(text: object) -> str:
    return html.escape(str(text), quote=True)


def _verdict_table(verdicts: Sequence[Verdict]) -> str:
    if not verdicts:
        return '<p class="note">No requirement or baseline to check.</p>'
    rows = [('<table id="verdicts"><thead><tr><th>scenario</th><th>run</th>'
             "<th>requirement</th><th>measured</th><th>bound</th><th>verdict</th>"
             "<th>detail</th></tr></thead><tbody>")]
    for v in verdicts:
        state = "pass" if v.passed else "fail"
        rows.append(f'<tr class="{state}"><td><a href="#scenario-{_e(v.scenario)}">'
                    f"{_e(v.scenario)}</a></td><td>{_e(v.run)}</td><td>{_e(v.name)}</td>"
                    f'<td class="num">{_e(v.measured)}</td><td>{_e(v.bound)}</td>'
                    f'<td class="verdict {state}">{v.status}</td>'
                    f'<td class="detail">{_e(v.detail)}</td></tr>')
    rows.append("</tbody></table>")
    return "\n".join(rows)


def _scenario_section(assessment: Assessment, number: int) -> str:
    scenario = assessment.result.scenario
    results = assessment.result.runs
    parts = [f'<section id="scenario-{_e(scenario.name)}">',
             f"<h2>{_e(scenario.name)}</h2>",
             f"<p>{_e(scenario.description)}</p>" if scenario.description else "",
             (f'<p class="note">file {_e(scenario.source)} &middot; results in '
              f"{_e(assessment.result.folder)}</p>")]
    parts += [f'<p class="note">{_e(note)}</p>' for note in assessment.notes]
    parts.append(_metrics_table(scenario, results))
    for index, signal in enumerate(_plotted_signals(scenario, results)):
        parts.append(_plot(scenario, results, signal, f"plot-{number}-{index}"))
    parts.append("</section>")
    return "\n".join(p for p in parts if p)


def _metrics_table(scenario: Any, results: Sequence[Any]) -> str:
    columns = [m for m in METRIC_NAMES if any(m in r.metrics for r in results)]
    if not columns:
        return '<p class="note">No metrics (the scenario has no [metrics] output).</p>'
    output_unit = next((r.units[scenario.metrics_output] for r in results
                        if scenario.metrics_output in r.units), None)
    head = "".join(f"<th>{_e(HEADINGS.get(m, m))} [{_e(metric_unit(m, output_unit) or '?')}]"
                   "</th>"
                   for m in columns)
    rows = [(f'<table class="metrics"><thead><tr><th>run</th><th>controller</th>{head}'
             "</tr></thead><tbody>")]
    for result in results:
        cells = []
        for metric in columns:
            value = result.metrics.get(metric)
            if metric not in result.metrics:
                text = ""
            elif value is None or not math.isfinite(value):
                text = "never"
            else:
                text = f"{value:.4g}"
            paper = result.run.paper.get(metric)
            if paper is not None:
                text += f' <span class="paper">(paper: {paper:g})</span>'
            cells.append(f'<td class="num">{text}</td>')
        rows.append(f"<tr><td>{_e(result.run.label)}</td><td>{_e(result.controller or '-')}"
                    f"</td>{''.join(cells)}</tr>")
    rows.append("</tbody></table>")
    if any(r.run.paper for r in results):
        rows.append('<p class="note">In brackets: the paper\'s figure (section 5).</p>')
    return "\n".join(rows)


def _plotted_signals(scenario: Any, results: Sequence[Any]) -> list[str]:
    recorded = {name for r in results for name in r.rows.dtype.names}
    wanted = [scenario.metrics_output, *scenario.judged_signals(), "plant.omega2", "plant.e_a"]
    return [s for s in dict.fromkeys(wanted) if s and s in recorded]


def _plot(scenario: Any, results: Sequence[Any], signal: str, div_id: str) -> str:
    import plotly.graph_objects as go
    import plotly.io as pio

    si_unit = next((r.units[signal] for r in results if signal in r.units), None)
    unit, factor = DISPLAY.get(si_unit, (si_unit, 1.0))
    figure = go.Figure()
    traces = []
    for result in results:
        if signal in result.rows.dtype.names:
            t = np.asarray(result.rows["time"], float)
            y = np.asarray(result.rows[signal], float) * factor
            traces.append((t, y))
            figure.add_trace(go.Scatter(
                x=t, y=y, mode="lines", name=result.run.label,
                line={"shape": "hv"} if signal.endswith(".e_a") else {}))
    if signal == scenario.metrics_output and scenario.setpoint is not None:
        r = scenario.setpoint.value * factor
        figure.add_hrect(y0=0.98 * r, y1=1.02 * r, fillcolor="grey", opacity=0.15,
                         line_width=0, layer="below")
        figure.add_hline(y=r, line={"color": "grey", "dash": "dot"},
                         annotation_text="setpoint (+-2 % band shaded)",
                         annotation_position="bottom right")
    for requirement in scenario.requirements:
        if requirement.signal == signal:
            for bound in (requirement.low, requirement.high):
                if bound is not None:
                    figure.add_hline(y=bound * requirement.factor * factor,
                                     line={"color": "#c62828", "dash": "dash", "width": 1},
                                     annotation_text=f"{requirement.name}",
                                     annotation_position="top left")
    events = _events(results)
    for when, text in events:
        figure.add_vline(x=when, line={"color": "black", "dash": "dash", "width": 1},
                         annotation_text=text, annotation_position="top right")
    figure.update_layout(
        title={"text": f"{SIGNALS.get(signal, signal)}: every run of {scenario.name}",
               "x": 0, "xanchor": "left", "y": 0.97},
        xaxis_title="time [s]", yaxis_title=f"{signal} [{unit or '?'}]",
        template="plotly_white", margin={"t": 90, "r": 20}, hovermode="x unified",
        legend={"orientation": "h", "yanchor": "top", "y": -0.18, "x": 0},
        updatemenus=[_views(scenario, events, traces)])
    return pio.to_html(figure, full_html=False, include_plotlyjs=False, div_id=div_id,
                       default_width="100%", default_height="430px",
                       config={"displaylogo": False, "scrollZoom": True, "responsive": True})


def _events(results: Sequence[Any]) -> list[tuple[float, str]]:
    events: dict[tuple[float, str], None] = {}
    for result in results:
        for step in result.run.steps:
            unit = result.units.get(step.variable)
            what = "load step" if step.variable.endswith(".tau_d2") else "step"
            events[(step.time, f"{what}: {step.variable} = {step.value:g}"
                               + (f" {unit}" if unit else ""))] = None
        for noise in result.run.noises:
            events[(noise.start, f"noise on {noise.variable} from here")] = None
    return sorted(events)


def _views(scenario: Any, events: Sequence[tuple[float, str]],
           traces: Sequence[tuple[np.ndarray, np.ndarray]]) -> dict[str, Any]:
    """Buttons that set the axes: the whole run, the start, the first event (the value axis
    fitted to the curves in that span)."""
    start, stop = scenario.start_time, scenario.stop_time
    spans = [("whole run", [start, stop]),
             (f"start ({start:g}-{min(stop, start + START_WINDOW):g} s)",
              [start, min(stop, start + START_WINDOW)])]
    if events:
        when = events[0][0]
        span = [max(start, when + EVENT_WINDOW[0]), min(stop, when + EVENT_WINDOW[1])]
        spans.append((f"first event ({span[0]:g}-{span[1]:g} s)", span))
    buttons = [{"label": label, "method": "relayout",
                "args": [{"xaxis.range": span, "yaxis.range": _value_range(traces, span)}]}
               for label, span in spans]
    return {"type": "buttons", "direction": "right", "x": 1, "y": 1.02, "xanchor": "right",
            "yanchor": "bottom", "showactive": False, "buttons": buttons}


def _value_range(traces: Sequence[tuple[np.ndarray, np.ndarray]], span: Sequence[float]
                 ) -> list[float]:
    """The value axis that shows every curve over ``span``, with a margin of 5 %."""
    inside = [y[(t >= span[0] - 1e-9) & (t <= span[1] + 1e-9)] for t, y in traces]
    values = np.concatenate([v for v in inside if len(v)] or [np.zeros(1)])
    low, high = float(values.min()), float(values.max())
    margin = 0.05 * (high - low) or 0.05 * abs(high) or 1.0
    return [low - margin, high + margin]
