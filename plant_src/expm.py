"""Matrix exponential by scaling and squaring with a [13/13] Pade approximant.

The plant FMU may depend on numpy only, so it cannot call ``scipy.linalg.expm``.  This is
the algorithm of Higham (2005), "The scaling and squaring method for the matrix
exponential revisited", SIAM J. Matrix Anal. Appl. 26(4), the same method scipy uses; a
test holds it against scipy on the plant's own matrices.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["expm"]

# Pade coefficients b_0..b_13 of degree 13 and the 1-norm bound theta_13 (Higham 2005, Table 2.3)
_B13 = (
    64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
    129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
    40840800.0, 960960.0, 16380.0, 182.0, 1.0,
)
_THETA13 = 5.371920351148152


def expm(matrix: np.ndarray) -> np.ndarray:
    """Return exp(matrix) of a square real matrix.

    Parameters
    ----------
    matrix : ndarray, shape (n, n)

    Returns
    -------
    ndarray, shape (n, n)
        The matrix exponential, to about machine precision relative to ``exp(||matrix||)``.
    """
    a = np.asarray(matrix, dtype=float)
    norm = float(np.max(np.sum(np.abs(a), axis=0))) if a.size else 0.0
    squarings = max(0, math.ceil(math.log2(norm / _THETA13))) if norm > _THETA13 else 0
    a = a / (2.0**squarings)
    result = _pade13(a)
    for _ in range(squarings):
        result = result @ result
    return result


def _pade13(a: np.ndarray) -> np.ndarray:
    """Evaluate the [13/13] Pade approximant of exp(a) for ||a||_1 <= theta_13."""
    b = _B13
    ident = np.eye(a.shape[0])
    a2 = a @ a
    a4 = a2 @ a2
    a6 = a4 @ a2
    u = a @ (a6 @ (b[13] * a6 + b[11] * a4 + b[9] * a2)
             + b[7] * a6 + b[5] * a4 + b[3] * a2 + b[1] * ident)
    v = (a6 @ (b[12] * a6 + b[10] * a4 + b[8] * a2)
         + b[6] * a6 + b[4] * a4 + b[2] * a2 + b[0] * ident)
    return np.linalg.solve(v - u, v + u)
