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
from functools import lru_cache

import numpy as np

from planners.types import bounded, check_bounds


class SpiralStatus(IntEnum):
    """Outcome of one spiral problem (Sec. 3.1.1 lists the first three failures)."""

    OK = 0
    CIRCLE = 1  # a Newton iterate turns by a full circle (|theta - theta0| >= circle_turn)
    ITERATION_LIMIT = 2  # Newton did not converge within max_iter
    SINGULAR = 3  # the Newton Jacobian cannot be inverted
    ENDPOINT_MISS = 4  # Simpson's rule converged, an accurate integration misses the goal by more
    # than miss_pos / miss_heading (refine=0: checked after Newton; refine=1: phase 2 ran out)


@dataclass(frozen=True)
class SpiralOptions:
    """Newton settings (Sec. 3.1.1).

    Phase 1 is Apollo's Newton with Simpson's rule on 9 points; with ``refine`` = 1 a spiral whose
    Simpson residual is below ``switch_pos`` continues on a Gauss-Legendre residual (phase 2)
    until that is below ``tol_pos`` (or below ``accept_pos`` before one last step). ``refine`` = 0
    is Apollo's method alone, with the miss check against an accurate integration afterwards.
    """

    max_iter: int = bounded(20, min=1)
    tol_pos: float = bounded(1e-4, gt=0.0)  # [m]
    tol_heading: float = bounded(1e-6, gt=0.0)  # [rad]
    miss_pos: float = bounded(5e-3, gt=0.0)  # endpoint miss threshold against an accurate integration [m]
    miss_heading: float = bounded(1e-3, gt=0.0)  # [rad]
    singular_det: float = bounded(1e-10, gt=0.0)  # |det J| below this (scaled, see solve_spirals) is singular
    circle_turn: float = bounded(2.0 * np.pi, gt=0.0)  # turn from the start heading that counts as a circle [rad]
    refine: int = bounded(1, min=0, max=1)  # 0: Apollo's Simpson-only Newton; 1: then polish on an accurate residual
    switch_pos: float = bounded(1e-2, gt=0.0)  # Simpson residual at which phase 2 starts [m]
    switch_heading: float = bounded(1e-3, gt=0.0)  # [rad]
    accept_pos: float = bounded(1e-2, gt=0.0)  # phase 2: a residual below this is finished by one last step [m]

    def __post_init__(self) -> None:
        check_bounds(self)  # the ranges bounded() declares; refine must also be a whole number
        if self.refine not in (0, 1):
            raise ValueError(f"SpiralOptions.refine must be 0 or 1, got {self.refine!r}")


# Lagrange basis on t = s / s_f at the knots 0, 1/3, 2/3, 1: kappa(t) = sum_j a_j t^j, a = VINV @ p.
_KNOTS = np.array([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0])
_VINV = np.linalg.inv(np.vander(_KNOTS, 4, increasing=True))
# Simpson's rule on 9 points (8 intervals) of t in [0, 1].
_T9 = np.linspace(0.0, 1.0, 9)
_W9 = np.array([1, 4, 2, 4, 2, 4, 2, 4, 1], dtype=float) / 24.0
# Lam[k, i] = integral_0^{t_k} L_i(tau) d tau, the heading change per unit s_f due to p_i.
_LAM9 = (np.stack([_T9, _T9**2 / 2, _T9**3 / 3, _T9**4 / 4], axis=1)) @ _VINV
_LAM9T = _LAM9.T.copy()
_M9 = np.stack([_W9, _W9 * _LAM9[:, 1], _W9 * _LAM9[:, 2]], axis=1)  # (9, 3)
_U5 = np.array([0.0, 0.25, 0.5, 0.75, 1.0, 1.0 / 3.0, 2.0 / 3.0])
_W5 = np.array([1.0, 4.0, 2.0, 4.0, 1.0]) / 12.0
# d/du and d2/du2 of (u^2, u^3, u^4, u^5) at the nodes _U5: rows b2..b5, columns nodes
_Q1 = np.stack([2 * _U5, 3 * _U5**2, 4 * _U5**3, 5 * _U5**4])
_Q2 = np.stack([2 + 0 * _U5, 6 * _U5, 12 * _U5**2, 20 * _U5**3])
# Three-point Gauss-Legendre on [0, 1] for the accurate integration of x, y.
_GL_X = (np.array([-np.sqrt(0.6), 0.0, np.sqrt(0.6)]) + 1.0) / 2.0
_GL_W = np.array([5.0, 8.0, 5.0]) / 18.0
# Composite Gauss-Legendre, 4 intervals x 3 points, for the refined residual (sixth order:
# below 0.1 mm on the lattice's spirals, against Simpson-9's centimetre).
_NGL = 4
_TGL = ((np.arange(_NGL)[:, None] + _GL_X[None, :]) / _NGL).ravel()
_WGL = np.tile(_GL_W / _NGL, _NGL)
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
        ok: np.ndarray = self.status == SpiralStatus.OK
        return ok

    def kappa_poly(self) -> np.ndarray:
        """Curvature coefficients in ascending powers of s: (N, 4)."""
        a = self.p @ _VINV.T  # in t
        sf = np.where(self.sf > 0, self.sf, 1.0)
        coeffs: np.ndarray = a / sf[:, None] ** np.arange(4)
        return coeffs

    def subset(self, idx: np.ndarray | slice) -> SpiralBatch:
        return SpiralBatch(self.x0[idx], self.y0[idx], self.theta0[idx], self.p[idx],
                           self.sf[idx], self.status[idx], self.iterations[idx])


@lru_cache(maxsize=16)
def _sample_basis(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For n evenly spaced nodes t_k: (t_k, heading basis at the 3 (n-1) Gauss-Legendre points,
    heading basis at the nodes, curvature basis at the nodes); theta - theta0 = s_f * p @ B.T."""
    tk = np.linspace(0.0, 1.0, n)
    tg = (tk[:-1, None] + _GL_X[None, :] / (n - 1)).ravel()

    def lam(t: np.ndarray) -> np.ndarray:
        return np.stack([t, t**2 / 2, t**3 / 3, t**4 / 4], axis=1) @ _VINV

    kap = np.stack([np.ones_like(tk), tk, tk**2, tk**3], axis=1) @ _VINV
    return tk, lam(tg).T.copy(), lam(tk).T.copy(), kap.T.copy()


def sample_spirals(batch: SpiralBatch, n: int) -> tuple[np.ndarray, ...]:
    """Poses at n evenly spaced arc lengths of every spiral.

    Returns (s, x, y, theta, kappa), each (N, n). Positions integrate cos/sin theta with
    three-point Gauss-Legendre on each of the n - 1 intervals (error far below a millimetre
    for the lattice's spirals), so this is also the accurate reference for the miss check.
    """
    if n < 2:
        raise ValueError(f"sample_spirals: n must be >= 2, got {n}")
    tk, bg, bk, kb = _sample_basis(n)
    sf = batch.sf
    th_g = (sf[:, None] * (batch.p @ bg)).reshape(-1, n - 1, 3)
    scale = (sf / (n - 1))[:, None]
    zeros = np.zeros((len(sf), 1))
    xl = np.concatenate([zeros, np.cumsum(scale * (np.cos(th_g) @ _GL_W), axis=1)], axis=1)
    yl = np.concatenate([zeros, np.cumsum(scale * (np.sin(th_g) @ _GL_W), axis=1)], axis=1)
    c, s_ = np.cos(batch.theta0)[:, None], np.sin(batch.theta0)[:, None]
    x = batch.x0[:, None] + c * xl - s_ * yl
    y = batch.y0[:, None] + s_ * xl + c * yl
    theta = batch.theta0[:, None] + sf[:, None] * (batch.p @ bk)
    kappa = batch.p @ kb
    s = sf[:, None] * tk[None, :]
    return s, x, y, theta, kappa


def _initial_guess(gx: np.ndarray, gy: np.ndarray, gth: np.ndarray, k0: np.ndarray,
                   k3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start values of (s_f, p) in the start frame.

    Where the goal lies ahead with a moderate heading change, from the quintic y(x) that
    matches position, slope and curvature at both ends (its curvature at x_f/3 and 2 x_f/3, its
    arc length); this saves one or two Newton steps on lattice spirals. Elsewhere Apollo's
    guess s_f = chord * (1 + dtheta^2 / 5) with a heading-consistent constant middle curvature.
    """
    chord = np.hypot(gx, gy)
    sf = chord * (1.0 + gth**2 / 5.0)
    pos = sf > 0
    mid = np.where(pos, (8.0 * gth / np.where(pos, sf, 1.0) - k0 - k3) / 6.0, 0.0)
    p = np.stack([k0, mid, mid, k3], axis=1)
    ahead = (gx > 0.2 * chord) & (np.abs(gth) < 1.2) & pos
    if ahead.any():
        x1 = np.where(ahead, gx, 1.0)
        tn = np.tan(np.where(ahead, gth, 0.0))
        sec2 = 1.0 + tn * tn
        b2 = k0 * x1 * x1 / 2.0
        r0 = gy - b2
        r1 = x1 * tn - 2.0 * b2
        r2 = k3 * sec2 * np.sqrt(sec2) * x1 * x1 - 2.0 * b2
        coef = np.stack([b2, 10.0 * r0 - 4.0 * r1 + 0.5 * r2, -15.0 * r0 + 7.0 * r1 - r2,
                         6.0 * r0 - 3.0 * r1 + 0.5 * r2], axis=1)  # b2..b5 of y = sum b_j u^j
        d1 = (coef @ _Q1) / x1[:, None]  # dy/dx at u = 0, 1/4, .., 1, 1/3, 2/3
        d2 = (coef @ _Q2[:, 5:]) / (x1 * x1)[:, None]  # d2y/dx2 at u = 1/3, 2/3
        g = 1.0 + d1 * d1
        kap = d2 / (g[:, 5:] * np.sqrt(g[:, 5:]))
        sf = np.where(ahead, x1 * (np.sqrt(g[:, :5]) @ _W5), sf)
        p[:, 1] = np.where(ahead, kap[:, 0], p[:, 1])
        p[:, 2] = np.where(ahead, kap[:, 1], p[:, 2])
    return sf, p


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
    sf, p = _initial_guess(gx, gy, gth, k0, k3)

    status = np.full(n, -1, dtype=int)  # -1: still iterating
    # A zero-length guess (goal on the start point): d/dp of the end pose vanishes with s_f.
    status[~(sf > 1e-9)] = SpiralStatus.SINGULAR
    iters = np.zeros(n, dtype=int)
    # Phase 1 (Apollo): residual and Jacobian by Simpson on 9 points. Phase 2 (``refine``): once a
    # spiral's Simpson residual is below ``switch_pos``, its residual is taken by Gauss-Legendre
    # on 4 x 3 points (the Jacobian stays Simpson's) until it converges on that; Simpson alone
    # misses the goal by up to about a centimetre on 40 m spirals that turn by a radian. All
    # spirals iterate together and finished ones are frozen by masks (cheaper than compacting
    # batches of ~100); the 3x3 Newton systems are solved by Cramer's rule.
    fine = np.zeros(n, dtype=bool)
    c_p = _LAM9[-1, 1]  # d theta(1) / d p1 = d theta(1) / d p2 = s_f * 3 / 8
    for it in range(opts.max_iter + 1):
        live = status < 0
        if not live.any():
            break
        th = sf[:, None] * (p @ _LAM9T)  # (N, 9): theta - theta0 at the Simpson nodes
        ct, st = np.cos(th), np.sin(th)
        cm, sm = ct @ _M9, st @ _M9  # (N, 3): sums of w, w * lam1, w * lam2 times cos / sin
        ex = sf * cm[:, 0] - gx
        ey = sf * sm[:, 0] - gy
        eth = th[:, -1] - gth
        # Circle (Sec. 3.1.1): the iterate turns by a full circle from the start heading.
        circle = live & (np.abs(th).max(axis=1) >= opts.circle_turn)
        status[circle] = SpiralStatus.CIRCLE
        live &= ~circle
        small_th = np.abs(eth) < opts.tol_heading
        if opts.refine:
            fine |= live & (np.abs(ex) < opts.switch_pos) & (np.abs(ey) < opts.switch_pos) & (
                np.abs(eth) < opts.switch_heading)
            idx = np.flatnonzero(live & fine)
            if idx.size:
                sfi = sf[idx]
                thg = sfi[:, None] * (p[idx] @ _LAMGLT)
                ex[idx] = sfi * (np.cos(thg) @ _WGL) - gx[idx]
                ey[idx] = sfi * (np.sin(thg) @ _WGL) - gy[idx]
        conv = live & (np.abs(ex) < opts.tol_pos) & (np.abs(ey) < opts.tol_pos) & small_th
        if opts.refine:
            conv &= fine
        status[conv] = SpiralStatus.OK
        iters[live] = it
        live &= ~conv
        if it == opts.max_iter:
            near = (np.hypot(ex, ey) < opts.miss_pos) & (np.abs(eth) < opts.miss_heading)
            status[live & fine & near] = SpiralStatus.OK
            status[live & fine & ~near] = SpiralStatus.ENDPOINT_MISS
            status[live & ~fine] = SpiralStatus.ITERATION_LIMIT
            break
        if not live.any():
            break
        s2 = sf * sf
        j11, j12 = -s2 * sm[:, 1], -s2 * sm[:, 2]
        j21, j22 = s2 * cm[:, 1], s2 * cm[:, 2]
        j13 = cm[:, 0] - (st * th) @ _W9
        j23 = sm[:, 0] + (ct * th) @ _W9
        c = sf * c_p
        pos = sf > 0
        j33 = np.where(pos, th[:, -1] / np.where(pos, sf, 1.0), 0.0)
        m1 = j22 * j33 - j23 * c
        m2 = j21 * j33 - j23 * c
        m3 = (j21 - j22) * c
        det = j11 * m1 - j12 * m2 + j13 * m3
        # Scale-free singularity test: |det| against the product of the column norms.
        cn = (np.sqrt(j11 * j11 + j21 * j21 + c * c) * np.sqrt(j12 * j12 + j22 * j22 + c * c)
              * np.sqrt(j13 * j13 + j23 * j23 + j33 * j33))
        sing = live & ~((np.abs(det) > opts.singular_det * cn) & pos)
        status[sing] = SpiralStatus.SINGULAR
        live &= ~sing
        r1, r2, r3 = -ex, -ey, -eth
        inv = np.where(live, 1.0 / np.where(live, det, 1.0), 0.0)
        q1 = r2 * j33 - j23 * r3
        q2 = r2 * c - j22 * r3
        q3 = j21 * r3 - r2 * c
        d1 = (r1 * m1 - j12 * q1 + j13 * q2) * inv
        d2 = (j11 * q1 - r1 * m2 + j13 * q3) * inv
        d3 = (-j11 * q2 - j12 * q3 + r1 * m3) * inv
        # Safeguard: s_f stays positive and changes by at most a factor of 2 per step.
        d3 = np.minimum(np.maximum(d3, -0.5 * sf), sf)
        p[:, 1] += d1
        p[:, 2] += d2
        sf = sf + d3
        if opts.refine:
            # Newton from a phase-2 residual below accept_pos lands within ~accept_pos * 1e-3
            # (quadratic convergence; the Simpson Jacobian is accurate to ~1e-3): accept the
            # step without evaluating again. Tests check the result against DOP853.
            last = live & fine & (np.abs(ex) < opts.accept_pos) & (np.abs(ey) < opts.accept_pos) & (
                np.abs(eth) < opts.switch_heading)
            status[last] = SpiralStatus.OK
            iters[last] = it + 1

    status[status < 0] = SpiralStatus.ITERATION_LIMIT
    batch = SpiralBatch(x0.copy(), y0.copy(), th0.copy(), p, sf, status, iters)
    return _check(batch, goal, opts)


def _check(batch: SpiralBatch, goal: np.ndarray, opts: SpiralOptions) -> SpiralBatch:
    """Without refinement (Apollo's Simpson-only Newton): the endpoint-miss check against an
    accurate integration. With it, phase 2 already converged on that integration."""
    ok = np.flatnonzero(batch.status == SpiralStatus.OK)
    if opts.refine or ok.size == 0:
        return batch
    status = batch.status.copy()
    _, x, y, theta, _ = sample_spirals(batch.subset(ok), 9)
    miss = (np.hypot(x[:, -1] - goal[ok, 0], y[:, -1] - goal[ok, 1]) > opts.miss_pos) | (
        np.abs(theta[:, -1] - goal[ok, 2]) > opts.miss_heading)
    status[ok[miss]] = SpiralStatus.ENDPOINT_MISS
    return SpiralBatch(batch.x0, batch.y0, batch.theta0, batch.p, batch.sf, status, batch.iterations)
