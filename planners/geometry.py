"""Lane geometry in numpy: poses along a lane, projection of points, driving-area edges.

The planner's lanes come as :class:`planners.types.LaneView` samples. :func:`lane_geometries`
turns a :class:`RoadView` into :class:`LaneGeometry` records once per planning cycle: the lane's
own arc length, and per sample the lateral offsets of the driving area's left and right edges
from the lane centre (Sec. 2.1.4: marks that forbid a lane change bound the driving area, so
the edges run along the outermost lanes reachable through permitted changes).
All queries are vectorised over points; none loops over samples in Python.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners.types import LaneView, RoadView


@dataclass(frozen=True)
class LaneGeometry:
    """One lane view with its arc length and driving-area edge offsets (all (n,) arrays)."""

    view: LaneView
    arc: np.ndarray  # arc length along this lane's centre line [m]
    left_edge: np.ndarray  # > 0: centre -> left edge of the driving area [m]
    right_edge: np.ndarray  # < 0: centre -> right edge of the driving area [m]

    def arc_at_station(self, station: np.ndarray | float) -> np.ndarray:
        return np.interp(station, self.view.station, self.arc)

    def station_at_arc(self, arc: np.ndarray | float) -> np.ndarray:
        return np.interp(arc, self.arc, self.view.station)

    def pose(self, arc: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, heading) of the centre line at arc length ``arc`` (clamped to the lane)."""
        v = self.view
        return np.interp(arc, self.arc, v.x), np.interp(arc, self.arc, v.y), np.interp(arc, self.arc, v.heading)

    def project(self, px: np.ndarray, py: np.ndarray, arc_guess: np.ndarray, iters: int = 3
                ) -> tuple[np.ndarray, np.ndarray]:
        """Foot points of (px, py) on the centre line: (arc, signed lateral offset, left > 0).

        Newton-like updates from ``arc_guess`` (a few metres off is fine). The arc is not
        clamped, so points beyond the lane's ends get an arc outside [0, arc[-1]].
        """
        a = np.asarray(arc_guess, dtype=float)
        a0, a1 = self.arc[0], self.arc[-1]
        for _ in range(iters):
            x, y, h = self.pose(a)
            ac = np.clip(a, a0, a1)
            a = ac + (px - x) * np.cos(h) + (py - y) * np.sin(h)
        x, y, h = self.pose(a)
        ac = np.clip(a, a0, a1)
        along = (px - x) * np.cos(h) + (py - y) * np.sin(h)
        lat = -(px - x) * np.sin(h) + (py - y) * np.cos(h)
        return ac + along, lat

    def edges_at(self, arc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Driving-area edge offsets (left > 0, right < 0) at arc lengths of this lane."""
        return np.interp(arc, self.arc, self.left_edge), np.interp(arc, self.arc, self.right_edge)

    def inside(self, arc: np.ndarray, lat: np.ndarray) -> np.ndarray:
        """Whether projected points lie in the driving area as seen from this lane."""
        left, right = self.edges_at(arc)
        return (arc >= self.arc[0]) & (arc <= self.arc[-1]) & (lat <= left) & (lat >= right)


def lane_geometries(road: RoadView) -> tuple[LaneGeometry, ...]:
    """Arc lengths and driving-area edges of every lane of ``road``.

    The left edge of lane i at a sample is w_i / 2, plus (where ``change_left`` permits and a
    left neighbour j exists) w_j / 2 + lane j's own left edge at that station, recursively; the
    right edge likewise. Neighbour values are interpolated at the same station.
    """
    lanes = road.lanes
    n = len(lanes)
    for i, ln in enumerate(lanes):
        m = len(ln.station)
        for name in ("x", "y", "heading", "kappa", "width", "speed_limit", "change_left",
                     "change_right", "left", "right"):
            if len(getattr(ln, name)) != m:
                raise ValueError(f"LaneView {ln.key!r}: field {name} has length "
                                 f"{len(getattr(ln, name))}, station has {m}")
        if m < 2 or np.any(np.diff(ln.station) <= 0):
            raise ValueError(f"LaneView {ln.key!r}: station must be increasing with >= 2 samples")
    memo: dict[tuple[int, str], np.ndarray] = {}

    def edge(i: int, side: str, depth: int = 0) -> np.ndarray:
        key = (i, side)
        if key in memo:
            return memo[key]
        if depth > n:
            raise ValueError("RoadView: lane neighbours form a cycle")
        ln = lanes[i]
        half = ln.width / 2.0
        nb = ln.left if side == "left" else ln.right
        allowed = (ln.change_left if side == "left" else ln.change_right).astype(bool) & (nb >= 0)
        out = half.astype(float).copy()
        for j in np.unique(nb[allowed]):
            sel = allowed & (nb == j)
            other = lanes[int(j)]
            wj = np.interp(ln.station[sel], other.station, other.width)
            ej = np.interp(ln.station[sel], other.station, edge(int(j), side, depth + 1))
            out[sel] = half[sel] + wj / 2.0 + ej
        memo[key] = out
        return out

    arcs = [ln.arc_length for ln in lanes]
    return tuple(LaneGeometry(ln, arcs[i], edge(i, "left"), -edge(i, "right"))
                 for i, ln in enumerate(lanes))
