"""What the lower level does when the MPCC fails (docs/design.md, "Numerics worth knowing").

A solve fails when the solver does not converge, returns non-finite numbers, or needs slack
above a small threshold on the boundary or collision constraints (L1 slack keeps the problem
feasible but can hide a collision).  The chain is then: the previous plan shifted by one cycle,
if it still satisfies the constraints in numpy, else a braking plan along the reference path
(rolled out by one CasADi function, :class:`BrakeRollouts`). Both are always finite.
"""
from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import casadi as ca
import numpy as np

from planners.geometry import pure_pursuit_steer
from planners.lower.model import NX, rk4_step, yaw_rate
from planners.lower.solvers import BufferedFunction
from planners.lower.terms import (
    Rows,
    boundary_terms,
    circle_layout,
    collision_terms,
    contouring,
    corner_terms,
    obstacle_frame,
    path_rows,
    window_rows,
)
from planners.poly import piece_index
from planners.types import ReferencePath, VehicleParams


def shift_trajectory(
    times: np.ndarray, z: np.ndarray, u: np.ndarray, dt: float, new_times: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """A trajectory planned at t_0 seen one cycle (dt) later, in the new ego frame.

    States are interpolated at new_times + dt (the grid is not uniform), inputs held piecewise
    constant; positions, heading and s are re-expressed relative to the predicted pose at dt
    (the new ego axis system).  Times beyond the old horizon repeat its last node.
    """
    t = new_times + dt
    zs = np.stack([np.interp(t, times, z[:, j]) for j in range(z.shape[1])], axis=1)
    o = np.array([np.interp(dt, times, z[:, j]) for j in range(z.shape[1])])
    c, s = np.cos(o[3]), np.sin(o[3])
    dx, dy = zs[:, 0] - o[0], zs[:, 1] - o[1]
    zs[:, 0], zs[:, 1] = c * dx + s * dy, -s * dx + c * dy
    zs[:, 3] -= o[3]
    zs[:, 5] -= o[5]
    idx = piece_index(times, t[:-1])  # u has one row per interval of times
    return zs, u[idx].copy()


def boundary_margin(z: np.ndarray, path: ReferencePath, vehicle: VehicleParams, corners: bool = True) -> np.ndarray:
    """Eq. (14) (and the body corners, :func:`planners.lower.corner_terms`) on the whole
    path, numpy: the smallest safe distance to the boundaries, per node."""
    rows = path_rows(path)
    c = contouring(z, rows, vehicle)
    margin = np.minimum(*boundary_terms(c))
    out: np.ndarray = np.minimum(margin, np.min(corner_terms(z, rows, c, vehicle), axis=0)) if corners else margin
    return out


def collision_margin(z: np.ndarray, obstacle_data: np.ndarray, active: np.ndarray, vehicle: VehicleParams, n_circles: int = 4) -> np.ndarray:
    """Eq. (16) at nodes 1..m (:func:`planners.lower.collision_terms`): min over active
    obstacles and circles."""
    return node_collision_margin(z[1:], obstacle_data, active, vehicle, n_circles)


def _active_slots(obstacle_data: np.ndarray, idx: np.ndarray, vehicle: VehicleParams,
                  n_circles: int) -> tuple[np.ndarray, np.ndarray, float]:
    """The slots ``idx`` of obstacle_data (slots, n, 5) as fields (5, obstacles, n), with the ego
    circles' offsets shaped (1, circles, 1, 1) to broadcast against them, and their radius."""
    offsets, r = circle_layout(vehicle, n_circles)
    return np.asarray(obstacle_data)[idx].transpose(2, 0, 1), offsets[None, :, None, None], r


def node_collision_margin(nodes: np.ndarray, obstacle_data: np.ndarray, active: np.ndarray, vehicle: VehicleParams,
                          n_circles: int = 4) -> np.ndarray:
    """Eq. (16) for states (n, 6) against obstacle_data (slots, n, 5) node by node: min over the
    active obstacles and the circles, every pair in one broadcast collision_terms call."""
    idx = np.flatnonzero(active)
    if idx.size == 0:
        return np.full(len(nodes), np.inf)
    obstacles, offsets, r = _active_slots(obstacle_data, idx, vehicle, n_circles)
    terms = collision_terms(nodes, obstacles, offsets, r)[0]  # (circles, obstacles, n)
    out: np.ndarray = terms.min(axis=(0, 1))
    return out


def blocked_distance(path: ReferencePath, obstacle_data: np.ndarray, active: np.ndarray, vehicle: VehicleParams,
                     n_circles: int, reach: float, ds: float = 0.5) -> np.ndarray:
    """Per node 1..m of obstacle_data (slots, m, 5): the least distance s in [0, reach] along
    the path at which the ego, its centroid on the path and its heading the path's, would have a
    circle inside an active ellipse of eq. (16) predicted for that node [m] (inf: none on [0,
    reach]; 0: already at s = 0)."""
    s = np.arange(0.0, max(reach, 0.0) + ds, ds)
    x, y, phi = path.evaluate(np.minimum(s, path.breaks[-1]))[:3]
    samples = np.zeros((len(s), NX))
    samples[:, 0], samples[:, 1], samples[:, 3], samples[:, 5] = x, y, phi, s
    m = np.asarray(obstacle_data).shape[1]
    nodes = np.tile(samples, (m, 1))  # node k's predictions against every sample: k-major
    data = np.repeat(np.asarray(obstacle_data), len(s), axis=1)
    inside = (node_collision_margin(nodes, data, active, vehicle, n_circles) < 0.0).reshape(m, len(s))
    first = np.argmax(inside, axis=1)
    return np.where(inside.any(axis=1), s[first], np.inf)


def box_margin(nodes: np.ndarray, obstacle_data: np.ndarray, active: np.ndarray, boxes: np.ndarray,
               vehicle: VehicleParams, n_circles: int = 4) -> float:
    """The least distance from the ego circles of states (n, 6) to the active obstacles' boxes
    (``boxes`` (slots, 2): length, width) at the same nodes of obstacle_data (slots, n, 5), less
    the circle radius [m] (inf: no active obstacle). Exact where eq. (16)'s ellipse is not: inside
    it, the ellipse's level sets cut into the box's corners."""
    idx = np.flatnonzero(active)
    if idx.size == 0 or len(nodes) == 0:
        return math.inf
    obstacles, offsets, r = _active_slots(obstacle_data, idx, vehicle, n_circles)
    lon, lat = obstacle_frame(nodes, obstacles, offsets)[0]  # (circles, obstacles, n)
    half = 0.5 * np.asarray(boxes, dtype=float)[idx]
    out = np.hypot(np.maximum(np.abs(lon) - half[:, 0, None], 0.0), np.maximum(np.abs(lat) - half[:, 1, None], 0.0))
    return float(np.min(out)) - r


def safety_violation(
    z: np.ndarray, path: ReferencePath, obstacle_data: np.ndarray, active: np.ndarray, vehicle: VehicleParams,
    corners: bool = True, n_circles: int = 4, allowance: np.ndarray | float = 0.0, rollover: bool = True,
) -> float:
    """How far the plan leaves the boundaries (14) (with the body corners unless ``corners`` is
    False) [m], the ellipses (16) [radii] or rollover (17e) [m/s^2; not with ``rollover`` False]
    on nodes 1..m, the largest of them (0: inside all; inf: not finite); (14) and (16) at each
    node less its ``allowance`` (one per node 1..m, MPCCConfig.replay_slope)."""
    if not np.all(np.isfinite(z)):
        return math.inf
    worst = np.maximum(-boundary_margin(z[1:], path, vehicle, corners),
                       -collision_margin(z, obstacle_data, active, vehicle, n_circles)) - allowance
    lat = np.abs(z[1:, 2] * yaw_rate(z[1:, 2], z[1:, 4], vehicle)) - vehicle.lat_max if rollover else np.zeros(1)
    return max(0.0, float(np.max(worst)), float(np.max(lat)))


def present_margins(
    z0: np.ndarray, path: ReferencePath, obstacle_data: np.ndarray, active: np.ndarray, vehicle: VehicleParams,
    corners: bool = True, n_circles: int = 4,
) -> tuple[float, float]:
    """The current state z0's margin to the boundaries (14) [m] and to the ellipses (16) at node 1
    (the earliest prediction) [radii]; negative: z0 itself is outside."""
    z = np.stack([z0, z0])
    return (float(np.min(boundary_margin(z[1:], path, vehicle, corners))),
            float(np.min(collision_margin(z, obstacle_data[:, :1], active, vehicle, n_circles), initial=np.inf)))


def _brake_input(zk: ca.SX, rows: Rows, dt: ca.SX, vehicle: VehicleParams, decel: ca.SX, lookahead: float,
                 lat_limit: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(steering rate, acceleration) of one braking step from state zk: pure pursuit of the
    path at look-ahead max(3 m, lookahead * v) from the reference point s_c of (13), the
    curvature limited to lat_limit / v^2 of (17e) (below 0.1 m/s no limit), the steering rate
    within its bound; braking at ``decel`` to v = 0 exactly, never reversing."""
    x, y, v, phi, delta = (zk[i] for i in range(5))
    s_c = contouring(zk, rows)["s_c"]
    ld = ca.fmax(3.0, lookahead * v)
    tx, ty = rows(s_c + ld, (0, 1))
    target = pure_pursuit_steer(x, y, phi, tx, ty, ld, vehicle.wheelbase, ca)
    limit = ca.fmin(vehicle.steer_max, ca.atan(lat_limit * vehicle.wheelbase / ca.fmax(v**2, 1e-2)))
    target = ca.fmin(ca.fmax(target, -limit), limit)
    ddelta = ca.fmin(ca.fmax((target - delta) / dt, -vehicle.steer_rate_max), vehicle.steer_rate_max)
    return ddelta, -ca.fmin(decel, v / dt)


class BrakeRollouts:
    """``n`` braking rollouts (:func:`_brake_input` per step, RK4) as one CasADi function of
    (z0, the whole path's breaks and coefficients, decel (n,), lat_limit (n,)) -> states
    (n, m + 1, 6), inputs (n, m, 2). Evaluated in CasADi's virtual machine, no compiler: about
    30x faster than the same rollouts stepped in numpy. Built once per (grid, vehicle, path
    shape, look-ahead)."""

    def __init__(self, dts: Sequence[float], vehicle: VehicleParams, pieces: int, order: int, lookahead: float,
                 n: int) -> None:
        zk = ca.SX.sym("z", NX)
        params = ca.SX.sym("path", pieces + 1 + 5 * pieces * (order + 1))
        decel, lat, dt = ca.SX.sym("decel"), ca.SX.sym("lat_limit"), ca.SX.sym("dt")
        rows = window_rows(params, pieces, order)  # the whole path as one window
        ddelta, acc = _brake_input(zk, rows, dt, vehicle, decel, lookahead, lat)
        uk = ca.vertcat(ddelta, acc)
        nxt = rk4_step(zk, uk, dt, vehicle)
        nxt = ca.vertcat(nxt[:2], ca.fmax(nxt[2], 0.0), nxt[3:])
        # one step as an SX function, accumulated over the grid (the step's dt an input) and mapped
        # over the rollouts: the expression graph of one step only, built in milliseconds
        step = ca.Function("brake_step", [zk, params, decel, lat, dt], [nxt, uk])
        m = len(dts)
        acc_fn = step.mapaccum("brake_steps", m, [0], [0])  # state accumulated, path and the rest per step
        z0 = ca.MX.sym("z0", NX)
        p_mx, d_mx, l_mx = ca.MX.sym("path", params.numel()), ca.MX.sym("decel"), ca.MX.sym("lat_limit")
        zs, us = acc_fn(z0, ca.repmat(p_mx, 1, m), ca.repmat(d_mx, 1, m), ca.repmat(l_mx, 1, m),
                        ca.DM(np.asarray(dts, dtype=float)).T)
        one = ca.Function("brake", [z0, p_mx, d_mx, l_mx], [ca.horzcat(z0, zs), us])
        self._m, self._n = m, n
        self._fn = BufferedFunction(one.map(n))

    def __call__(self, z0: np.ndarray, path: ReferencePath, decel: np.ndarray, lat_limit: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        params = np.concatenate([np.asarray(path.breaks, dtype=float), np.asarray(path.coeffs, dtype=float).ravel()])
        lat = np.minimum(np.asarray(lat_limit, dtype=float), 1e9)  # inf: no limit (arctan -> pi / 2)
        out, _ = self._fn([np.tile(z0, self._n), np.tile(params, self._n), decel, lat])
        z, u = out.values()  # column-major (6, m + 1) blocks side by side, one per rollout
        return (z.reshape(self._n, self._m + 1, NX), u.reshape(self._n, self._m, 2))


@functools.lru_cache(maxsize=16)
def _rollouts(dts: tuple[float, ...], vehicle: VehicleParams, pieces: int, order: int, lookahead: float,
              n: int) -> BrakeRollouts:
    return BrakeRollouts(dts, vehicle, pieces, order, lookahead, n)


def prepare_braking(path: ReferencePath, dts: Sequence[float], vehicle: VehicleParams, lookahead: float = 1.0) -> None:
    """Build the rollouts :func:`braking_plan` uses for paths shaped like ``path`` (the first plan
    alone, then the other four): about 0.1 s each, which no control cycle should pay."""
    _, pieces, k = np.asarray(path.coeffs).shape
    for n in (1, 4):
        _rollouts(tuple(float(d) for d in dts), vehicle, int(pieces), int(k) - 1, float(lookahead), n)


def _brake_rollouts(z0: np.ndarray, path: ReferencePath, dts: np.ndarray, vehicle: VehicleParams,
                    decel: np.ndarray, lookahead: float, lat_limit: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """B braking rollouts at once, one per (decel, lat_limit) pair (lat_limit inf: no curvature
    limit): states (B, m + 1, 6), inputs (B, m, 2)."""
    _, pieces, k = np.asarray(path.coeffs).shape
    fn = _rollouts(tuple(float(d) for d in dts), vehicle, int(pieces), int(k) - 1, float(lookahead), len(decel))
    z, u = fn(z0, path, np.asarray(decel, dtype=float), lat_limit)
    if np.all(np.isfinite(z)):
        return z, u
    # a broken path (non-finite pursuit target): brake straight
    z = np.empty((len(decel), len(dts) + 1, NX))
    u = np.zeros((len(decel), len(dts), 2))
    z[:, 0] = z0
    for k_, dt in enumerate(dts):
        u[:, k_, 1] = -np.minimum(decel, z[:, k_, 2] / dt)
        z[:, k_ + 1] = rk4_step(z[:, k_], u[:, k_], dt, vehicle)
        z[:, k_ + 1, 2] = np.maximum(z[:, k_ + 1, 2], 0.0)
    return z, u


def braking_plan(
    z0: np.ndarray, path: ReferencePath, dts: np.ndarray, vehicle: VehicleParams, decel: float, lookahead: float = 1.0,
    obstacle_data: np.ndarray | None = None, active: np.ndarray | None = None, n_circles: int = 4,
) -> tuple[np.ndarray, np.ndarray, bool]:
    """Brake at ``decel`` to standstill while steering along the reference path (pure pursuit
    with look-ahead max(3 m, lookahead * v)), steering rate within its bound, and the curvature
    limited to lat_max / v^2 of (17e); the limit is dropped, then the deceleration raised to the
    ego's full braking, then the path left for braking straight on, only while the plan would
    collide or leave the road; the least bad plan of the five is returned (the other four are
    rolled out only when the first fails), with True when it is not the first (braking for an
    obstacle or the road's edge).  Never raises."""
    z0 = np.nan_to_num(np.asarray(z0, dtype=float))
    z0[2] = max(z0[2], 0.0)
    full = max(-vehicle.accel_min, decel)
    # in this order: at decel within (17e), without the curvature limit, then both at full braking,
    # then full braking straight on (lat_limit 0: the wheels to the centre). Every other plan follows
    # the path: alongside a slower car in the lane the path turned into, each one ran into it
    # (map-e6mini, stress seed 30005: the ego at 10 m/s 2.5 m beside a car at 8.5 braked, fell back
    # along it and turned in behind its front)
    decels = np.array([decel, decel, full, full, full])
    lats = np.array([vehicle.lat_max, np.inf, vehicle.lat_max, np.inf, 0.0])
    dts = np.asarray(dts, dtype=float)

    def badness(z: np.ndarray) -> np.ndarray:  # (plans, m + 1, 6) -> how far each leaves the road / ellipses
        nb, n = z.shape[0], z.shape[1]
        try:
            flat = z.reshape(nb * n, 6)
            bad = np.maximum(0.0, -boundary_margin(flat, path, vehicle, True).reshape(nb, n)[:, 1:].min(axis=1))
            if obstacle_data is not None and active is not None and np.any(active):
                nodes = z[:, 1:].reshape(nb * (n - 1), NX)  # every plan's nodes 1..m against the same predictions
                coll = node_collision_margin(nodes, np.tile(obstacle_data, (1, nb, 1)), active, vehicle,
                                             n_circles).reshape(nb, n - 1).min(axis=1)
                bad = bad + 10.0 * np.maximum(0.0, -coll)
            out: np.ndarray = np.where(np.isfinite(bad), bad, np.inf)
        except Exception:  # noqa: BLE001 - the checks must not stop the brake
            out = np.full(nb, np.inf)
        return out

    # the first alone (the rest are rolled out only when it collides or leaves the road: a fallback
    # cycle's cost, 1.3 of 2.6 ms in a heavy overtake cycle)
    z, u = _brake_rollouts(z0, path, dts, vehicle, decels[:1], lookahead, lats[:1])
    bad = badness(z)
    if bad[0] > 0.0:
        z2, u2 = _brake_rollouts(z0, path, dts, vehicle, decels[1:], lookahead, lats[1:])
        z, u, bad = np.concatenate([z, z2]), np.concatenate([u, u2]), np.concatenate([bad, badness(z2)])
    ok = np.flatnonzero(bad <= 0.0)
    best = int(ok[0]) if ok.size else int(np.argmin(bad))  # argmin of all-inf is the first plan
    return z[best], u[best], best != 0


class Replay:
    """Inputs applied from z_0 on the horizon grid, speeds kept >= 0 by capping the
    deceleration and steering rates clipped to their bound: (z0, u) -> (z, u_used).

    One CasADi function built per grid (about 50x faster than looping over numpy RK4 steps).
    """

    def __init__(self, dts: Sequence[float], vehicle: VehicleParams) -> None:
        z0 = ca.SX.sym("z0", NX)
        u = ca.SX.sym("u", len(dts), 2)
        zk, zs, us = z0, [z0.T], []
        for k, dt in enumerate(dts):
            ddelta = ca.fmin(ca.fmax(u[k, 0], -vehicle.steer_rate_max), vehicle.steer_rate_max)
            acc = ca.fmax(u[k, 1], -zk[2] / dt)
            uk = ca.vertcat(ddelta, acc)
            zk = rk4_step(zk, uk, dt, vehicle)
            zs.append(zk.T)
            us.append(uk.T)
        self._m = len(dts)
        self._fn = BufferedFunction(ca.Function("replay", [z0, u.T], [ca.vertcat(*zs).T, ca.vertcat(*us).T]))

    def __call__(self, z0: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out, _ = self._fn([z0, np.asarray(u, dtype=float)])  # row-major u is column-major u.T
        z, uu = out.values()
        return z.reshape(self._m + 1, NX), uu.reshape(self._m, 2)
