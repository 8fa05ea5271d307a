"""What the lower level does when the MPCC fails (docs/design.md, "Numerics worth knowing").

A solve fails when the solver does not converge, returns non-finite numbers, or needs slack
above a small threshold on the boundary or collision constraints (L1 slack keeps the problem
feasible but can hide a collision).  The chain is then: the previous plan shifted by one cycle,
if it still satisfies the constraints in numpy, else a braking plan along the reference path.
Both are plain numpy and always finite.
"""
from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from planners.lower.model import NX, rk4_step, yaw_rate
from planners.lower.problem import reference_point
from planners.lower.solvers import BufferedFunction
from planners.lower.terms import boundary_terms, circle_layout, collision_terms, contouring, corner_terms, path_rows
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
    offsets, r = circle_layout(vehicle, n_circles)
    out = np.full(len(z) - 1, np.inf)
    for i in np.flatnonzero(active):
        out = np.minimum(out, np.min(collision_terms(z[1:], obstacle_data[i].T, offsets, r), axis=0))
    return out


def plan_is_safe(
    z: np.ndarray, path: ReferencePath, obstacle_data: np.ndarray, active: np.ndarray, vehicle: VehicleParams, tol: float,
    corners: bool = True, n_circles: int = 4,
) -> bool:
    """Boundaries (14) (with the body corners unless ``corners`` is False), rollover (17e) and
    ellipses (16) hold within tol on nodes 1..m."""
    if not np.all(np.isfinite(z)):
        return False
    lat = np.abs(z[1:, 2] * yaw_rate(z[1:, 2], z[1:, 4], vehicle))
    return bool(
        np.min(boundary_margin(z[1:], path, vehicle, corners)) >= -tol
        and np.min(collision_margin(z, obstacle_data, active, vehicle, n_circles), initial=np.inf) >= -tol
        and np.max(lat) <= vehicle.lat_max + tol
    )


def _brake_rollouts(z0: np.ndarray, path: ReferencePath, dts: np.ndarray, vehicle: VehicleParams,
                    decel: np.ndarray, lookahead: float, lat_limit: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """B braking rollouts at once, one per (decel, lat_limit) pair (lat_limit inf: no curvature
    limit): states (B, m + 1, 6), inputs (B, m, 2)."""
    m, nb = len(dts), len(decel)
    z = np.empty((nb, m + 1, 6))
    u = np.zeros((nb, m, 2))
    z[:, 0] = z0
    for k, dt in enumerate(dts):
        zk = z[:, k]
        try:
            s_c = reference_point(path, zk)["s_c"]
            ld = np.maximum(3.0, lookahead * zk[:, 2])
            tx, ty = path.evaluate(s_c + ld)[:2]
            alpha = np.arctan2(ty - zk[:, 1], tx - zk[:, 0]) - zk[:, 3]
            target = np.arctan2(2 * vehicle.wheelbase * np.sin(alpha), ld)
            v2 = np.maximum(zk[:, 2] ** 2, 1e-2)  # (17e): v^2 tan(delta) / L <= lat_max, below 0.1 m/s no limit
            limit = np.minimum(vehicle.steer_max, np.arctan(lat_limit * vehicle.wheelbase / v2))
            target = np.clip(target, -limit, limit)
            ddelta = np.clip((target - zk[:, 4]) / dt, -vehicle.steer_rate_max, vehicle.steer_rate_max)
            ddelta = np.where(np.isfinite(ddelta), ddelta, 0.0)
        except Exception:  # noqa: BLE001 - a broken path must not stop the brake
            ddelta = np.zeros(nb)
        u[:, k, 0] = ddelta
        u[:, k, 1] = -np.minimum(decel, zk[:, 2] / dt)  # reach v = 0 exactly, never reverse
        z[:, k + 1] = rk4_step(zk, u[:, k], dt, vehicle)
        z[:, k + 1, 2] = np.maximum(z[:, k + 1, 2], 0.0)
    return z, u


def braking_plan(
    z0: np.ndarray, path: ReferencePath, dts: np.ndarray, vehicle: VehicleParams, decel: float, lookahead: float = 1.0,
    obstacle_data: np.ndarray | None = None, active: np.ndarray | None = None, n_circles: int = 4,
) -> tuple[np.ndarray, np.ndarray]:
    """Brake at ``decel`` to standstill while steering along the reference path (pure pursuit
    with look-ahead max(3 m, lookahead * v)), steering rate within its bound, and the curvature
    limited to lat_max / v^2 of (17e); the limit is dropped, and then the deceleration raised to
    the ego's full braking, only while the plan would collide or leave the road; the least bad
    plan of the four (rolled out together) is returned.  Never raises."""
    z0 = np.nan_to_num(np.asarray(z0, dtype=float))
    z0[2] = max(z0[2], 0.0)
    full = max(-vehicle.accel_min, decel)
    # in this order: at decel within (17e), without the curvature limit, then both at full braking
    decels = np.array([decel, decel, full, full])
    lats = np.array([vehicle.lat_max, np.inf, vehicle.lat_max, np.inf])
    z, u = _brake_rollouts(z0, path, np.asarray(dts, dtype=float), vehicle, decels, lookahead, lats)
    nb, n = z.shape[0], z.shape[1]
    try:
        flat = z.reshape(nb * n, 6)
        bad = np.maximum(0.0, -boundary_margin(flat, path, vehicle, True).reshape(nb, n)[:, 1:].min(axis=1))
        if obstacle_data is not None and active is not None and np.any(active):
            coll = np.array([np.min(collision_margin(z[b], obstacle_data, active, vehicle, n_circles)) for b in range(nb)])
            bad = bad + 10.0 * np.maximum(0.0, -coll)
        bad = np.where(np.isfinite(bad), bad, np.inf)
    except Exception:  # noqa: BLE001 - the checks must not stop the brake
        bad = np.full(nb, np.inf)
    ok = np.flatnonzero(bad <= 0.0)
    best = int(ok[0]) if ok.size else int(np.argmin(bad))  # argmin of all-inf is the first plan
    return z[best], u[best]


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
