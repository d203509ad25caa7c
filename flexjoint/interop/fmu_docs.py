"""The ``documentation/index.html`` of each FMU, generated from its variable table.

One page per FMU: the model's description, its equations (the docstrings of the core
modules named by the spec, which carry the equation numbers of the paper), and a table of
every variable with its causality, variability, unit, start value and meaning.  The page is
plain HTML with no scripts or external files, so any FMI tool can show it.
"""

from __future__ import annotations

import ast
import html
from collections.abc import Mapping, Sequence
from pathlib import Path

__all__ = ["module_docstring", "render_index", "write_documentation"]

_STYLE = (
    "body{font-family:sans-serif;max-width:60em;margin:2em auto;line-height:1.4}"
    "table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:.2em .5em;"
    "text-align:left;vertical-align:top}pre{background:#f4f4f4;padding:.8em;"
    "white-space:pre-wrap}"
)
_HEADER = ("name", "causality", "variability", "unit", "start", "description")


def module_docstring(path: Path) -> str:
    """The docstring of a Python source file, read without importing it ("" if none)."""
    return ast.get_docstring(ast.parse(Path(path).read_text())) or ""


def render_index(model_name: str, description: str, variables: Sequence[tuple[str, ...]],
                 start_values: Mapping[str, float], equations: Sequence[str] = ()) -> str:
    """Return the HTML page of one FMU.

    Parameters
    ----------
    model_name, description : str
        Title and summary.
    variables : sequence of rows
        ``(name, causality, variability, unit, description)``.
    start_values : mapping
        Start values by name (an input or parameter without one starts at 0; outputs are
        computed, their cell is empty).
    equations : sequence of str
        Texts (docstrings) describing the equations, shown as preformatted blocks.

    Returns
    -------
    str
        A complete HTML5 document.
    """
    esc = html.escape
    rows = "\n".join(
        "<tr>" + "".join(f"<td>{esc(str(cell))}</td>" for cell in
                         (name, causality, variability, unit,
                          _start(causality, start_values.get(name, 0.0)), text)) + "</tr>"
        for name, causality, variability, unit, text in variables)
    head = "".join(f"<th>{h}</th>" for h in _HEADER)
    blocks = "\n".join(f"<pre>{esc(text)}</pre>" for text in equations if text)
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{esc(model_name)}</title><style>{_STYLE}</style></head><body>\n"
            f"<h1>{esc(model_name)}</h1>\n<p>{esc(description)}</p>\n"
            "<p>FMI 2.0 co-simulation FMU built by flexjoint with pythonfmu: the host "
            "needs Python 3 with numpy (see resources/requirements.txt). Values are SI.</p>\n"
            f"<h2>Variables</h2>\n<table>\n<tr>{head}</tr>\n{rows}\n</table>\n"
            f"<h2>Equations</h2>\n{blocks}\n</body></html>\n")


def _start(causality: str, value: float) -> str:
    return "" if causality == "output" else repr(float(value))


def write_documentation(folder: Path, model_name: str, description: str,
                        variables: Sequence[tuple[str, ...]], start_values: Mapping[str, float],
                        equation_sources: Sequence[Path] = ()) -> Path:
    """Write ``folder/index.html`` for one FMU; return the folder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    texts = [module_docstring(path) for path in equation_sources]
    page = render_index(model_name, description, variables, start_values, texts)
    (folder / "index.html").write_text(page, encoding="utf-8")
    return folder
