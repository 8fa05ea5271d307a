"""Spiral costs of eq. (6), Sec. 3.1.2, for a whole lattice at once.

Each spiral is evaluated at w evenly spaced points p_1..p_w with curvatures kappa_1..kappa_w:

    J_dcurv   = sum_{k=2..w} |kappa_k - kappa_{k-1}| / l_len
    J_curv    = sum_{k=1..w} |kappa_k| / l_len
    J_lane    = |I_1 - I_2|                       (lane ids of the two endpoints)
    J_dynamic = sum_i sum_k [ ||p_k - z^i_pos|| < r_dyn ]   (r_dyn = sqrt(6) m)
    J_bound   = card(p_{1:w} in O)                (points outside the driving area)
    J_spiral  = a1 J_dcurv + a2 J_curv + a3 J_lane + a4 J_dynamic + a5 J_bound      (6)

A point is inside the driving area when it lies between the driving-area edges of the lane of
the nearer endpoint (the first half of the points: the start's lane, the rest: the end's), see
:class:`planners.geometry.RoadGeometry`.
Failed spirals cost +inf.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planners.geometry import RoadGeometry
from planners.types import ObstacleTrack
from planners.upper.spiral import SpiralBatch, sample_spirals


@dataclass(frozen=True)
class SpiralCosts:
    """Per-spiral terms of eq. (6) (E,) and their weighted sum ``total`` (inf where failed)."""

    dcurv: np.ndarray
    curv: np.ndarray
    lane: np.ndarray
    dynamic: np.ndarray
    bound: np.ndarray
    total: np.ndarray


def spiral_costs(batch: SpiralBatch, lane_a: np.ndarray, lane_b: np.ndarray,
                 station_a: np.ndarray, station_b: np.ndarray, lane_id_a: np.ndarray,
                 lane_id_b: np.ndarray, geo: RoadGeometry, obstacles_xy: np.ndarray, w: int,
                 alpha: tuple[float, ...], r_dynamic: float,
                 samples: tuple[np.ndarray, ...] | None = None) -> SpiralCosts:
    """Eq. (6) for every spiral of ``batch``; lane_* / station_* / lane_id_* per endpoint.

    ``samples`` may pass in ``sample_spirals(batch, w)`` when the caller has it already.
    """
    if w < 2:
        raise ValueError(f"spiral_costs: w must be >= 2, got {w}")
    e = len(batch.sf)
    _, px, py, _, kappa = sample_spirals(batch, w) if samples is None else samples
    length = np.where(batch.sf > 0, batch.sf, np.inf)
    dcurv = np.abs(np.diff(kappa, axis=1)).sum(axis=1) / length
    curv = np.abs(kappa).sum(axis=1) / length
    lane = np.abs(lane_id_a - lane_id_b).astype(float)
    obs = np.asarray(obstacles_xy, dtype=float).reshape(-1, 2)
    if len(obs):
        d2 = (px[:, :, None] - obs[:, 0]) ** 2 + (py[:, :, None] - obs[:, 1]) ** 2
        dynamic = (d2 < r_dynamic**2).sum(axis=(1, 2)).astype(float)
    else:
        dynamic = np.zeros(e)
    # Each point is projected onto the lane of its nearer endpoint, starting from a station
    # guess linear between the endpoint stations.
    st_guess = point_stations(station_a, station_b, w)
    lanes = np.where(np.linspace(0.0, 1.0, w) < 0.5, lane_a[:, None], lane_b[:, None])
    arc, lat = geo.project(lanes, px, py, geo.arc_at_station(lanes, st_guess), iters=1)
    bound = (~geo.inside(lanes, arc, lat)).sum(axis=1).astype(float)
    a1, a2, a3, a4, a5 = alpha
    total = a1 * dcurv + a2 * curv + a3 * lane + a4 * dynamic + a5 * bound
    total = np.where(batch.ok, total, np.inf)
    return SpiralCosts(dcurv, curv, lane, dynamic, bound, total)


def point_stations(station_a: np.ndarray, station_b: np.ndarray, w: int) -> np.ndarray:
    """(E, w) stations of each spiral's w evaluation points, linear between its endpoints' stations."""
    out: np.ndarray = station_a[:, None] + (station_b - station_a)[:, None] * np.linspace(0.0, 1.0, w)
    return out


STANDING_SPEED = 0.1  # [m/s] a track no faster than this over its whole horizon stands still
STANDING_DRIFT = 0.5  # [m] nor farther than this from where it is now


def stands_still(o: ObstacleTrack) -> bool:
    """Whether the whole predicted track of ``o`` stands still (a parked car, a construction site,
    a stopped car); a follower never does: its distance is its own duty."""
    st = np.asarray(o.states, dtype=float)
    return bool(not o.follower and np.all(np.isfinite(st)) and np.max(np.abs(st[:, 3])) <= STANDING_SPEED
                and np.max(np.hypot(st[:, 0] - st[0, 0], st[:, 1] - st[0, 1])) <= STANDING_DRIFT)


def standing_boxes(obstacles: Sequence[ObstacleTrack], grow: float) -> np.ndarray:
    """(n, 5) x, y, heading, half length + grow, half width + grow of the obstacles whose whole
    predicted track stands still (a parked car, a construction site, a stopped car)."""
    rows = [[*o.states[0, :3], 0.5 * o.length + grow, 0.5 * o.width + grow] for o in obstacles if stands_still(o)]
    return np.array(rows, dtype=float).reshape(-1, 5)


def moving_boxes(obstacles: Sequence[ObstacleTrack], grow: float, closing_time: float, ego_length: float,
                 ego_speed: float) -> np.ndarray:
    """(n, 6) x, y, heading, half length, half width + grow, speed of the vehicles that move (not
    standing_boxes') and are no follower (whose distance is its own duty): the half length holds
    both half lengths (the ego's centre beside the box's end puts the two bodies end to end) and
    ``closing_time`` times the speed difference to the ego (what a gap closes by meanwhile)."""
    rows = []
    for o in obstacles:
        st = np.asarray(o.states, dtype=float)
        if o.follower or not np.all(np.isfinite(st[0])) or stands_still(o):
            continue
        v = float(st[0, 3])
        half = 0.5 * (o.length + ego_length) + closing_time * abs(v - ego_speed)
        rows.append([st[0, 0], st[0, 1], st[0, 2], half, 0.5 * o.width + grow, v])
    return np.array(rows, dtype=float).reshape(-1, 6)


def blocked_points(px: np.ndarray, py: np.ndarray, boxes: np.ndarray, times: np.ndarray | None = None) -> np.ndarray:
    """Per spiral (rows of px, py), how many of its points lie in any of ``boxes`` (standing_boxes;
    with ``times``, the ego's time at each point, moving_boxes moved on at their speed and heading
    to where they will be then)."""
    if not len(boxes) or not len(px):
        return np.zeros(len(px))
    c, s = np.cos(boxes[:, 2]), np.sin(boxes[:, 2])
    bx, by = boxes[:, 0], boxes[:, 1]
    if times is not None:
        bx, by = bx + boxes[:, 5] * c * times[:, :, None], by + boxes[:, 5] * s * times[:, :, None]
    dx, dy = px[:, :, None] - bx, py[:, :, None] - by
    inside = (np.abs(dx * c + dy * s) < boxes[:, 3]) & (np.abs(dy * c - dx * s) < boxes[:, 4])
    out: np.ndarray = inside.any(axis=2).sum(axis=1).astype(float)
    return out
