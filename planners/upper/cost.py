"""Spiral costs of eq. (6), Sec. 3.1.2, for a whole lattice at once.

Each spiral is evaluated at w evenly spaced points p_1..p_w with curvatures kappa_1..kappa_w:

    J_dcurv   = sum_{k=2..w} |kappa_k - kappa_{k-1}| / l_len
    J_curv    = sum_{k=1..w} |kappa_k| / l_len
    J_lane    = |I_1 - I_2|                       (lane ids of the two endpoints)
    J_dynamic = sum_i sum_k [ ||p_k - z^i_pos|| < r_dyn ]   (r_dyn = sqrt(6) m)
    J_bound   = card(p_{1:w} in O)                (points outside the driving area)
    J_spiral  = a1 J_dcurv + a2 J_curv + a3 J_lane + a4 J_dynamic + a5 J_bound      (6)

A point is inside the driving area when it lies, seen from the lane of either endpoint,
between that lane's driving-area edges (:func:`planners.geometry.lane_geometries`).
Failed spirals cost +inf.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners.geometry import LaneGeometry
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
                 lane_id_b: np.ndarray, geoms: tuple[LaneGeometry, ...],
                 obstacles_xy: np.ndarray, w: int, alpha: tuple[float, ...],
                 r_dynamic: float) -> SpiralCosts:
    """Eq. (6) for every spiral of ``batch``; lane_* / station_* / lane_id_* per endpoint."""
    if w < 2:
        raise ValueError(f"spiral_costs: w must be >= 2, got {w}")
    e = len(batch.sf)
    _, px, py, _, kappa = sample_spirals(batch, w)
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
    # Station guess of each point: linear between the endpoint stations.
    t = np.linspace(0.0, 1.0, w)
    st_guess = station_a[:, None] + (station_b - station_a)[:, None] * t
    inside = np.zeros((e, w), dtype=bool)
    for li in np.unique(np.concatenate([lane_a, lane_b])):
        sel = (lane_a == li) | (lane_b == li)
        g = geoms[int(li)]
        arc, lat = g.project(px[sel], py[sel], g.arc_at_station(st_guess[sel]))
        inside[sel] |= g.inside(arc, lat)
    bound = (~inside).sum(axis=1).astype(float)
    a1, a2, a3, a4, a5 = alpha
    total = a1 * dcurv + a2 * curv + a3 * lane + a4 * dynamic + a5 * bound
    total = np.where(batch.ok, total, np.inf)
    return SpiralCosts(dcurv, curv, lane, dynamic, bound, total)
