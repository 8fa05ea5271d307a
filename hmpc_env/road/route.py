"""Where a vehicle is along its route: the lane it occupies, lane coordinates and progress."""
from __future__ import annotations

from dataclasses import dataclass

from highway_env.road.road import LaneIndex

from hmpc_env.frames import mirror, wrap_angle
from hmpc_env.road.network import LaneNetwork


@dataclass(frozen=True)
class RoutePosition:
    index: LaneIndex  # the route lane the vehicle is on
    longitudinal: float  # lane coordinate [m]
    lateral_left: float  # offset from the lane centre, positive to the driver's left [m]
    heading_error: float  # vehicle heading minus lane heading (map frame, left positive) [rad]
    progress: float  # distance along the route from its start [m]
    remaining: float  # distance to the route's end along the lane the vehicle is in [m]


class RouteTracker:
    """Follows a vehicle along a route of highway-env lane indices (lane id None = any lane).

    Unlike highway-env's closest-lane lookup it never jumps to a crossing junction connector:
    it only looks at the current route edge and the next two.
    """

    def __init__(self, network: LaneNetwork, route: list):
        if not route:
            raise ValueError("a route needs at least one lane")
        self.network = network
        self.route = [tuple(r) for r in route]
        for f, t, _ in self.route:
            if f not in network.graph or t not in network.graph[f]:
                raise ValueError(f"route edge ({f!r}, {t!r}) is not in the road network")
        # an edge's length is its first own lane's, not that of an oncoming lane beside it (CommonRoad)
        lengths = [next((ln for _, ln in self._lanes(k) if not getattr(ln.meta, "oncoming", False)),
                        self._lanes(k)[0][1]).length for k in range(len(self.route))]
        self.offsets = [sum(lengths[:k]) for k in range(len(lengths))]
        self.after = [sum(lengths[k + 1:]) for k in range(len(lengths))]  # edges after edge k
        self.length = sum(lengths)
        self.k = 0

    def _lanes(self, k: int):
        f, t, i = self.route[k]
        lanes = self.network.graph[f][t]
        ids = range(len(lanes)) if i is None else [i]
        return [((f, t, j), lanes[j]) for j in ids]

    def reset(self) -> None:
        self.k = 0

    def update(self, position, heading: float) -> RoutePosition:
        """Locate a sim-frame pose; advances along the route as the vehicle does."""
        best = None
        for k in range(self.k, min(self.k + 3, len(self.route))):
            for index, lane in self._lanes(k):
                lon, lat = lane.local_coordinates(position)
                last = k == len(self.route) - 1
                overshoot = max(-lon, 0.0) + (0.0 if last else max(lon - lane.length, 0.0))
                score = abs(lat) + overshoot
                if best is None or score < best[0] - 1e-9:
                    best = (score, k, index, lane, lon, lat)
        _, k, index, lane, lon, lat = best
        self.k = k
        err = float(wrap_angle(mirror(heading) - mirror(lane.heading_at(lon))))  # in the map frame
        return RoutePosition(index, lon, mirror(lat), err, self.offsets[k] + lon, lane.length - lon + self.after[k])

