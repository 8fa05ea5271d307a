"""Any CommonRoad scenario file as an env (``HMPCCommonRoad-v0``, needs the ``commonroad`` extra).

The road is the file's lanelet network (:mod:`hmpc_env.commonroad.network`), the ego starts at
the planning problem's initial state and follows its route (``RoutePlanner``), the other
vehicles replay their recordings, and the env runs at the scenario's time step. An episode is
arrived when the ego's state satisfies the planning problem's goal (``GoalRegion.is_reached``:
position, time, velocity, orientation; a time-only goal means: still driving safely then).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from hmpc_env.config import ConfigError
from hmpc_env.envs.base import HMPCEnv
from hmpc_env.envs.configs import CommonRoadConfig
from hmpc_env.frames import map_to_sim
from hmpc_env.road.builders import BuiltRoad
from hmpc_env.vehicles import EgoVehicle
from planners.types import VehicleParams


class CommonRoadEnv(HMPCEnv):
    """A CommonRoad scenario (``scenario_file``). Nothing is randomised: the recording is the
    traffic; the seed reaches only the human driver."""

    Config = CommonRoadConfig
    SCENARIO = "commonroad"

    def configure(self, config: dict | None) -> None:
        super().configure(config)
        c = self.scenario
        self.problem = c.problem()  # CommonRoadError (a ConfigError) on bad files
        if self.problem.unusable:
            raise ConfigError(f"{self.SCENARIO}: {self.problem.path.name}: {self.problem.unusable}")
        init = self.problem.problem.initial_state
        ego = self.ego_of(c)
        freq = max(int(round(1.0 / self.problem.dt)), 1)
        horizon = sum(c.planner.lower.horizon.dts)
        lookahead = max(c.adapter.lookahead, ego.speed_max * horizon + 30.0)
        self.scenario = dataclasses.replace(
            c, policy_frequency=freq, simulation_frequency=2 * freq, ego_speed=float(init.velocity),
            planner=c.planner_for(ego),
            duration=(self.problem.goal_steps()[1] - int(init.time_step)) * self.problem.dt,
            adapter=dataclasses.replace(c.adapter, lookahead=lookahead))
        self.config["policy_frequency"] = self.scenario.policy_frequency
        self.config["simulation_frequency"] = self.scenario.simulation_frequency

    def _road_key(self):
        c = self.scenario
        return (str(self.problem.path), c.planning_problem, self.params.speed_max, c.default_speed_limit,
                sum(c.planner.lower.horizon.dts))

    def _build_road(self) -> BuiltRoad:
        # a goal region ahead: the route goes on past it along the goal lanelet's successors, and
        # the map's end is carried on (to_network's extend), so that the planner reaches the goal
        # at speed and in its lane instead of stopping at the route's or the map's end; so is a
        # map's end the ego cannot reach before the goal's last step at its speed bound (a
        # time-only goal: ESP_Ceuta's ego braked for an end 80 m ahead with 3.3 s to drive, and
        # its recorded follower ran into it)
        goal = self.problem.has_goal_position()
        reach = self.params.speed_max * sum(self.scenario.planner.lower.horizon.dts)
        ids = self.problem.route()
        extend = goal or self.problem.route_ahead(ids) > self.params.speed_max * self.scenario.duration
        net = self.problem.network(self.scenario.default_speed_limit or self.params.speed_max, reach if extend else 0.0)
        if goal and ids:
            ids = ids + self.problem.successors_beyond(ids[-1], reach)
        route: list[tuple] = []
        self.route_targets = {}
        lanes = [net.commonroad_lanes[lid] for lid in ids if lid in net.commonroad_lanes]
        if extend and ids and ids[-1] in net.commonroad_extensions:
            lanes.append(net.commonroad_extensions[ids[-1]])
        for f, t, i in lanes:
            if not route or route[-1][:2] != (f, t):
                route.append((f, t, None))
            self.route_targets[(f, t)] = i
        self.goal_on_route = self._goal_on_route(net, route)
        return BuiltRoad(net, {"main": route})

    def _goal_on_route(self, net, route: list[tuple], ds: float = 0.5) -> dict | None:
        """The goal region along the route's lanes (the adapter's ``RoadView.goal``): how far before
        the route's end its position region begins and ends, when its window opens (episode
        time) and its top speed; None when the goal has no position on the route."""
        if not self.problem.has_goal_position():
            return None
        stations, inside, off = [], [], 0.0
        for f, t, _ in route:
            lane = net.lane((f, t, self.route_targets[(f, t)]))
            s = np.arange(0.0, lane.length, ds)
            stations.append(off + s)
            inside.append(self.problem.in_goal_position(lane.map_points(s)))
            off += lane.length
        s, within = np.concatenate(stations), np.concatenate(inside)
        if not within.any():
            return None
        first = int(np.argmax(within))
        last = first + int(np.argmin(np.append(within[first:], False))) - 1  # the first stretch inside
        total = off
        lo, _ = self.problem.goal_steps()
        t0 = int(self.problem.problem.initial_state.time_step)
        speed = self.problem.goal_speed()
        return {"start": float(total - s[first]), "end": float(total - s[last]), "opens": (lo - t0) * self.problem.dt,
                "v_max": speed[1] if speed else float("inf")}

    def _populate(self, built: BuiltRoad, rng: np.random.Generator) -> list:
        from hmpc_env.commonroad.replay import ReplayVehicle

        init = self.problem.problem.initial_state
        p: VehicleParams = self.params
        # the planning problem's position is the body's centre, which is the ego's centroid
        # (hmpc_env.commonroad.solution); delta = 0, so the centroid's speed is the rear axle's
        x, y = np.asarray(init.position, float)
        sx, sy, sh = map_to_sim(x, y, float(init.orientation))
        ego = EgoVehicle(self.road, np.array([float(sx), float(sy)]), float(sh), float(init.velocity), params=p,
                         command_period=1.0 / self.scenario.policy_frequency)
        ego.command = np.array([0.0, 0.0])
        self.road.vehicles.append(ego)
        self.vehicle = ego
        ego.on_state_update()
        self.start_step = int(init.time_step)
        for rec in self.problem.obstacles():
            self.road.vehicles.append(ReplayVehicle(self.road, rec, self.problem.dt, self.start_step))
        return built.routes["main"]

    def ks_state(self):
        """The ego's state now as CommonRoad's KS state (:func:`hmpc_env.commonroad.solution.ks_state`)."""
        from hmpc_env.commonroad.solution import ks_state

        step = self.start_step + int(round(self.time * self.scenario.policy_frequency))
        return ks_state(self.vehicle.state, self.params, step)

    def edge_room(self, index, s: np.ndarray, room: float, ds: float = 0.5) -> tuple[np.ndarray, np.ndarray] | None:
        """(left, right) road beyond a junction connector's edges at its stations ``s``: ``room``
        where a strip 2 ``room`` wide beyond the edge is clear of the road boundary (the checker's:
        any lanelet is road), else 0; None off junctions. A connector's edges are where its own
        lanelet ends, mostly not the road's (the adapter's junction_edge_room). Cached per lane."""
        net = self.road.network
        lane = net.lane(index)
        if lane.meta.junction is None and index not in getattr(net, "commonroad_in_junction", ()):
            return None
        key = (index, room, ds)
        cache = self.__dict__.setdefault("_edge_room", {})
        if key not in cache or cache[key][0] is not self.road:
            grid = np.arange(0.0, lane.length + ds, ds)
            pts, heading, width = lane.map_points(grid), lane.map_heading(grid), lane.widths(grid)
            sides = []
            for sign in (1.0, -1.0):  # left, right of the lane's heading (map frame)
                off = sign * (0.5 * width + room)
                free = [not self.problem.off_road(float(x - o * np.sin(h)), float(y + o * np.cos(h)), float(h), ds, 2.0 * room)
                        for (x, y), h, o in zip(pts, heading, off, strict=True)]
                sides.append(np.where(free, room, 0.0))
            cache[key] = (self.road, grid, sides)
        _, grid, sides = cache[key]
        k = np.clip(np.searchsorted(grid, np.asarray(s, float)), 1, len(grid) - 1)
        left, right = (np.minimum(side[k - 1], side[k]) for side in sides)  # the tighter neighbour
        return left, right

    def _measure(self) -> dict:
        """The base metrics, but arrival is the planning problem's goal and off-road is CommonRoad's:
        the body touching the road boundary (the checker's test), not leaving the route's lanes."""
        m = super()._measure()
        state = self.ks_state()
        m["arrived"] = bool(self.problem.problem.goal.is_reached(state))
        p = self.params
        m["offroad"] = self.problem.off_road(float(state.position[0]), float(state.position[1]), float(state.orientation),
                                             p.length, p.width)
        return m
