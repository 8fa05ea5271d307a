"""The metrics of docs/design.md ("Metrics: one definition everywhere"): per step and per episode."""
from __future__ import annotations

from collections import Counter

import numpy as np

from planners.geometry import body_corners
from planners.types import PlanLevel

STEER_INTERVENTION_DEG = 1.0  # a step counts as an intervention above this |d delta|


def _segment_point_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Distance of points p (..., 2) to segments a-b (..., 2), broadcasting."""
    ab = b - a
    t = np.clip(((p - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(a + t[..., None] * ab - p, axis=-1)


def _overlap(ca: np.ndarray, cb: np.ndarray) -> bool:
    """Separating-axis test of two convex quadrilaterals."""
    for poly in (ca, cb):
        edges = np.roll(poly, -1, axis=0) - poly
        for n in np.column_stack([-edges[:, 1], edges[:, 0]]):
            pa, pb = ca @ n, cb @ n
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def body_distance(ca: np.ndarray, cb: np.ndarray) -> float:
    """Distance between two rectangles given by their corners (4, 2); 0 when they touch."""
    if _overlap(ca, cb):
        return 0.0
    ea, eb = np.roll(ca, -1, axis=0), np.roll(cb, -1, axis=0)
    d1 = _segment_point_distance(ca[:, None, :], ea[:, None, :], cb[None, :, :])
    d2 = _segment_point_distance(cb[:, None, :], eb[:, None, :], ca[None, :, :])
    return float(min(d1.min(), d2.min()))


def clearance(ego, others, radius: float = 40.0) -> float:
    """Smallest distance from the ego's body to any other body within ``radius`` (inf if none)."""
    ce = body_corners(ego.position, ego.heading, ego.LENGTH, ego.WIDTH)
    near = sorted((float(np.hypot(*(v.position - ego.position))), k) for k, v in enumerate(others) if v is not ego)
    best = np.inf
    for d, k in near:
        v = others[k]
        # centre distance minus both half-diagonals bounds the body distance from below
        if d > radius or d - 0.5 * (np.hypot(ego.LENGTH, ego.WIDTH) + np.hypot(v.LENGTH, v.WIDTH)) >= best:
            break
        best = min(best, body_distance(ce, body_corners(v.position, v.heading, v.LENGTH, v.WIDTH)))
    return best


TTC_RADIUS = 40.0  # [m] time_to_collision looks at the vehicles this close to the ego


def time_to_collision(ego, near) -> float:
    """Time until the ego and one of the vehicles ``near`` it first touch if both keep their
    velocities [s]: each body as a disc of the area-equivalent radius sqrt(L W) / 2 (a 4.7 x 1.8 m
    car: 1.45 m, so cars in adjacent lanes are not on a collision course); 0 when the discs
    already overlap, inf when no disc is on a collision course. The surrogate safety measure of
    the reward's ``ttc`` term. ``near``: the other vehicles to check, not the ego (the env passes
    its ``nearby_vehicles(TTC_RADIUS)``, the one filter of the vehicles around the ego)."""
    if not near:
        return float("inf")
    p = np.array([v.position for v in near], dtype=float) - ego.position
    w = np.array([getattr(v, "velocity", np.zeros(2)) for v in near], dtype=float) - ego.velocity
    r = 0.5 * (np.sqrt(ego.LENGTH * ego.WIDTH) + np.sqrt([v.LENGTH * v.WIDTH for v in near]))
    # first root of |p + w t| = r: |w|^2 t^2 + 2 (p.w) t + |p|^2 - r^2 = 0
    a, b, c = (w * w).sum(1), (p * w).sum(1), (p * p).sum(1) - r * r
    if np.any(c <= 0.0):
        return 0.0
    disc = b * b - a * c
    hit = (disc >= 0.0) & (b < 0.0) & (a > 1e-12)
    if not np.any(hit):
        return float("inf")
    return float(np.min((-b[hit] - np.sqrt(disc[hit])) / a[hit]))


def summarize(steps: list[dict], dt: float) -> dict:
    """Episode metrics from the per-step ``info`` dicts of an env (and a policy's, when merged)."""
    if not steps:
        return {}

    def col(key, default=np.nan):
        return np.array([s.get(key, default) for s in steps], dtype=float)

    speed = col("speed_mps")
    accel = col("applied_accel")
    jerk = np.diff(accel) / dt if len(accel) > 1 else np.zeros(1)
    # applied command minus the human's, clipped to the actuator bounds (hmpc_env.envs.base)
    d_steer = np.degrees(col("intervention_steer"))
    d_accel = col("intervention_accel")
    arrived = bool(steps[-1].get("arrived", False))
    out = {
        "steps": len(steps),
        "collided": bool(any(s.get("collided", False) for s in steps)),
        "offroad": bool(any(s.get("offroad", False) for s in steps)),
        "arrived": arrived,
        "min_boundary_margin_m": float(np.nanmin(col("boundary_margin_m"))),
        "min_clearance_m": float(np.nanmin(col("clearance_m", np.inf))),
        "mean_speed_mps": float(np.nanmean(speed)),
        "time_to_goal_s": float(len(steps) * dt) if arrived else float("nan"),
        "max_lat_acc_mps2": float(np.nanmax(np.abs(col("lat_acc_mps2")))),
        "jerk_rms": float(np.sqrt(np.nanmean(jerk ** 2))),
        "intervention_steer_mean_deg": float(np.nanmean(np.abs(d_steer))),
        "intervention_steer_max_deg": float(np.nanmax(np.abs(d_steer))),
        "intervention_accel_mean": float(np.nanmean(np.abs(d_accel))),
        "intervention_accel_max": float(np.nanmax(np.abs(d_accel))),
        "intervention_share": float(np.nanmean(np.abs(d_steer) > STEER_INTERVENTION_DEG)),
    }
    cycle = col("cycle_ms")
    if np.isfinite(cycle).any():
        for stage in ("upper", "lower", "cpu", ""):
            values = col(f"cycle_{stage}_ms" if stage else "cycle_ms")
            values = values[np.isfinite(values)]
            key = f"cycle_{stage}_ms" if stage else "cycle_ms"
            if values.size:
                out[f"{key}_p50"] = float(np.percentile(values, 50))
                out[f"{key}_p99"] = float(np.percentile(values, 99))
                out[f"{key}_max"] = float(values.max())
    # the fallback chain (planners.types.PlanLevel): which level served each planner cycle
    # (a cycle not served by the mode's first level is a fallback), and the lateral acceleration
    # the ego reached under solved plans, which keep (17e), beside the one under fallbacks that
    # keep it too and the one under braking plans that left it to miss an obstacle or the edge
    level = [None if s.get("plan_level") is None else PlanLevel(s["plan_level"]) for s in steps]
    fallback = np.array([bool(s.get("plan_fallback", False)) for s in steps])
    counts = Counter(lv for lv in level if lv is not None)
    out["levels"] = {str(lv): counts[lv] for lv in PlanLevel if counts[lv]}
    out["fallbacks"] = int(fallback.sum())
    out["fallback_share"] = out["fallbacks"] / sum(counts.values()) if counts else float("nan")
    lat = np.abs(col("lat_acc_mps2"))
    solved = np.array([lv is not None and lv.solved for lv in level])
    hard = np.array([bool(s.get("plan_obstacle_brake", False)) for s in steps])
    out["obstacle_brakes"] = int(hard.sum())
    # a fallback right after an obstacle brake starts from that brake's steering, which (4b)'s rate
    # bound unwinds only so fast: while its lateral acceleration falls it is the brake's, not its own
    # (map-e6mini at 16 m/s: 3.1 m/s^2 braking for a car, then 1.7 in the next cycle's plain brake)
    after = hard.copy()
    for k in range(1, len(steps)):
        after[k] = after[k] or (after[k - 1] and fallback[k] and not solved[k] and lat[k] <= lat[k - 1])
    for name, mask in (("solved", solved), ("fallback", fallback & ~after), ("obstacle_brake", after)):
        vals = lat[mask & np.isfinite(lat)]
        out[f"max_lat_acc_{name}_mps2"] = float(vals.max()) if vals.size else float("nan")
    return out
