"""Piecewise polynomial fits of the reference path, Sec. 3.1.3 and Remark 3.3.

X(s_r), Y(s_r), Phi(s_r) are fitted by linear least squares with a fixed number of pieces and
a fixed order k, as a B-spline with simple interior knots at the breaks, so the pieces join
with C^{k-1} continuity. P = 1, k = 8 is Remark 3.3's single eighth-order polynomial. The
breaks (:func:`fit_breaks`): one piece for the straight run behind the ego, then pieces that
grow geometrically from ``first_piece`` at the ego, where the lower level needs the path most
and where the spirals that take the ego back to its lane bend hardest. The samples are fixed
fractions of each piece, so for given breaks the whole fit is one cached matrix product.

B_l(s_r), B_r(s_r) are steps wherever a mark turns solid, and a least-squares spline rings
around a step, outwards too (measured: 0.1-0.4 m). They are therefore continuous piecewise
linear on the same breaks (higher coefficients zero), with the value at each break the
tightest edge over the two pieces touching it: never outside the driving area at the samples.
"""
from __future__ import annotations

from functools import lru_cache, partial
from typing import Any

import numpy as np

from planners.poly import piece_index
from planners.poly import symbolic as poly_symbolic


@lru_cache(maxsize=32)
def _breaks(s0: float, s1: float, pieces: int, first_piece: float) -> tuple[float, ...]:
    if pieces < 1 or not s1 > s0:
        raise ValueError(f"fit_breaks: need pieces >= 1 and s1 > s0, got {pieces}, [{s0}, {s1}]")
    if pieces == 1 or s0 >= 0.0 or first_piece <= 0.0:
        return tuple(np.linspace(s0, s1, pieces + 1).tolist())
    m, length = pieces - 1, s1  # pieces after s = 0
    if first_piece * m >= length:
        return tuple([s0] + np.linspace(0.0, s1, m + 1).tolist())
    lo, hi = 1.0, 2.0  # geometric ratio r: first_piece * (r^m - 1) / (r - 1) = length
    while first_piece * (hi**m - 1) / (hi - 1) < length:
        hi *= 2.0
    for _ in range(60):
        r = 0.5 * (lo + hi)
        lo, hi = (r, hi) if first_piece * (r**m - 1) / (r - 1) < length else (lo, r)
    h = first_piece * r ** np.arange(m)
    b = np.concatenate(([0.0], np.cumsum(h)))
    b *= s1 / b[-1]
    return tuple([s0] + b.tolist())


def fit_breaks(s0: float, s1: float, pieces: int, first_piece: float) -> np.ndarray:
    """Breaks on [s0, s1]: with s0 < 0 < s1, one piece [s0, 0], then pieces - 1 pieces on
    [0, s1] growing geometrically from ``first_piece`` (uniform if that cannot cover s1, or
    if first_piece <= 0: all pieces equal)."""
    return np.array(_breaks(float(s0), float(s1), int(pieces), float(first_piece)))


@lru_cache(maxsize=32)
def _operator(breaks: tuple[float, ...], order: int, per_piece: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from scipy.interpolate import BSpline  # here: scipy.interpolate takes 0.3 s to import, once per shape

    b = np.asarray(breaks)
    pieces = len(b) - 1
    if pieces < 1 or order < 1:
        raise ValueError(f"fit_operator: pieces and order must be >= 1, got {pieces}, {order}")
    if per_piece * pieces < 2 * (pieces + order) or per_piece < 2:
        raise ValueError(f"fit_operator: {per_piece} samples per piece are too few for "
                         f"{pieces} pieces of order {order}")
    knots = np.concatenate([np.full(order, b[0]), b, np.full(order, b[-1])])
    frac = np.arange(per_piece) / per_piece
    s = np.append((b[:-1, None] + np.diff(b)[:, None] * frac).ravel(), b[-1])
    a = BSpline.design_matrix(s, knots, order).toarray()  # (n, P + k)
    pinv = np.linalg.pinv(a)
    # Power coefficients (in u = s - b_p) of every basis function on every piece.
    u = (np.arange(order + 1) + 0.5) / (order + 1)
    t = np.zeros((pieces * (order + 1), pieces + order))
    for p in range(pieces):
        h = b[p + 1] - b[p]
        vinv = np.linalg.inv(np.vander(u * h, order + 1, increasing=True))
        t[p * (order + 1):(p + 1) * (order + 1)] = vinv @ BSpline.design_matrix(b[p] + u * h, knots, order).toarray()
    return s, t @ pinv, a @ pinv


def fit_operator(breaks: np.ndarray, order: int, per_piece: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(samples s (n,), Op (P (order + 1), n), Hat (n, n)) for a least-squares fit on ``breaks``:
    coefficients = Op @ values at s; Hat @ values are the fitted values at s. Cached."""
    return _operator(tuple(float(v) for v in breaks), int(order), int(per_piece))


def fit_piecewise(breaks: np.ndarray, values: np.ndarray, order: int, per_piece: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Fit ``values`` (n, R) taken at ``fit_operator(breaks, order, per_piece)[0]``.

    Returns (coeffs (R, P, order + 1) in ascending powers of s - breaks[p], fitted values (n, R)).
    """
    _, op, hat = fit_operator(breaks, order, per_piece)
    values = np.asarray(values, dtype=float)
    c = (op @ values).reshape(len(breaks) - 1, order + 1, values.shape[1])
    return np.ascontiguousarray(c.transpose(2, 0, 1)), hat @ values


def conservative_linear(s: np.ndarray, b_left: np.ndarray, b_right: np.ndarray, breaks: np.ndarray,
                        order: int) -> np.ndarray:
    """B_l, B_r as continuous piecewise-linear functions below / above the samples.

    Two fits, each bounding every piece's samples: *flat*, each break the tightest sample of the
    pieces on either side of it (safe around a step, but up to the edge's change over a piece
    inside a sloping edge: up to 0.7 m where the path crosses a lane, an error that moved with the
    breaks from cycle to cycle, by up to 0.2 m, and made the previous plan infeasible in (14)); and *chord*, the
    samples' interpolation at the breaks, each break moved in by the most that a segment touching
    it passes a sample (within the chord error of a smooth edge, too far in at a step; each
    sample first takes the tighter of its neighbours, so a step between two samples is bounded
    by its low side). Each break takes the looser of the two; a piece whose segment then passes
    a sample takes the flat fit at both its ends (moving a break in cannot make a neighbour pass one).
    Returns (2, P, order + 1) coefficients in ascending powers.
    """
    n_p = len(breaks) - 1
    first = np.searchsorted(s, breaks[:-1], side="left")  # s ascending: each piece's first sample
    has = first < np.append(first[1:], len(s))
    if not has.all():
        raise ValueError("conservative_linear: every piece needs at least one sample")
    inward = np.array([[1.0], [-1.0]])  # B_l's segments must stay below its samples, B_r's above
    b = inward * np.stack([b_left, b_right])  # as lower bounds: the segments stay at or below b
    cat = partial(np.concatenate, axis=1)  # np.c_'s index tricks cost ~25 us a call
    b = np.minimum(b, np.minimum(cat((b[:, :1], b[:, :-1])), cat((b[:, 1:], b[:, -1:]))))
    lo = np.minimum.reduceat(b, first, axis=1)  # per piece
    flat = np.minimum(cat((lo[:, :1], lo)), cat((lo, lo[:, -1:])))  # per break
    piece = piece_index(breaks, s)
    t = (s - breaks[piece]) / (breaks[piece + 1] - breaks[piece])

    def excess(v: np.ndarray) -> np.ndarray:  # per piece: how far its segment passes a sample (>= 0)
        over: np.ndarray = np.maximum.reduceat((1.0 - t) * v[:, piece] + t * v[:, piece + 1] - b, first, axis=1)
        over[over < 0.0] = 0.0
        return over

    def ends(per_piece: np.ndarray) -> np.ndarray:  # per break: the larger of its two pieces' (>= 0) values
        pad = np.zeros_like(per_piece[:, :1])
        per_break: np.ndarray = np.maximum(cat((pad, per_piece)), cat((per_piece, pad)))
        return per_break

    chord = np.stack([np.interp(breaks, s, row) for row in b])
    chord -= ends(excess(chord))
    v = np.maximum(flat, chord)
    bad = ends((excess(v) > 1e-9).astype(float)) > 0.0  # beyond rounding: the chord's own ends pass its excess
    v[bad] = flat[bad]
    v *= inward
    out = np.zeros((2, n_p, order + 1))
    out[:, :, 0] = v[:, :-1]
    out[:, :, 1] = np.diff(v, axis=1) / np.diff(breaks)
    return out


def path_parameters(breaks: np.ndarray, coeffs: np.ndarray) -> np.ndarray:
    """A ReferencePath's breaks and coefficients as one flat vector for a CasADi parameter:
    breaks (P + 1), then coeffs in C order (row, piece, power). Length
    :func:`path_parameter_size`."""
    return np.concatenate([np.asarray(breaks, dtype=float).ravel(), np.asarray(coeffs, dtype=float).ravel()])


def path_parameter_size(pieces: int, order: int, rows: int = 5) -> int:
    return pieces + 1 + rows * pieces * (order + 1)


def casadi_evaluate(s: Any, params: Any, pieces: int, order: int, rows: tuple[int, ...] = (0, 1, 2, 3, 4)
                    ) -> list[Any]:
    """The reference path's functions at ``s`` in CasADi (SX, MX or DM), Sec. 3.1.3:
    :func:`planners.poly.symbolic` on :func:`path_parameters` (numeric or a symbolic parameter
    of length :func:`path_parameter_size`), so a solver built once takes each cycle's path as
    data. Returns one expression per requested row (0..4: X, Y, Phi, B_l, B_r)."""
    return poly_symbolic(s, params, pieces, order, rows)
