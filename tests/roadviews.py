"""Synthetic RoadViews with real geometry, until the road builders of the foundation issue land.

The reference line is integrated from a curvature profile kappa(s) (ego at the origin with
heading 0 at station 0); lanes are parallel offsets of it, lane index 0 the rightmost. Lane
ids follow OpenDRIVE right-hand traffic: the leftmost driving lane is -1, the next to its
right -2, and so on.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from planners.types import LaneView, ObstacleTrack, RoadView


def reference_line(kappa: Callable[[np.ndarray], np.ndarray], s0: float, s1: float, step: float = 0.05
                   ) -> tuple[np.ndarray, ...]:
    """(s, x, y, heading, kappa) of a curve with curvature kappa(s), pose (0, 0, 0) at s = 0."""
    s = np.arange(s0, s1 + step / 2, step)
    k = np.asarray(kappa(s), dtype=float) * np.ones_like(s)
    i0 = int(np.argmin(np.abs(s)))
    s = s - s[i0]
    h = np.concatenate(([0.0], np.cumsum((k[1:] + k[:-1]) / 2 * np.diff(s))))
    h -= h[i0]
    # midpoint-heading integration of positions (second order, step 5 cm)
    hm = (h[1:] + h[:-1]) / 2
    x = np.concatenate(([0.0], np.cumsum(np.cos(hm) * np.diff(s))))
    y = np.concatenate(([0.0], np.cumsum(np.sin(hm) * np.diff(s))))
    return s, x - x[i0], y - y[i0], h, k


def multilane_view(kappa: Callable[[np.ndarray], np.ndarray] = lambda s: 0.0 * s, *, n_lanes: int = 3,
                   ego_lane: int = 0, width: float = 3.75, length: float = 150.0, behind: float = 10.0,
                   speed_limit: float = 12.0, sample: float = 1.0,
                   forbid: Sequence[tuple[int, str, float, float]] = (),
                   stop_station: float | None = None) -> RoadView:
    """Parallel lanes along a reference line through the ego lane's centre.

    ``forbid`` holds (lane index, "left" | "right", from station, to station): stretches where
    that lane's mark forbids changing to that side (both lanes' flags are cleared).
    """
    s, x, y, h, k = reference_line(kappa, -behind, length)
    idx = np.round(np.arange(-behind, length + 1e-9, sample) / 0.05).astype(int) + int(round(behind / 0.05))
    idx = idx[idx < len(s)]
    st, x, y, h, k = s[idx], x[idx], y[idx], h[idx], k[idx]
    n = len(st)
    lanes = []
    for i in range(n_lanes):
        d = (i - ego_lane) * width  # left of the ego lane is positive
        change_left = np.full(n, i < n_lanes - 1)
        change_right = np.full(n, i > 0)
        for li, side, a, b in forbid:
            m = (st >= a - 1e-6) & (st <= b + 1e-6)
            if li == i:
                (change_left if side == "left" else change_right)[m] = False
            if (side == "left" and li + 1 == i) or (side == "right" and li - 1 == i):
                (change_right if side == "left" else change_left)[m] = False
        lanes.append(LaneView(
            key=f"road/0/{-(n_lanes - i)}", lane_id=-(n_lanes - i), station=st.copy(),
            x=x - d * np.sin(h), y=y + d * np.cos(h), heading=h.copy(), kappa=k / (1.0 - k * d),
            width=np.full(n, width), speed_limit=np.full(n, speed_limit),
            change_left=change_left, change_right=change_right,
            left=np.full(n, i + 1 if i < n_lanes - 1 else -1), right=np.full(n, i - 1 if i > 0 else -1)))
    return RoadView(lanes=tuple(lanes), ego_lane=ego_lane, stop_station=stop_station)


def left_turn_view(*, approach: float = 25.0, radius: float = 12.0, exit_length: float = 80.0,
                   width: float = 5.0, speed_limit: float = 12.0, with_straight: bool = True) -> RoadView:
    """Scenario II-like junction: the route's lane turns left by 90 deg on an arc of ``radius``
    after ``approach`` metres. With ``with_straight``, a second lane (index 1) to the ego
    lane's right goes straight through the junction; the mark between them forbids changing."""
    turn = np.pi / 2 * radius

    def kappa(s):
        return np.where((s >= approach) & (s < approach + turn), 1.0 / radius, 0.0)

    view = multilane_view(kappa, n_lanes=1, width=width, length=approach + turn + exit_length,
                          speed_limit=speed_limit)
    route = view.lanes[0]
    route = LaneView(key="approach/0/-1>junction/0/-1>exit/0/-1", lane_id=-1, station=route.station,
                     x=route.x, y=route.y, heading=route.heading, kappa=route.kappa, width=route.width,
                     speed_limit=route.speed_limit, change_left=np.zeros(len(route.station), bool),
                     change_right=np.zeros(len(route.station), bool), left=np.full(len(route.station), -1),
                     right=np.where(route.station < approach, 1, -1))
    if not with_straight:
        return RoadView(lanes=(route,), ego_lane=0)
    st = np.arange(-10.0, approach + 60.0 + 1e-9, 1.0)
    n = len(st)
    straight = LaneView(key="approach/0/-2>junction/1/-1>straight/0/-1", lane_id=-2, station=st,
                        x=st.copy(), y=np.full(n, -width), heading=np.zeros(n), kappa=np.zeros(n),
                        width=np.full(n, width), speed_limit=np.full(n, speed_limit),
                        change_left=np.zeros(n, bool), change_right=np.zeros(n, bool),
                        left=np.where(st < approach, 0, -1), right=np.full(n, -1))
    return RoadView(lanes=(route, straight), ego_lane=0)


def stationary(ident: int, x: float, y: float, phi: float = 0.0, m: int = 30) -> ObstacleTrack:
    """A parked vehicle (4.7 m x 1.8 m) at (x, y): its prediction repeats the current state."""
    return ObstacleTrack(ident=ident, length=4.7, width=1.8, states=np.tile([x, y, phi, 0.0], (m + 1, 1)))


def lane_point(view: RoadView, lane: int, station: float) -> tuple[float, float]:
    ln = view.lanes[lane]
    return float(np.interp(station, ln.station, ln.x)), float(np.interp(station, ln.station, ln.y))
