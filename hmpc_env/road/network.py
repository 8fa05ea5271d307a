"""highway-env's RoadNetwork with lane-level links, a spatial index and driving-area queries.

Lane indices are highway-env's ``(from_node, to_node, i)``; the lanes of one edge are ordered
left to right in their driving direction (index 0 leftmost), so the left neighbour of lane i
is lane i - 1 of the same edge. All positions passed to these queries are in highway-env's
(sim) frame, as its vehicles' positions are.
"""
from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from math import floor

import numpy as np
from highway_env.road.road import LaneIndex, RoadNetwork

from hmpc_env.road.lanes import SampledLane
from planners.geometry import body_corners

CELL = 5.0  # spatial-index cell size [m]
LINK_TOL = 0.5  # end-to-start distance under which consecutive lanes are linked [m]


@dataclass(frozen=True)
class LaneSpan:
    """A stretch [s_from, s_to] of one lane, a link in a chain of lanes ahead."""

    index: LaneIndex
    s_from: float
    s_to: float


class LaneNetwork(RoadNetwork):
    """RoadNetwork plus lane metadata queries (paper Sec. 2.1.4)."""

    def __init__(self):
        super().__init__()
        self._succ: dict[LaneIndex, list[LaneIndex]] = defaultdict(list)
        self._pred: dict[LaneIndex, list[LaneIndex]] = defaultdict(list)
        self._grid: dict[tuple[int, int], list[LaneIndex]] = {}
        self._all: list[LaneIndex] = []

    # ---- building ----------------------------------------------------------------------
    def connect(self, a: LaneIndex, b: LaneIndex) -> None:
        """Lane-level link: lane b succeeds lane a."""
        if b not in self._succ[a]:
            self._succ[a].append(b)
            self._pred[b].append(a)

    def finalize(self, infer_links: bool = True) -> LaneNetwork:
        """Index every lane and, unless links were given, link lanes whose ends meet. Call once."""
        self._all = [(f, t, i) for f, tos in self.graph.items() for t, lanes in tos.items() for i in range(len(lanes))]
        for idx in self._all:
            self.get_lane(idx).index = idx
        if infer_links:
            self._infer_links()
        grid: dict[tuple[int, int], set] = defaultdict(set)
        for idx in self._all:
            lane = self.get_lane(idx)
            reach = 0.5 * lane.width + 2.0
            s = np.arange(0.0, lane.length + 1.0, 1.0)
            pts = np.array([lane.position(min(v, lane.length), 0.0) for v in s])
            lo = np.floor((pts - reach) / CELL).astype(int)
            hi = np.floor((pts + reach) / CELL).astype(int)
            for (x0, y0), (x1, y1) in zip(lo, hi):
                for cx in range(x0, x1 + 1):
                    for cy in range(y0, y1 + 1):
                        grid[(cx, cy)].add(idx)
        self._grid = {k: sorted(v) for k, v in grid.items()}
        return self

    def _infer_links(self) -> None:
        for a in self._all:
            if self._succ.get(a):
                continue
            end = self.get_lane(a).position(self.get_lane(a).length, 0.0)
            for nxt, lanes in self.graph.get(a[1], {}).items():
                for i, lane in enumerate(lanes):
                    if np.hypot(*(lane.position(0.0, 0.0) - end)) < LINK_TOL:
                        self.connect(a, (a[1], nxt, i))

    # ---- lookup ------------------------------------------------------------------------
    @property
    def lane_indices(self) -> list[LaneIndex]:
        return self._all

    def lane(self, index: LaneIndex) -> SampledLane:
        return self.get_lane(index)

    def candidates(self, position) -> list[LaneIndex]:
        """Lanes whose area may contain the position, from the spatial index (no full scan)."""
        return self._grid.get((floor(position[0] / CELL), floor(position[1] / CELL)), ())

    def get_closest_lane_index(self, position: np.ndarray, heading: float | None = None) -> LaneIndex:
        cands = self.candidates(position) or self._all
        best, best_d = None, np.inf
        for idx in cands:
            d = self.get_lane(idx).distance_with_heading(position, heading)
            if d < best_d:
                best, best_d = idx, d
        return best

    def successors(self, index: LaneIndex) -> list[LaneIndex]:
        return list(self._succ.get(index, ()))

    def predecessors(self, index: LaneIndex) -> list[LaneIndex]:
        return list(self._pred.get(index, ()))

    def neighbour(self, index: LaneIndex, side: str) -> LaneIndex | None:
        """The lane beside ``index`` on ``side`` ("left"/"right") in the same direction, if any."""
        f, t, i = index
        j = i - 1 if side == "left" else i + 1
        lanes = self.graph[f][t]
        if 0 <= j < len(lanes) and lanes[j].meta.drivable:
            return (f, t, j)
        return None

    def may_change(self, index: LaneIndex, side: str, s: float) -> bool:
        """Whether the marks allow a change from ``index`` to its ``side`` neighbour at s."""
        if self.neighbour(index, side) is None:
            return False
        meta = self.get_lane(index).meta
        return bool((meta.change_left if side == "left" else meta.change_right)(s))

    def changeable_neighbours(self, index: LaneIndex, s: float) -> dict[str, LaneIndex]:
        """The neighbours one may change into at s (paper Sec. 2.1.4)."""
        return {side: self.neighbour(index, side) for side in ("left", "right") if self.may_change(index, side, s)}

    # ---- routes ------------------------------------------------------------------------
    def next_on_route(self, index: LaneIndex, route: list | None) -> LaneIndex | None:
        """The successor of ``index`` that the route takes (the first one when no route decides)."""
        succ = self.successors(index)
        if not succ:
            return None
        if route:
            edges = [tuple(r[:2]) for r in route]
            for nxt in succ:
                if nxt[:2] in edges:
                    return nxt
        straight = [n for n in succ if self.get_lane(n).meta.turn in (None, "straight")]
        return (straight or succ)[0]

    def chain_ahead(self, index: LaneIndex, s: float, distance: float, route: list | None = None,
                    behind: float = 0.0) -> list[LaneSpan]:
        """The lanes ahead of (index, s) along the route up to ``distance`` (and ``behind``)."""
        spans: list[LaneSpan] = []
        # behind: walk predecessors
        start, need = index, behind - s
        back: list[LaneSpan] = []
        while need > 0:
            preds = self.predecessors(start)
            if not preds:
                break
            start = preds[0]
            length = self.get_lane(start).length
            back.append(LaneSpan(start, max(length - need, 0.0), length))
            need -= length
        spans.extend(reversed(back))
        s_from = max(s - behind, 0.0)
        left = distance + s
        cur = index
        while cur is not None and left > 0:
            length = self.get_lane(cur).length
            spans.append(LaneSpan(cur, s_from, min(length, left)))
            left -= length
            s_from = 0.0
            cur = self.next_on_route(cur, route) if left > 0 else None
        return spans

    # ---- driving area ------------------------------------------------------------------
    def driving_area(self, route: list) -> DrivingArea:
        """Paper Sec. 2.1.4: the route's lanes and every lane reachable by permitted changes."""
        lanes: set[LaneIndex] = set()
        for f, t, i in route:
            edge = self.graph[f][t]
            starts = range(len(edge)) if i is None else [i]
            for j in starts:
                if not edge[j].meta.drivable:
                    continue
                stack = [(f, t, j)]
                while stack:
                    idx = stack.pop()
                    if idx in lanes:
                        continue
                    lanes.add(idx)
                    meta = self.get_lane(idx).meta
                    for side, perm in (("left", meta.change_left), ("right", meta.change_right)):
                        nb = self.neighbour(idx, side)
                        if nb is not None and any(perm.values):
                            stack.append(nb)
        return DrivingArea(self, frozenset(lanes))


class DrivingArea:
    """The set of lanes the ego may drive in; boundaries are marks that forbid a change."""

    def __init__(self, network: LaneNetwork, lanes: frozenset):
        self.network = network
        self.lanes = lanes

    def boundary_distances(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed lateral distances of sim-frame points to the left and right boundaries of the
        area (> 0 inside), measured in the lane holding each point; -inf where no area lane is
        near. Along a path this gives the B_l / B_r of Sec. 3.1.3 as the road sees them."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        left_d, right_d = np.full(len(pts), -np.inf), np.full(len(pts), -np.inf)
        for k, p in enumerate(pts):
            best = -np.inf
            for idx in self.network.candidates(p):
                if idx not in self.lanes:
                    continue
                lane = self.network.get_lane(idx)
                lon, lat = lane.local_coordinates(p)
                if lon < -0.5 or lon > lane.length + 0.5:
                    continue
                half = 0.5 * lane.width_at(lon)
                # lat > 0 is to the driver's right; extend across permitted neighbours
                left = half + self._extent(idx, "left", lon) + lat
                right = half + self._extent(idx, "right", lon) - lat
                if min(left, right) > best:
                    best, left_d[k], right_d[k] = min(left, right), left, right
        return left_d, right_d

    def margins(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of each sim-frame point to the nearest boundary (> 0 inside)."""
        return np.minimum(*self.boundary_distances(points))

    def _extent(self, index: LaneIndex, side: str, s: float) -> float:
        width, cur = 0.0, index
        while True:
            nb = self.network.neighbour(cur, side)
            if nb is None or nb not in self.lanes or not self.network.may_change(cur, side, s):
                return width
            width += self.network.get_lane(nb).width_at(s)
            cur = nb

    def contains(self, points: np.ndarray) -> np.ndarray:
        return self.margins(points) >= 0.0

    def body_margin(self, position, heading: float, length: float, width: float) -> float:
        """Smallest margin of the four body corners (sim frame pose): < 0 means off the area."""
        return float(np.min(self.margins(body_corners(position, heading, length, width))))


def lane_polygons(net: LaneNetwork, lanes) -> list[np.ndarray]:
    """Each lane's outline in the map frame (centre line +/- half its width, every metre)."""
    polys = []
    for idx in lanes:
        lane = net.lane(idx)
        s = np.linspace(0.0, lane.length, max(int(lane.length / 1.0), 2))
        w = 0.5 * lane.widths(s)
        polys.append(np.vstack([lane.map_points(s, w), lane.map_points(s[::-1], -w[::-1])]))
    return polys
