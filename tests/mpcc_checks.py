"""Independent numpy checks of a lower-level plan against eqs. (1)-(3), (13)-(17).

Written from the paper, not from planners.lower.problem, so that a mistake in the OCP cannot
hide in both: only the model's RK4 (the contract the env also uses) and
ReferencePath.evaluate (the contract's numpy evaluation of the path) are shared.
"""
from __future__ import annotations

import numpy as np

from planners.lower.model import rk4_step


def _corner_margins(path: ReferencePath, z: np.ndarray, veh: VehicleParams) -> np.ndarray:
    """Each body corner's lateral distance inside B_l (left corners) or B_r (right corners),
    measured at the nearest point of a dense sampling of the path (independent of the OCP's
    corrected-reference-point formula)."""
    s = np.linspace(path.breaks[0], path.breaks[-1], 4000)
    X, Y, Phi, Bl, Br = path.evaluate(s)
    out = []
    for fwd, left in ((1, 1), (-1, 1), (1, -1), (-1, -1)):
        lon, lat = fwd * veh.length / 2, left * veh.width / 2
        px = z[:, 0] + lon * np.cos(z[:, 3]) - lat * np.sin(z[:, 3])
        py = z[:, 1] + lon * np.sin(z[:, 3]) + lat * np.cos(z[:, 3])
        k = np.argmin((px[:, None] - X) ** 2 + (py[:, None] - Y) ** 2, axis=1)
        e = -(px - X[k]) * np.sin(Phi[k]) + (py - Y[k]) * np.cos(Phi[k])
        out.append(Bl[k] - e if left > 0 else e - Br[k])
    return np.stack(out, axis=1)
from planners.types import ObstacleTrack, Plan, ReferencePath, VehicleParams


def _ego_circles(z: np.ndarray, veh: VehicleParams) -> tuple[np.ndarray, float]:
    """Centres (n, 4, 2) and radius of four equal circles covering the body (Fig. 7)."""
    seg = veh.length / 4
    offs = -veh.length / 2 + seg * (np.arange(4) + 0.5)
    cx = z[:, 0:1] + offs[None, :] * np.cos(z[:, 3:4])
    cy = z[:, 1:2] + offs[None, :] * np.sin(z[:, 3:4])
    return np.stack([cx, cy], axis=-1), float(np.sqrt((seg / 2) ** 2 + (veh.width / 2) ** 2))


def corrected_reference(path: ReferencePath, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """e'_c, Phi, B_l, B_r at s_k - e_l(s_k), eqs. (7)-(8)."""
    X, Y, Phi, _, _ = path.evaluate(z[:, 5])
    e_l = -(z[:, 0] - X) * np.cos(Phi) - (z[:, 1] - Y) * np.sin(Phi)
    Xc, Yc, Phic, Bl, Br = path.evaluate(z[:, 5] - e_l)
    e_c = -(z[:, 0] - Xc) * np.sin(Phic) + (z[:, 1] - Yc) * np.cos(Phic)
    return e_c, Phic, Bl, Br


def violations(
    plan: Plan,
    path: ReferencePath,
    obstacles: tuple[ObstacleTrack, ...] | list,
    veh: VehicleParams,
    dts: tuple[float, ...],
) -> dict[str, float]:
    """Largest violation of each constraint family (<= 0 means satisfied)."""
    z, u = plan.z, plan.u
    out: dict[str, float] = {}
    pred = np.array([rk4_step(z[k], u[k], dts[k], veh) for k in range(len(dts))])
    out["dynamics (17d)"] = float(np.max(np.abs(pred - z[1:])))
    out["steer rate (17b)"] = float(np.max(np.abs(u[:, 0])) - veh.steer_rate_max)
    out["accel (17b)"] = float(max(np.max(u[:, 1]) - veh.accel_max, veh.accel_min - np.min(u[:, 1])))
    out["speed (17c)"] = float(max(np.max(z[:, 2]) - veh.speed_max, -np.min(z[:, 2])))
    out["steer (17c)"] = float(np.max(np.abs(z[:, 4])) - veh.steer_max)
    out["workspace (17c)"] = float(np.max(np.abs(z[:, :2])) - veh.xy_max)
    yaw = z[:, 2] * np.tan(z[:, 4]) / (veh.l_f + veh.l_r)
    out["rollover (17e)"] = float(np.max(np.abs(z[:, 2] * yaw)) - veh.lat_max)
    e_c, phi_c, bl, br = corrected_reference(path, z[1:])
    dphi = z[1:, 3] - phi_c
    w = veh.width / 2 * np.cos(dphi) + veh.length / 2 * np.sin(np.abs(dphi))  # eq. (13)
    out["right boundary (14a)"] = float(np.max(-(e_c - br - w)))
    out["left boundary (14b)"] = float(np.max(-(bl - w - e_c)))
    out["body corners (beyond 14)"] = float(np.max(-_corner_margins(path, z[1:], veh)))
    centres, r = _ego_circles(z[1:], veh)
    worst = -np.inf
    for ob in obstacles:
        st = ob.states[1:]
        v = np.abs(st[:, 3])
        a = ob.length / np.sqrt(2) + 3.0 * (1 - np.exp(-0.05 * v)) * v  # eq. (15)
        b = np.full_like(a, ob.width / np.sqrt(2))
        d = centres - st[:, None, :2]
        c, s = np.cos(st[:, 2])[:, None], np.sin(st[:, 2])[:, None]
        lon, lat = c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]
        inside = 1.0 - np.sqrt((lon / (a[:, None] + r)) ** 2 + (lat / (b[:, None] + r)) ** 2)  # eq. (16)
        worst = max(worst, float(np.max(inside)))
    out["ellipses (16)"] = worst
    return out


def assert_plan_feasible(plan, path, obstacles, veh, dts, tol: float = 1e-3, dyn_tol: float = 1e-5) -> None:
    v = violations(plan, path, obstacles, veh, dts)
    bad = {k: x for k, x in v.items() if x > (dyn_tol if k.startswith("dynamics") else tol)}
    assert not bad, f"constraints violated: {bad}"


def body_corners(z: np.ndarray, veh: VehicleParams) -> np.ndarray:
    """(n, 4, 2) corners of the ego's rectangle."""
    c, s = np.cos(z[:, 3]), np.sin(z[:, 3])
    pts = []
    for dx, dy in ((1, 1), (1, -1), (-1, -1), (-1, 1)):
        lx, ly = dx * veh.length / 2, dy * veh.width / 2
        pts.append(np.stack([z[:, 0] + c * lx - s * ly, z[:, 1] + s * lx + c * ly], axis=-1))
    return np.stack(pts, axis=1)
