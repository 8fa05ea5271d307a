"""Cubic polynomial spirals solved by Newton's method, as one numpy batch (paper Sec. 3.1.1).

A cubic spiral has a curvature that is a cubic polynomial of its arc length. Following
Apollo's parametrisation (``cubic_spiral_curve``) the cubic is given by its values
p = (p0, p1, p2, p3) at s = 0, s_f/3, 2 s_f/3 and s_f. p0 and p3 are fixed by the boundary
conditions (the ego's curvature, eq. (5), and the lane centre's curvature); Newton's method
finds (p1, p2, s_f) so that the end pose matches (x_f, y_f, theta_f). The heading is the exact
integral of the curvature; x and y use Simpson's rule with 9 points inside Newton.

Every problem of a lattice is solved at once: all arrays have a leading batch axis, and there
is no Python loop over spirals. Failures of Sec. 3.1.1 are reported per spiral with distinct
:class:`SpiralStatus` codes rather than exceptions.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np


class SpiralStatus(IntEnum):
    """Outcome of one spiral problem (Sec. 3.1.1 lists the first three failures)."""

    OK = 0
    CIRCLE = 1  # the spiral turns through a full circle (total |turning| >= circle_turn)
    ITERATION_LIMIT = 2  # Newton did not converge within max_iter
    SINGULAR = 3  # the Newton Jacobian cannot be inverted
    ENDPOINT_MISS = 4  # converged on Simpson's rule, but an accurate integration misses the goal


@dataclass(frozen=True)
class SpiralOptions:
    """Newton settings. Tolerances are on the Simpson residual; the miss check is separate."""

    max_iter: int = 20
    tol_pos: float = 1e-4  # [m]
    tol_heading: float = 1e-6  # [rad]
    miss_pos: float = 5e-3  # endpoint miss threshold against an accurate integration [m]
    miss_heading: float = 1e-3  # [rad]
    singular_det: float = 1e-10  # |det J| below this (scaled, see solve_spirals) is singular
    circle_turn: float = 2.0 * np.pi  # total absolute turning that counts as a circle [rad]
    refine: int = 1  # 0: Apollo's Simpson-only Newton; 1: then polish on an accurate residual

    def __post_init__(self) -> None:
        for name in ("max_iter", "tol_pos", "tol_heading", "miss_pos", "miss_heading",
                     "singular_det", "circle_turn"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SpiralOptions.{name} must be > 0, got {getattr(self, name)!r}")


# Lagrange basis on t = s / s_f at the knots 0, 1/3, 2/3, 1: kappa(t) = sum_j a_j t^j, a = VINV @ p.
_KNOTS = np.array([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0])
_VINV = np.linalg.inv(np.vander(_KNOTS, 4, increasing=True))
# Simpson's rule on 9 points (8 intervals) of t in [0, 1].
_T9 = np.linspace(0.0, 1.0, 9)
_W9 = np.array([1, 4, 2, 4, 2, 4, 2, 4, 1], dtype=float) / 24.0
# Lam[k, i] = integral_0^{t_k} L_i(tau) d tau, the heading change per unit s_f due to p_i.
_LAM9 = (np.stack([_T9, _T9**2 / 2, _T9**3 / 3, _T9**4 / 4], axis=1)) @ _VINV
_LAM9T = _LAM9.T.copy()
# Three-point Gauss-Legendre on [0, 1] for the accurate integration of x, y.
_GL_X = (np.array([-np.sqrt(0.6), 0.0, np.sqrt(0.6)]) + 1.0) / 2.0
_GL_W = np.array([5.0, 8.0, 5.0]) / 18.0
# Composite Gauss-Legendre, 8 intervals x 3 points, for the refined residual.
_TGL = ((np.arange(8)[:, None] + _GL_X[None, :]) / 8.0).ravel()
_WGL = np.tile(_GL_W / 8.0, 8)
_LAMGLT = ((np.stack([_TGL, _TGL**2 / 2, _TGL**3 / 3, _TGL**4 / 4], axis=1)) @ _VINV).T.copy()


@dataclass(frozen=True)
class SpiralBatch:
    """N solved spirals. ``p`` holds the curvature knots (N, 4); start pose (x0, y0, theta0)."""

    x0: np.ndarray
    y0: np.ndarray
    theta0: np.ndarray
    p: np.ndarray
    sf: np.ndarray
    status: np.ndarray  # (N,) int, SpiralStatus values
    iterations: np.ndarray  # (N,) int

    @property
    def ok(self) -> np.ndarray:
        return self.status == SpiralStatus.OK

    def kappa_poly(self) -> np.ndarray:
        """Curvature coefficients in ascending powers of s: (N, 4)."""
        a = self.p @ _VINV.T  # in t
        sf = np.where(self.sf > 0, self.sf, 1.0)
        return a / sf[:, None] ** np.arange(4)

    def subset(self, idx: np.ndarray) -> "SpiralBatch":
        return SpiralBatch(self.x0[idx], self.y0[idx], self.theta0[idx], self.p[idx],
                           self.sf[idx], self.status[idx], self.iterations[idx])


def _heading(p: np.ndarray, sf: np.ndarray, t: np.ndarray) -> np.ndarray:
    """theta(t) - theta0 for t of shape (N, K) or (K,): sf * integral of kappa."""
    a = p @ _VINV.T  # (N, 4)
    t = np.broadcast_to(t, (p.shape[0],) + np.shape(t)[-1:]) if np.ndim(t) == 1 else t
    poly = ((a[:, 3:4] / 4 * t + a[:, 2:3] / 3) * t + a[:, 1:2] / 2) * t + a[:, 0:1]
    return sf[:, None] * poly * t


def _kappa(p: np.ndarray, t: np.ndarray) -> np.ndarray:
    a = p @ _VINV.T
    t = np.broadcast_to(t, (p.shape[0],) + np.shape(t)[-1:]) if np.ndim(t) == 1 else t
    return ((a[:, 3:4] * t + a[:, 2:3]) * t + a[:, 1:2]) * t + a[:, 0:1]


def sample_spirals(batch: SpiralBatch, n: int) -> tuple[np.ndarray, ...]:
    """Poses at n evenly spaced arc lengths of every spiral.

    Returns (s, x, y, theta, kappa), each (N, n). Positions integrate cos/sin theta with
    three-point Gauss-Legendre on each of the n - 1 intervals (error far below a millimetre
    for the lattice's spirals), so this is also the accurate reference for the miss check.
    """
    if n < 2:
        raise ValueError(f"sample_spirals: n must be >= 2, got {n}")
    tk = np.linspace(0.0, 1.0, n)
    h = 1.0 / (n - 1)
    tg = (tk[:-1, None] + h * _GL_X[None, :]).ravel()  # ((n-1)*3,)
    th_g = _heading(batch.p, batch.sf, tg).reshape(-1, n - 1, 3)
    scale = (batch.sf * h)[:, None]
    dx = scale * (np.cos(th_g) @ _GL_W)
    dy = scale * (np.sin(th_g) @ _GL_W)
    xl = np.concatenate([np.zeros((len(batch.sf), 1)), np.cumsum(dx, axis=1)], axis=1)
    yl = np.concatenate([np.zeros((len(batch.sf), 1)), np.cumsum(dy, axis=1)], axis=1)
    c, s_ = np.cos(batch.theta0)[:, None], np.sin(batch.theta0)[:, None]
    x = batch.x0[:, None] + c * xl - s_ * yl
    y = batch.y0[:, None] + s_ * xl + c * yl
    theta = batch.theta0[:, None] + _heading(batch.p, batch.sf, tk)
    kappa = _kappa(batch.p, tk)
    s = batch.sf[:, None] * tk[None, :]
    return s, x, y, theta, kappa


def solve_spirals(start: np.ndarray, goal: np.ndarray, opts: SpiralOptions = SpiralOptions()
                  ) -> SpiralBatch:
    """Solve N cubic-spiral boundary value problems at once (Sec. 3.1.1, Newton's method).

    ``start`` and ``goal`` are (N, 4) arrays of (x, y, theta, kappa); theta must be continuous
    (unwrapped) between start and goal, since the spiral's heading change is theta_f - theta_0.
    Every spiral gets a status; unconverged ones keep their last iterate.
    """
    start = np.atleast_2d(np.asarray(start, dtype=float))
    goal = np.atleast_2d(np.asarray(goal, dtype=float))
    if start.shape != goal.shape or start.shape[1] != 4:
        raise ValueError(f"solve_spirals: start and goal must be (N, 4), got {start.shape}, {goal.shape}")
    n = start.shape[0]
    x0, y0, th0, k0 = start.T
    # Goal in the start frame, so theta0 = 0 inside Newton.
    c0, s0 = np.cos(th0), np.sin(th0)
    gx = c0 * (goal[:, 0] - x0) + s0 * (goal[:, 1] - y0)
    gy = -s0 * (goal[:, 0] - x0) + c0 * (goal[:, 1] - y0)
    gth = goal[:, 2] - th0
    k3 = goal[:, 3]
    chord = np.hypot(gx, gy)
    # Initial guess (Apollo-like): length from chord and heading change, linear curvature.
    sf = chord * (1.0 + gth**2 / 5.0)  # zero chord -> zero length -> singular below
    p = np.stack([k0, (2 * k0 + k3) / 3, (k0 + 2 * k3) / 3, k3], axis=1)
    # Make the guess heading-consistent: theta(1) = sf * (p0 + 3p1 + 3p2 + p3) / 8.
    with np.errstate(divide="ignore", invalid="ignore"):
        mid = np.where(sf > 0, (8.0 * gth / np.where(sf > 0, sf, 1.0) - k0 - k3) / 6.0, 0.0)
    p[:, 1] = mid
    p[:, 2] = mid

    status = np.full(n, -1, dtype=int)  # -1: still iterating
    iters = np.zeros(n, dtype=int)
    goal3 = np.stack([gx, gy, gth], axis=1)
    # Phase 1 (Apollo): residual and Jacobian by Simpson on 9 points, until every spiral has
    # converged or failed. Phase 2 (``refine`` steps): the residual by Gauss-Legendre on 8 x 3
    # points, the Jacobian still Simpson's; Simpson alone misses the goal by up to about a
    # centimetre on 40 m spirals that turn by a radian. All spirals iterate together; finished
    # ones are frozen by masks, which is cheaper than compacting small batches.
    fine = False
    it = 0
    while True:
        live = status < 0
        if not live.any():
            break
        th = sf[:, None] * (p @ _LAM9T)  # (N, 9), theta - theta0
        ct, st = np.cos(th), np.sin(th)
        if fine:
            thg = sf[:, None] * (p @ _LAMGLT)
            e = np.stack([sf * (np.cos(thg) @ _WGL), sf * (np.sin(thg) @ _WGL), th[:, -1]], axis=1)
        else:
            e = np.stack([sf * (ct @ _W9), sf * (st @ _W9), th[:, -1]], axis=1)
        e -= goal3
        conv = live & (np.abs(e[:, 0]) < opts.tol_pos) & (np.abs(e[:, 1]) < opts.tol_pos) & (
            np.abs(e[:, 2]) < opts.tol_heading)
        iters[live] = it
        if fine or opts.refine == 0:
            status[conv] = SpiralStatus.OK
        else:
            status[conv] = -2  # converged on Simpson: waits for phase 2
        live &= ~conv
        if it >= opts.max_iter:
            status[live] = SpiralStatus.ENDPOINT_MISS if fine else SpiralStatus.ITERATION_LIMIT
            live[:] = False
        if not live.any():
            if fine or opts.refine == 0 or not (status == -2).any():
                break
            fine = True  # every spiral is done with phase 1: start phase 2
            status[status == -2] = -1
            it += 1
            continue
        s2 = (sf * sf)[:, None]
        wst, wct = st * _W9, ct * _W9
        jac = np.empty((n, 3, 3))
        jac[:, 0, :2] = -s2 * (wst @ _LAM9[:, 1:3])
        jac[:, 1, :2] = s2 * (wct @ _LAM9[:, 1:3])
        jac[:, 2, :2] = sf[:, None] * _LAM9[-1, 1:3]
        jac[:, 0, 2] = (wct - wst * th).sum(axis=1)
        jac[:, 1, 2] = (wst + wct * th).sum(axis=1)
        jac[:, 2, 2] = th[:, -1] / np.where(sf > 0, sf, 1.0)
        det = np.linalg.det(jac)
        # Scale-free singularity test: |det| against the product of the column norms.
        cn = np.prod(np.sqrt((jac * jac).sum(axis=1)), axis=1)
        sing = live & (~(np.abs(det) > opts.singular_det * cn) | ~(sf > 0))
        status[sing] = SpiralStatus.SINGULAR
        live &= ~sing
        jac[~live] = np.eye(3)
        d = np.linalg.solve(jac, -e[:, :, None])[:, :, 0]
        d[~live] = 0.0
        # Safeguard: s_f stays positive and changes by at most a factor of 2 per step.
        d[:, 2] = np.clip(d[:, 2], -0.5 * sf, sf)
        p[:, 1:3] += d[:, :2]
        sf = sf + d[:, 2]
        if opts.refine and not fine:
            pass
        it += 1
        if it > opts.max_iter + opts.refine + 1:  # cannot happen; guards the loop
            status[status < 0] = SpiralStatus.ITERATION_LIMIT
            break

    status[status == -2] = SpiralStatus.OK
    status[status < 0] = SpiralStatus.ITERATION_LIMIT
    batch = SpiralBatch(x0.copy(), y0.copy(), th0.copy(), p, sf, status, iters)
    return _check(batch, goal, opts)


def _check(batch: SpiralBatch, goal: np.ndarray, opts: SpiralOptions) -> SpiralBatch:
    """Circle and endpoint-miss checks on converged spirals (accurate integration)."""
    ok = np.flatnonzero(batch.status == SpiralStatus.OK)
    if ok.size == 0:
        return batch
    sub = batch.subset(ok)
    _, x, y, theta, kappa = sample_spirals(sub, 17)
    # Total absolute turning: integral of |kappa| ds (trapezoid on 17 points is plenty here).
    turn = np.abs(kappa)
    turn = (turn[:, :-1] + turn[:, 1:]).sum(axis=1) * 0.5 * sub.sf / 16.0
    circle = turn >= opts.circle_turn
    miss = (np.hypot(x[:, -1] - goal[ok, 0], y[:, -1] - goal[ok, 1]) > opts.miss_pos) | (
        np.abs(theta[:, -1] - goal[ok, 2]) > opts.miss_heading)
    status = batch.status.copy()
    status[ok[miss]] = SpiralStatus.ENDPOINT_MISS
    status[ok[circle]] = SpiralStatus.CIRCLE
    return SpiralBatch(batch.x0, batch.y0, batch.theta0, batch.p, batch.sf, status, batch.iterations)
