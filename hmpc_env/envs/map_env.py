"""Scenarios on real OpenDRIVE maps: the ego starts at (road, lane, s) and follows a lane-level
route, given as turns at the next junctions or as a goal road, among IDM traffic."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from hmpc_env.config import ConfigError
from hmpc_env.envs.base import HMPCEnv
from hmpc_env.envs.configs import MapConfig
from hmpc_env.frames import map_to_sim
from hmpc_env.road.builders import BuiltRoad
from hmpc_env.road.opendrive import OpenDriveError, load_xodr
from hmpc_env.road.opendrive.samples import find_map, map_folders


def resolve_map(name: str) -> Path:
    """The map file a scenario names (see :func:`~hmpc_env.road.opendrive.samples.find_map`)."""
    if not name:
        raise ConfigError("key 'map' is empty: give a .xodr path")
    path = find_map(name)
    if path is None:
        raise ConfigError(f"key 'map' = {name!r}: no such file (looked in the working directory and "
                          f"{', '.join(map(str, map_folders()))})")
    return path


class MapEnv(HMPCEnv):
    """An OpenDRIVE map (``map``) as the road. The route is the shortest lane-level one that
    takes ``turns`` at the next junctions (or reaches ``goal_road``/``goal_lane``), lane
    changes included where the marks permit them. Randomised per seed: traffic positions
    and speeds (50-80 % of the limit) on the route's edges and the edges leading into them.
    """

    Config = MapConfig
    SCENARIO = "map-left-turn"

    def _road_key(self):
        c = self.scenario
        return (str(resolve_map(c.map)), c.lane_change_rule, c.default_speed_limit, c.start_road, c.start_lane,
                c.start_s, tuple(c.turns), c.goal_road, c.goal_lane)

    def _build_road(self) -> BuiltRoad:
        c = self.scenario
        path = resolve_map(c.map)
        try:
            self.map = load_xodr(path, lane_change_rule=c.lane_change_rule)
            start = (c.start_road, c.start_lane, c.start_s)
            if c.turns:
                route = self.map.route_turns(start, c.turns)
            else:
                route = self.map.route(start, (c.goal_road or c.start_road, c.goal_lane or None, None))
        except (OpenDriveError, KeyError, LookupError) as err:
            raise ConfigError(f"{self.SCENARIO}: map {path.name}: {err}") from None
        net = self.map.to_network(default_speed=c.default_speed_limit)
        self.map_route = route
        # the lane the route leaves each edge in: where lane changes within an edge should lead
        self.route_targets = {}
        for step in route.steps:
            f, t, i = net.opendrive_lanes[step.lane]
            self.route_targets[(f, t)] = i
        return BuiltRoad(net, {"main": route.lane_indices(net)})

    def _populate(self, built: BuiltRoad, rng: np.random.Generator) -> list:
        c = self.scenario
        net = built.network
        start = net.opendrive_lanes[self.map.lane_at(c.start_road, c.start_lane, c.start_s)]
        x, y = self.map.lane_position(c.start_road, c.start_lane, c.start_s)
        lon, _ = net.lane(start).local_coordinates(np.array(map_to_sim(x, y)))
        self._make_ego(start, float(lon), c.ego_speed)
        route = built.routes["main"]
        edges = {r[:2] for r in route}
        for f, t, _ in route:
            for i in range(len(net.graph[f][t])):
                edges.update(p[:2] for p in net.predecessors((f, t, i)))
        lanes = [(f, t, i) for f, t in sorted(edges) for i, lane in enumerate(net.graph[f][t])
                 if lane.meta.drivable and lane.meta.junction is None]
        self._spawn_traffic(c.traffic, lanes, rng, min_gap=15.0)
        return route
