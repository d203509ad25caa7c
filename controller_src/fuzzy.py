"""The fuzzy inference engine of section 4 of the paper (Table 1, eqs. 15-22).

Two inputs on the universe of discourse [-3, 3] of eq. (18): the speed deviation ``x`` (Table 1's
rows) and its rate ``y`` (Table 1's columns). Each has the seven fuzzy sets NB, NM, NS, Z, PS,
PM, PB centred at -3, -2, ..., 3: NM..PM are triangles whose feet are the neighbouring centres,
NB and PB are Gaussians centred at -3 and +3 with sigma 0.4247 (they cross their neighbours at
0.5, as the triangles do). A Gaussian is a full Gaussian on the whole real line: its tail is
small but nonzero at every other centre, and the engine keeps it.

Inference (eqs. 19-22): rule ``(i, j)`` of Table 1 fires with the strength
``w_ij = min(mu_i(x), mu_j(y))``; its output is the centre of its consequent set (-3..3); each
output is the centre average ``y* = sum(w_ij * ybar_ij) / sum(w_ij)`` of eq. (22) over all 49
rules. At most four sets of an input have a nonzero membership (NB, PB and the two triangles
around it), so :func:`infer` sums, row by row, the 16 rules of those four sets of each input (a
triangle that is absent or ends at the input takes part with membership 0.0).  The rules left
out, and the zero-strength ones taken along, add exactly nothing: a running sum that starts at
+0.0 never becomes -0.0, and adding +-0.0 to it changes no bit.  Every nonzero strength,
however small, is kept, so the result is the exact eq. (22).

Both inputs are clipped to [-3, 3] before inference: eq. (18) ends the universe at +-3, so an
input beyond it is read as the edge value (the quantisation factors of the controller decide
how far that is). :func:`membership` itself does not clip.

Only the standard library and numpy are used (this module runs inside an FMU). The rule table is
read once, at import, from ``table1.txt`` beside this file.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

__all__ = [
    "CENTRES",
    "RULE_LABELS",
    "RULE_TABLE",
    "SET_NAMES",
    "SIGMA",
    "TABLE1_PATH",
    "TABLE_LABELS",
    "infer",
    "infer_grid",
    "load_rule_table",
    "membership",
]

SET_NAMES: tuple[str, ...] = ("NB", "NM", "NS", "Z", "PS", "PM", "PB")
"""Names of the seven fuzzy sets, in order of their centres."""

TABLE_LABELS: tuple[str, ...] = ("NB", "NM", "NS", "0", "PS", "PM", "PB")
"""The same sets as Table 1 prints them ("0" for Z)."""

CENTRES: tuple[float, ...] = (-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0)
"""Centres of the seven sets (eq. 18); also the crisp outputs of the rules' consequents."""

SIGMA = 0.4247
"""Standard deviation of the Gaussian sets NB and PB."""

TABLE1_PATH = Path(__file__).with_name("table1.txt")
"""The text transcription of Table 1 that the engine loads."""

_LIMIT = 3.0
_GAUSS_K = 1.0 / (2.0 * SIGMA * SIGMA)
_ABSENT = 3  # the set index given to a triangle that is not there (its membership is 0.0)
_GAUSSIAN = np.array([True, False, False, False, False, False, True])
_CHUNK = 65536

Cell = tuple[str, str, str]


def load_rule_table(path: Path = TABLE1_PATH) -> tuple[tuple[Cell, ...], ...]:
    """Read Table 1 from its text transcription.

    Parameters
    ----------
    path : Path
        A text table: ``#`` comment lines, a header row (a corner token, then the rate labels
        NB NM NS 0 PS PM PB), then seven rows, each a deviation label and seven cells
        ``dKp,dKi,dKd`` in Table 1's labels.

    Returns
    -------
    tuple
        ``labels[i][j] == (dKp, dKi, dKd)``: the consequents of the rule for deviation set
        ``i`` and rate set ``j`` (0 = NB ... 6 = PB), as printed ("0" for Z).

    Raises
    ------
    ValueError
        If the file is not such a table; the message names the file and the line.
    """
    rows = [
        (number, line.split())
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if len(rows) != 8:
        raise ValueError(f"{path}: expected a header row and 7 rule rows, found {len(rows)} rows")
    number, header = rows[0]
    if tuple(header[1:]) != TABLE_LABELS:
        raise ValueError(f"{path} line {number}: header must list {' '.join(TABLE_LABELS)}")
    return tuple(
        _parse_row(tokens, label, f"{path} line {number}")
        for (number, tokens), label in zip(rows[1:], TABLE_LABELS, strict=True)
    )


def membership(x: float | np.ndarray) -> np.ndarray:
    """Membership of ``x`` in the seven sets NB..PB (no clipping).

    Parameters
    ----------
    x : float or array_like
        Point(s) on the real line.

    Returns
    -------
    numpy.ndarray
        Shape ``x.shape + (7,)``: Gaussians for NB and PB, triangles for NM..PM.
    """
    offset = np.asarray(x, dtype=float)[..., None] - np.asarray(CENTRES)
    triangle = np.maximum(0.0, 1.0 - np.abs(offset))
    gaussian = np.exp(-(offset * offset) * _GAUSS_K)
    return np.where(_GAUSSIAN, gaussian, triangle)


def infer(x: float, y: float) -> tuple[float, float, float]:
    """Defuzzified outputs of Table 1 for one pair of inputs (eqs. 19-22).

    Parameters
    ----------
    x : float
        Speed deviation on the universe of Table 1's rows; clipped to [-3, 3].
    y : float
        Its rate, on the universe of Table 1's columns; clipped to [-3, 3].

    Returns
    -------
    tuple of float
        ``(y_Kp, y_Ki, y_Kd)``: the centre averages of eq. (22), each on [-3, 3] (up to one
        rounding: an average of 3s may come out as 3.0000000000000004).

    Raises
    ------
    ValueError
        If an input is NaN (infinities clip to +-3).
    """
    if math.isnan(x) or math.isnan(y):
        raise ValueError(f"fuzzy inputs must not be NaN (x={x}, y={y})")
    x, y = float(x), float(y)
    # conditional expressions, not min()/max(): in CPython 3.11 a call of those costs
    # several times the comparison it makes (this runs at every controller step)
    x = _LIMIT if x > _LIMIT else (-_LIMIT if x < -_LIMIT else x)  # noqa: FURB136
    y = _LIMIT if y > _LIMIT else (-_LIMIT if y < -_LIMIT else y)  # noqa: FURB136
    floor_y = math.floor(y)
    (c0, _), (c1, _), (c2, _), (c3, _) = _memberships(y, floor_y)
    cells = _CELLS[floor_y + 3]
    total = sum_p = sum_i = sum_d = 0.0
    for mu, i in _memberships(x, math.floor(x)):
        # the row's four rules in order, each w = min(mu, c) as the comparison writes it
        w0 = mu if mu < c0 else c0  # noqa: FURB136
        w1 = mu if mu < c1 else c1  # noqa: FURB136
        w2 = mu if mu < c2 else c2  # noqa: FURB136
        w3 = mu if mu < c3 else c3  # noqa: FURB136
        p0, p1, p2, p3, i0, i1, i2, i3, d0, d1, d2, d3 = cells[i]
        # left to right: the same additions, in the same order, as one += per rule
        total = total + w0 + w1 + w2 + w3
        sum_p = sum_p + w0 * p0 + w1 * p1 + w2 * p2 + w3 * p3
        sum_i = sum_i + w0 * i0 + w1 * i1 + w2 * i2 + w3 * i3
        sum_d = sum_d + w0 * d0 + w1 * d1 + w2 * d2 + w3 * d3
    return sum_p / total, sum_i / total, sum_d / total


def infer_grid(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Vectorised :func:`infer` over broadcast arrays of inputs (for plots and studies).

    Parameters
    ----------
    x, y : array_like
        Deviations and rates, broadcast against each other; clipped to [-3, 3].

    Returns
    -------
    numpy.ndarray
        Shape ``broadcast(x, y).shape + (3,)``: ``(y_Kp, y_Ki, y_Kd)`` at each point.

    Raises
    ------
    ValueError
        If an input is NaN.
    """
    xb, yb = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    if np.isnan(xb).any() or np.isnan(yb).any():
        raise ValueError("fuzzy inputs must not be NaN")
    xs = np.clip(xb, -_LIMIT, _LIMIT).ravel()
    ys = np.clip(yb, -_LIMIT, _LIMIT).ravel()
    out = np.empty((xs.size, 3))
    for start in range(0, xs.size, _CHUNK):
        part = slice(start, start + _CHUNK)
        out[part] = _centre_average(membership(xs[part]), membership(ys[part]))
    return out.reshape(xb.shape + (3,))


def _centre_average(mu_x: np.ndarray, mu_y: np.ndarray) -> np.ndarray:
    """Eq. (22) for rows of memberships ``(n, 7)`` and ``(n, 7)``; returns ``(n, 3)``."""
    weight = np.minimum(mu_x[:, :, None], mu_y[:, None, :])
    numerator = np.einsum("nij,ijk->nk", weight, RULE_TABLE)
    return numerator / weight.sum(axis=(1, 2))[:, None]


def _memberships(v: float, k: int) -> tuple[tuple[float, int], ...]:
    """``(membership, set index)`` of NB, the triangles at ``k = floor(v)`` and ``k + 1``, PB.

    ``v`` is on [-3, 3].  A centre outside -2..2 has no triangle: it is given the
    membership 0.0 (and the index :data:`_ABSENT`), as is a triangle that ends at ``v``.
    """
    return (
        (math.exp(-(v + 3.0) * (v + 3.0) * _GAUSS_K), 0),
        (1.0 - (v - k), k + 3) if -2 <= k <= 2 else (0.0, _ABSENT),  # v - k >= 0
        (1.0 - (k + 1 - v), k + 4) if -3 <= k <= 1 else (0.0, _ABSENT),  # k + 1 - v > 0
        (math.exp(-(v - 3.0) * (v - 3.0) * _GAUSS_K), 6),
    )


def _column_sets(k: int) -> tuple[int, ...]:
    """The set indices :func:`_memberships` gives for ``floor(v) = k``, in its order (they
    depend on ``k`` only)."""
    return tuple(index for _, index in _memberships(float(k), k))


def _parse_row(tokens: list[str], label: str, where: str) -> tuple[Cell, ...]:
    """One rule row of the table file: its label, then seven ``dKp,dKi,dKd`` cells."""
    if len(tokens) != 8 or tokens[0] != label:
        raise ValueError(f"{where}: expected the row label {label} and 7 cells")
    return tuple(_parse_cell(token, where) for token in tokens[1:])


def _parse_cell(token: str, where: str) -> Cell:
    """One ``dKp,dKi,dKd`` cell of the table file."""
    parts = token.split(",")
    if len(parts) != 3 or any(part not in TABLE_LABELS for part in parts):
        raise ValueError(f"{where}: bad cell {token!r} (want three of {', '.join(TABLE_LABELS)})")
    return parts[0], parts[1], parts[2]


def _centres_of(labels: tuple[tuple[Cell, ...], ...]) -> np.ndarray:
    """The consequents' centres, shape (7, 7, 3), read-only."""
    centre = dict(zip(TABLE_LABELS, CENTRES, strict=True))
    table = np.array([[[centre[c] for c in cell] for cell in row] for row in labels])
    table.flags.writeable = False
    return table


RULE_LABELS: tuple[tuple[Cell, ...], ...] = load_rule_table()
"""Table 1 as loaded: ``RULE_LABELS[i][j]`` = consequents of (deviation i, rate j)."""

RULE_TABLE: np.ndarray = _centres_of(RULE_LABELS)
"""Centres of the consequents, shape (7, 7, 3): ``[i, j] = (dKp, dKi, dKd)`` on [-3, 3]."""

_CELLS: tuple[tuple[tuple[float, ...], ...], ...] = tuple(
    tuple(
        tuple(float(RULE_TABLE[i, j, out]) for out in range(3) for j in _column_sets(k))
        for i in range(7)
    )
    for k in range(-3, 4)
)
"""The consequents :func:`infer` reads: ``_CELLS[k + 3][i]`` holds, for the rate's sets when
``floor(rate) = k`` (:func:`_column_sets`), the dKp centres of row ``i``'s four rules, then
their dKi centres, then their dKd centres."""
