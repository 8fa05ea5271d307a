"""The reference path's piecewise polynomial (Sec. 3.1.3), written once.

Layout: ``breaks`` (P + 1,) and coefficients (rows, P, order + 1), lowest power first, each
piece in the local variable u = s - breaks[p]; outside [breaks[0], breaks[-1]] the end pieces
are extrapolated. :func:`evaluate` is the numpy form (a piece lookup per point, used by
:class:`planners.types.ReferencePath`); :func:`symbolic` is the same function for CasADi
expressions (SX, MX, DM), selecting the piece with indicator products so that a solver built
once takes each cycle's path as parameters. Both share :func:`horner`. No casadi import is
needed here: the symbolic form only uses the operators of its arguments.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike


def horner(coeffs: Sequence[Any], u: Any) -> Any:
    """sum_j coeffs[j] u^j by Horner's rule (numpy arrays or CasADi expressions)."""
    acc = coeffs[-1]
    for j in range(len(coeffs) - 2, -1, -1):
        acc = acc * u + coeffs[j]
    return acc


def piece_index(breaks: np.ndarray, s: np.ndarray) -> np.ndarray:
    """The piece holding each s (end pieces extended beyond the path); with ``times`` as ``breaks``,
    the interval of each time. It runs several times per control cycle: np.clip costs 11-15 us on
    these small arrays (numpy 2.4), minimum / maximum 4 us."""
    return np.minimum(np.maximum(np.searchsorted(breaks, s, side="right") - 1, 0), len(breaks) - 2)


def evaluate(breaks: np.ndarray, coeffs: np.ndarray, s: ArrayLike, derivative: bool = False) -> np.ndarray:
    """Every row at s (numpy): shape (rows,) + shape(s); d/ds when ``derivative``."""
    s = np.asarray(s, dtype=float)
    p = piece_index(breaks, s)
    u = s - breaks[p]
    c = coeffs[:, p, :]  # (rows, ..., order + 1)
    if derivative:
        c = c[..., 1:] * np.arange(1, c.shape[-1])
        if c.shape[-1] == 0:
            return np.zeros((coeffs.shape[0],) + s.shape)
    out: np.ndarray = horner([c[..., j] for j in range(c.shape[-1])], u)
    return out


def symbolic(s: Any, params: Any, pieces: int, order: int, rows: Sequence[int] = (0, 1, 2, 3, 4)) -> list[Any]:
    """The rows at ``s`` for CasADi: ``params`` holds the breaks (pieces + 1) then the flat
    (rows, pieces, order + 1) coefficients, numeric or symbolic. Matches :func:`evaluate`
    (end pieces extrapolated); derivatives by CasADi's AD are those of the selected piece."""
    k = order + 1
    b = [params[i] for i in range(pieces + 1)]
    base = 0  # the selected piece's start, and its coefficients: one Horner per row, not one per piece
    sel = {r: [0] * k for r in rows}
    for p in range(pieces):
        lo = 1 if p == 0 else (s >= b[p])
        hi = 1 if p == pieces - 1 else (s < b[p + 1])
        ind = lo * hi
        base = base + ind * b[p]
        for r in rows:
            first = pieces + 1 + (r * pieces + p) * k
            for j in range(k):
                sel[r][j] = sel[r][j] + ind * params[first + j]
    return [horner(sel[r], s - base) for r in rows]
