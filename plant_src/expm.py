"""Matrix exponential by scaling and squaring with a [13/13] Pade approximant.

The plant FMU may depend on numpy only, so it cannot call ``scipy.linalg.expm``.  This is
the algorithm of Higham (2005), "The scaling and squaring method for the matrix
exponential revisited", SIAM J. Matrix Anal. Appl. 26(4), the same method scipy uses; a
test holds it against scipy on the plant's own matrices.

The plain method is accurate relative to the norm of the result.  Two kinds of matrix need
more, and get it from a balanced method:

* a matrix that needs more than :data:`PLAIN_SQUARINGS` squarings (a fast mode against the
  step: the electrical pole of a tiny inductance, a very stiff spring).  Scaled that far, the
  slow modes' part of ``exp(A/2**s)`` is 1 plus a number below float64's resolution of 1, and
  squaring the exponential loses it (an inductance of 1e-12 times the plant's default would
  be 10 % off).  The balanced method squares the increment ``E = exp(A/2**s) - I`` instead,
  ``(I + E)**2 = I + (2E + E**2)``, which keeps those digits, and adds the identity once;
* a badly scaled matrix (:data:`PLAIN_SPREAD`), whose small entries the plain method's
  error, relative to the norm, swamps.  The balanced method first applies a diagonal
  similarity by powers of two (exact in floating point) that evens the norms of the rows and
  columns, as LAPACK's ``gebal`` does: the units of the plant's states (rad, rad/s, A) and
  inputs (V, N.m) otherwise spread its entries far beyond its eigenvalues.

Below both, the plain method is accurate to about 1e-12 on the plant's matrices and cheaper
(balancing costs more than the exponential of a 9x9 matrix); the plant's default step (5 ms)
needs 6 squarings and its balancing spreads by 512.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["PLAIN_SPREAD", "PLAIN_SQUARINGS", "balance", "expm", "scaling_range", "squarings"]

# Pade coefficients b_0..b_13 of degree 13 and the 1-norm bound theta_13 (Higham 2005, Table 2.3)
_B13 = (
    64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
    129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
    40840800.0, 960960.0, 16380.0, 182.0, 1.0,
)
_THETA13 = 5.371920351148152

PLAIN_SQUARINGS = 10
"""Most squarings done the plain way; a matrix that needs more is balanced and squared as
``I + E``."""

PLAIN_SPREAD = 2.0**12
"""The widest spread of a balancing (:func:`scaling_range`) for which the plain method keeps
the small entries of the exponential: it is accurate relative to the norm, and a matrix whose
balancing spreads its coupled indices further (a motor constant 1e-9 of the default next to
a back EMF 1e3 times it) has entries that many orders below it.  The plant's defaults spread
by 512."""

_BALANCE_SWEEPS = 30  # sweeps of the balancing; it converges in a handful


def squarings(norm: float) -> int:
    """Squarings the method needs for a matrix of 1-norm ``norm`` (0 up to theta_13)."""
    return max(0, math.ceil(math.log2(norm / _THETA13))) if norm > _THETA13 else 0


def expm(matrix: np.ndarray, scaling: np.ndarray | None = None) -> np.ndarray:
    """Return exp(matrix) of a square real matrix.

    Parameters
    ----------
    matrix : ndarray, shape (n, n)
    scaling : ndarray, shape (n,), optional
        A balancing of ``matrix`` (the ``d`` of :func:`balance`).  Given, the matrix is
        balanced by it and squared as ``I + E`` whatever its norm; without it, that happens
        beyond :data:`PLAIN_SQUARINGS` squarings (balanced by :func:`balance`), and the plain
        method is used below.

    Returns
    -------
    ndarray, shape (n, n)
        The matrix exponential.  The plain method is accurate to about machine precision
        relative to ``exp(||matrix||)``; the balanced one relative to each entry's own
        magnitude as far as the matrix's conditioning allows (see the module's docstring).
    """
    a = np.asarray(matrix, dtype=float)
    norm = float(np.max(np.sum(np.abs(a), axis=0))) if a.size else 0.0
    count = squarings(norm)
    if scaling is not None or count > PLAIN_SQUARINGS:
        return _expm_balanced(a, balance(a)[1] if scaling is None else scaling)
    a = a / (2.0**count)
    result = _pade13(a)
    for _ in range(count):
        result = result @ result
    return result


def _pade13_parts(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The odd and even parts ``U``, ``V`` of the [13/13] Pade approximant of exp(a)."""
    b = _B13
    ident = np.eye(a.shape[0])
    a2 = a @ a
    a4 = a2 @ a2
    a6 = a4 @ a2
    u = a @ (a6 @ (b[13] * a6 + b[11] * a4 + b[9] * a2)
             + b[7] * a6 + b[5] * a4 + b[3] * a2 + b[1] * ident)
    v = (a6 @ (b[12] * a6 + b[10] * a4 + b[8] * a2)
         + b[6] * a6 + b[4] * a4 + b[2] * a2 + b[0] * ident)
    return u, v


def _pade13(a: np.ndarray) -> np.ndarray:
    """Evaluate the [13/13] Pade approximant of exp(a) for ||a||_1 <= theta_13."""
    u, v = _pade13_parts(a)
    return np.linalg.solve(v - u, v + u)


def _expm_balanced(a: np.ndarray, d: np.ndarray) -> np.ndarray:
    """exp(a) balanced by ``D = diag(d)`` and squared as ``I + E``."""
    b = a * (d[np.newaxis, :] / d[:, np.newaxis])  # D^-1 a D, exactly (powers of two)
    count = squarings(float(np.max(np.sum(np.abs(b), axis=0))))
    u, v = _pade13_parts(b / (2.0**count))
    e = 2.0 * np.linalg.solve(v - u, u)  # (V - U)^-1 (V + U) - I, without forming the I
    for _ in range(count):
        e = e @ e + 2.0 * e
    e[np.diag_indices_from(e)] += 1.0
    return e * (d[:, np.newaxis] / d[np.newaxis, :])


def balance(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Balance a square matrix by a diagonal similarity of powers of two.

    Parameters
    ----------
    a : ndarray, shape (n, n)

    Returns
    -------
    b : ndarray, shape (n, n)
        ``D^-1 a D``, its off-diagonal row and column norms evened (Parlett and Reinsch, as
        LAPACK's ``gebal`` without permutations), ``exp(a) = D exp(b) D^-1`` exactly.
    d : ndarray, shape (n,)
        The diagonal of ``D``.

    Notes
    -----
    An index whose row is zero off the diagonal (an input of the augmented matrix of a
    zero-order hold, a joint held by friction) has a column that may be scaled freely: it
    is scaled down until it is no longer than the longest other column.  The sweeps run on
    plain floats: for the plant's 9x9 matrices that is several times faster than numpy.
    """
    rows = np.abs(np.asarray(a, dtype=float)).tolist()
    n = len(rows)
    for i in range(n):
        rows[i][i] = 0.0
    d = [1.0] * n
    bound = [any(rows[i]) for i in range(n)]
    for _ in range(_BALANCE_SWEEPS):
        changed = False
        for i in range(n):
            if not bound[i]:
                continue
            column = sum(rows[k][i] for k in range(n))
            row = sum(rows[i])
            if column == 0.0:
                continue
            f, c, r = 1.0, column, row
            while c < r / 2.0:
                c, r, f = c * 2.0, r / 2.0, f * 2.0
            while c >= 2.0 * r:
                c, r, f = c / 2.0, r * 2.0, f / 2.0
            if c + r < 0.95 * (column + row):
                for k in range(n):
                    rows[k][i] *= f
                rows[i] = [v / f for v in rows[i]]
                d[i] *= f
                changed = True
        if not changed:
            break
    longest = max((sum(rows[k][i] for k in range(n)) for i in range(n) if bound[i]),
                  default=0.0) or 1.0
    for i in range(n):
        column = sum(rows[k][i] for k in range(n))
        if not bound[i] and column > longest:
            d[i] *= 2.0 ** -math.ceil(math.log2(column / longest))
    scaling = np.array(d)
    return np.asarray(a, dtype=float) * (scaling[np.newaxis, :] / scaling[:, np.newaxis]), scaling


def scaling_range(d: np.ndarray, a: np.ndarray) -> float:
    """How far apart a balancing ``d`` of ``a`` scales its coupled indices: max d / min d over
    the indices whose row and column are both nonzero off the diagonal (1 for none)."""
    off = np.abs(a)
    off[np.diag_indices(a.shape[0])] = 0.0
    coupled = d[off.any(axis=1) & off.any(axis=0)]
    return float(coupled.max() / coupled.min()) if coupled.size else 1.0
