"""Build a :class:`ReferencePath` from sampled geometry (tests, benchmarks, simple users).

The upper level produces reference paths from spirals; these helpers fit the same piecewise
polynomial form to any polyline, so the lower level can be used and tested on its own.
"""
from __future__ import annotations

import numpy as np

from planners.poly import piece_index
from planners.types import ReferencePath


def reference_from_polyline(
    x: np.ndarray,
    y: np.ndarray,
    b_left: np.ndarray | float,
    b_right: np.ndarray | float,
    pieces: int,
    order: int,
    v_ref: float,
    s_origin: float = 0.0,
) -> ReferencePath:
    """Piecewise polynomials of X, Y, Phi, B_l, B_r in the arc length s (:func:`spline_fit`).

    ``s_origin`` is the arc length of the polyline point that becomes s = 0 (the ego's
    projection); breaks are equally spaced over the whole polyline.  b_left > 0 and
    b_right < 0 are the signed lateral offsets of the driving area's boundaries.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1 or len(x) < 2:
        raise ValueError("x and y must be 1-D arrays of the same length >= 2")
    if pieces < 1 or order < 1:
        raise ValueError(f"pieces and order must be >= 1, got {pieces}, {order}")
    s = np.concatenate(([0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y))))) - s_origin
    phi = np.unwrap(np.arctan2(np.gradient(y, s), np.gradient(x, s)))
    bl = np.broadcast_to(np.asarray(b_left, dtype=float), s.shape)
    br = np.broadcast_to(np.asarray(b_right, dtype=float), s.shape)
    rows = np.stack([x, y, phi, bl, br])
    breaks = np.linspace(s[0], s[-1], pieces + 1)
    coeffs = spline_fit(s, rows, breaks, order)
    path = ReferencePath(breaks=breaks, coeffs=coeffs, v_ref=float(v_ref))
    X, Y = path.evaluate(s)[:2]
    return ReferencePath(breaks=breaks, coeffs=coeffs, v_ref=float(v_ref), fit_error=float(np.max(np.hypot(X - x, Y - y))))


def spline_fit(s: np.ndarray, rows: np.ndarray, breaks: np.ndarray, order: int) -> np.ndarray:
    """Least-squares piecewise polynomials (ascending powers) of ``rows`` (r, n) sampled at s,
    continuous with their first min(order - 1, 2) derivatives at the breaks: (r, P, order + 1).

    Continuity matters to the MPCC: a jump between pieces is a kink the SQP can cycle on.
    Solved as one equality-constrained least-squares (KKT) system for all rows at once.
    """
    P, n = len(breaks) - 1, order + 1
    p = piece_index(breaks, s)
    u = s - breaks[p]
    A = np.zeros((len(s), P * n))
    for j in range(n):
        A[np.arange(len(s)), p * n + j] = u**j
    cont = []
    for q in range(1, P):  # value and derivatives of piece q - 1 at its end == piece q at 0
        h = breaks[q] - breaks[q - 1]
        for d in range(min(order - 1, 2) + 1):
            row = np.zeros(P * n)
            for j in range(d, n):
                fact = np.prod(np.arange(j - d + 1, j + 1))
                row[(q - 1) * n + j] = fact * h ** (j - d)
            row[q * n + d] = -np.prod(np.arange(1, d + 1))
            cont.append(row)
    C = np.array(cont).reshape(-1, P * n)
    counts = np.bincount(p, minlength=P)
    if np.any(counts == 0):
        raise ValueError(f"pieces {np.flatnonzero(counts == 0).tolist()} hold no samples; sample more densely")
    kkt = np.block([[A.T @ A + 1e-12 * np.eye(P * n), C.T], [C, np.zeros((len(C), len(C)))]])
    rhs = np.vstack([A.T @ rows.T, np.zeros((len(C), rows.shape[0]))])
    sol = np.linalg.lstsq(kkt, rhs, rcond=None)[0][: P * n]
    coeffs: np.ndarray = sol.T.reshape(rows.shape[0], P, n)
    return coeffs


def straight_path(
    length: float, b_left: float, b_right: float, v_ref: float, pieces: int = 4, order: int = 3, behind: float = 5.0
) -> ReferencePath:
    """The x axis from -behind to length."""
    x = np.linspace(-behind, length, 400)
    return reference_from_polyline(x, 0 * x, b_left, b_right, pieces, order, v_ref, s_origin=behind)


def arc_path(
    radius: float,
    straight: float,
    angle: float,
    b_left: float,
    b_right: float,
    v_ref: float,
    pieces: int = 4,
    order: int = 3,
    tail: float = 20.0,
) -> ReferencePath:
    """Straight for ``straight`` m, then an arc (left for radius > 0) through ``angle`` rad,
    then straight for ``tail`` m; starts at the ego (s = 0) with 5 m behind it."""
    pts = [np.stack([np.linspace(-5.0, straight, 200), np.zeros(200)], axis=1)]
    t = np.linspace(0.0, angle, 300)[1:]
    r = abs(radius)
    sign = np.sign(radius)
    arc = np.stack([straight + r * np.sin(t), sign * r * (1 - np.cos(t))], axis=1)
    pts.append(arc)
    end, head = arc[-1], sign * angle
    d = np.linspace(0.0, tail, 100)[1:]
    pts.append(end + d[:, None] * np.array([np.cos(head), np.sin(head)]))
    xy = np.vstack(pts)
    return reference_from_polyline(xy[:, 0], xy[:, 1], b_left, b_right, pieces, order, v_ref, s_origin=5.0)
