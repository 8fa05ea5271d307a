"""Piecewise polynomial fits of the reference path, Sec. 3.1.3 and Remark 3.3.

X(s_r), Y(s_r), Phi(s_r) are fitted by linear least squares on a fixed number of equal pieces
with a fixed order k, as a B-spline with simple interior knots, so the pieces join with
C^{k-1} continuity. P = 1, k = 8 is Remark 3.3's single eighth-order polynomial. The samples
are taken at fixed fractions of the fitted interval, so the whole fit is one precomputed
matrix product: coefficients = Op(P, k, n) @ samples.

B_l(s_r), B_r(s_r) are steps wherever a mark turns solid, and a least-squares spline rings
around a step, outwards too (measured: 0.1-0.4 m). They are therefore continuous piecewise
linear on the same breaks (higher coefficients zero), with the value at each break the
tightest edge over the two pieces touching it: never outside the driving area at the samples.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.interpolate import BSpline


@lru_cache(maxsize=32)
def fit_operator(pieces: int, order: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(Op, Hat) for samples at tau_i = pieces * i / (n - 1), tau in piece units.

    Op (pieces * (order + 1), n) maps sample values to power coefficients of each piece in the
    normalised variable (tau - p); Hat (n, n) maps samples to the fit's values at the samples.
    """
    if pieces < 1 or order < 1:
        raise ValueError(f"fit_operator: pieces and order must be >= 1, got {pieces}, {order}")
    nb = pieces + order
    if n < 2 * nb:
        raise ValueError(f"fit_operator: need at least {2 * nb} samples for {nb} coefficients, got {n}")
    knots = np.concatenate([np.zeros(order), np.arange(pieces + 1, dtype=float), np.full(order, float(pieces))])
    tau = np.linspace(0.0, pieces, n)
    a = BSpline.design_matrix(tau, knots, order).toarray()  # (n, nb)
    pinv = np.linalg.pinv(a)
    # Power coefficients of every basis function on every piece, from k+1 interior points.
    u = (np.arange(order + 1) + 0.5) / (order + 1)
    vinv = np.linalg.inv(np.vander(u, order + 1, increasing=True))
    t = np.zeros((pieces * (order + 1), nb))
    for p in range(pieces):
        vals = BSpline.design_matrix(p + u, knots, order).toarray()  # (order+1, nb)
        t[p * (order + 1):(p + 1) * (order + 1)] = vinv @ vals
    return t @ pinv, a @ pinv


def fit_piecewise(s0: float, s1: float, values: np.ndarray, pieces: int, order: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fit ``values`` (n, R), sampled at n equally spaced s in [s0, s1].

    Returns (breaks (P + 1,), coeffs (R, P, order + 1) in ascending powers of s - breaks[p],
    fitted values at the samples (n, R)).
    """
    values = np.asarray(values, dtype=float)
    n, r = values.shape
    op, hat = fit_operator(pieces, order, n)
    h = (s1 - s0) / pieces
    c = (op @ values).reshape(pieces, order + 1, r)  # normalised: u = (s - b_p) / h
    c = c / (h ** np.arange(order + 1))[None, :, None]
    return np.linspace(s0, s1, pieces + 1), np.ascontiguousarray(c.transpose(2, 0, 1)), hat @ values


def conservative_linear(s: np.ndarray, b_left: np.ndarray, b_right: np.ndarray, breaks: np.ndarray,
                        order: int) -> np.ndarray:
    """B_l, B_r as continuous piecewise-linear functions below / above the samples.

    The value at break p is the min (B_l) or max (B_r) of the samples in the pieces on either
    side of it; on every piece both end values bound all samples of that piece, so does the
    segment between them. Returns (2, P, order + 1) coefficients in ascending powers.
    """
    n_p = len(breaks) - 1
    first = np.searchsorted(s, breaks[:-1], side="left")  # s ascending: each piece's first sample
    has = first < np.append(first[1:], len(s))
    if not has.all():
        raise ValueError("conservative_linear: every piece needs at least one sample")
    lo = np.minimum.reduceat(b_left, first)
    hi = np.maximum.reduceat(b_right, first)
    v = np.empty((2, n_p + 1))
    v[0, 1:-1] = np.minimum(lo[:-1], lo[1:])  # a break takes the tighter of its two pieces
    v[1, 1:-1] = np.maximum(hi[:-1], hi[1:])
    v[:, 0], v[:, -1] = (lo[0], hi[0]), (lo[-1], hi[-1])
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


def casadi_evaluate(s, params, pieces: int, order: int, rows: tuple[int, ...] = (0, 1, 2, 3, 4)) -> list:
    """The reference path's functions at ``s`` in CasADi (SX, MX or DM), Sec. 3.1.3.

    ``params`` is :func:`path_parameters` (numeric or a symbolic parameter of length
    :func:`path_parameter_size`), so a solver built once takes each cycle's path as data. The
    piece is selected with indicator products, matching ReferencePath.evaluate (end pieces are
    extrapolated); derivatives by CasADi's AD are those of the selected piece. Returns one
    expression per requested row (0..4: X, Y, Phi, B_l, B_r).
    """
    k = order + 1
    b = [params[i] for i in range(pieces + 1)]
    out = []
    for r in rows:
        val = 0
        for p in range(pieces):
            base = pieces + 1 + (r * pieces + p) * k
            u = s - b[p]
            poly = params[base + k - 1]
            for j in range(k - 2, -1, -1):  # Horner
                poly = poly * u + params[base + j]
            if pieces == 1:
                ind = 1
            elif p == 0:
                ind = s < b[1]
            elif p == pieces - 1:
                ind = s >= b[p]
            else:
                ind = (s >= b[p]) * (s < b[p + 1])
            val = val + ind * poly
        out.append(val)
    return out
