"""The paper's three scenarios (Sec. 4.2-4.4) and two larger roads, as Gymnasium envs.

Per-seed randomisation (when ``randomize`` is true) is documented on each class; every
randomised quantity stays in a range where the scenario keeps its meaning.
"""
from __future__ import annotations

import numpy as np

from hmpc_env.config import ConfigError
from hmpc_env.envs.base import HMPCEnv
from hmpc_env.envs.configs import GridConfig, LeftTurnConfig, MultiLaneConfig, OvertakeConfig, SharedControlConfig
from hmpc_env.road import builders
from hmpc_env.vehicles import ConstantSpeedVehicle


def _jitter(rng: np.random.Generator, config, amount: float) -> float:
    return float(rng.uniform(-amount, amount)) if config.randomize and amount > 0 else 0.0


# ---- Scenario I: overtaking and lane changing (Sec. 4.2, Fig. 9) ---------------------
class OvertakeEnv(HMPCEnv):
    """Scenario I: a crooked two-lane road (3.75 m lanes, lane change allowed, 12 m/s limit,
    one sharp turn) with a stationary vehicle in each lane ahead; the ego starts at 6 m/s.

    Randomised per seed: each stationary vehicle's position +/- ``obstacle_jitter`` m, the ego's
    speed +/- 0.5 m/s.
    """

    Config = OvertakeConfig
    SCENARIO = "overtake"

    def _road_key(self):
        c = self.scenario
        return (c.lane_width, c.speed_limit, c.sharp_radius)

    def _build_road(self):
        c = self.scenario
        return builders.overtake_road(c.lane_width, c.speed_limit, c.sharp_radius)

    def _populate(self, built, rng):
        c = self.scenario
        edge = ("start", "end")
        self._make_ego((*edge, c.ego_lane), c.ego_start, c.ego_speed + _jitter(rng, c, 0.5))
        length = self.road.network.lane((*edge, 0)).length
        for s in c.obstacle_s:
            if not c.ego_start < s < length - 10.0:
                raise ConfigError(f"{self.SCENARIO}: key 'obstacle_s' entry {s} must lie between the ego's start "
                                  f"({c.ego_start} m) and 10 m before the road's end ({length - 10.0:.0f} m)")
        for s, lane in zip(c.obstacle_s, c.obstacle_lanes):
            self._add_stationary((*edge, int(lane)), s + _jitter(rng, c, c.obstacle_jitter))
        self._spawn_traffic(c.traffic, [(*edge, 0), (*edge, 1)], rng)
        return built.routes["main"]


# ---- Scenario II: left turn with an oncoming vehicle (Sec. 4.3, Fig. 10) -------------
class LeftTurnEnv(HMPCEnv):
    """Scenario II: two straight roads cross, one 5 m lane per direction, no lane change, 12 m/s;
    the ego (5 m/s) turns left while an oncoming vehicle goes straight at a constant 3 m/s.

    Randomised per seed: the oncoming vehicle's start +/- ``gap_jitter`` m and its speed
    +/- 0.3 m/s, so that the ego meets it in the junction in every seed.
    """

    Config = LeftTurnConfig
    SCENARIO = "left-turn"
    ARM = 60.0

    def _road_key(self):
        return (self.scenario.lane_width, self.scenario.speed_limit)

    def _build_road(self):
        return builders.left_turn_road(self.scenario.lane_width, self.scenario.speed_limit, self.ARM)

    def _populate(self, built, rng):
        c = self.scenario
        self._make_ego(("JSfar", "JSin", 0), self.ARM - c.ego_gap, c.ego_speed)
        oncoming = built.routes["oncoming"]
        gap = min(max(c.oncoming_gap + _jitter(rng, c, c.gap_jitter), 0.0), self.ARM)
        speed = max(c.oncoming_speed + _jitter(rng, c, 0.3), 0.0)
        self.oncoming = self._add_vehicle(ConstantSpeedVehicle, oncoming[0], self.ARM - gap, speed, route=oncoming[1:])
        arms = [("JEfar", "JEin", 0), ("JWfar", "JWin", 0), ("JNfar", "JNin", 0)]
        self._spawn_traffic(c.traffic, arms, rng)
        return built.routes[c.turn]


# ---- Scenario III: shared control, a dangerous steering step (Sec. 4.4, Fig. 11) -----
class SharedControlEnv(HMPCEnv):
    """Scenario III: a straight 5 m lane, 6 m/s limit; the ego drives along the centre at
    constant speed with zero input until the driver steps the steering angle from 0 to 36 deg
    at 9 s. Nothing is randomised: the scenario is the step itself (vary ``step_time`` and
    ``step_angle_deg`` instead).
    """

    Config = SharedControlConfig
    SCENARIO = "shared-control"

    def _road_key(self):
        c = self.scenario
        return (c.lane_width, c.speed_limit, c.road_length)

    def _build_road(self):
        c = self.scenario
        return builders.straight_lane_road(c.road_length, c.lane_width, c.speed_limit)

    def _populate(self, built, rng):
        self._make_ego(("start", "end", 0), 10.0, self.scenario.ego_speed)
        self._spawn_traffic(self.scenario.traffic, [("start", "end", 0)], rng, min_gap=30.0)
        return built.routes["main"]


# ---- multi-lane roads and multi-intersections (the paper's title scenarios) ----------
class MultiLaneEnv(HMPCEnv):
    """A curved three-lane road with IDM traffic. Randomised per seed: traffic positions and
    speeds (50-80 % of the limit)."""

    Config = MultiLaneConfig
    SCENARIO = "multi-lane"

    def _road_key(self):
        c = self.scenario
        return (c.lanes, c.lane_width, c.speed_limit)

    def _build_road(self):
        c = self.scenario
        return builders.curved_multilane_road(c.lanes, c.lane_width, c.speed_limit)

    def _populate(self, built, rng):
        c = self.scenario
        lane = min(c.ego_lane, c.lanes - 1)
        self._make_ego(("start", "end", lane), 5.0, c.ego_speed)
        self._spawn_traffic(c.traffic, [("start", "end", i) for i in range(c.lanes)], rng, min_gap=15.0)
        return built.routes["main"]


class GridEnv(HMPCEnv):
    """Two four-way junctions joined by a two-way road; the ego turns at both. Randomised per
    seed: traffic positions and speeds on the other arms."""

    Config = GridConfig
    SCENARIO = "grid"

    def _road_key(self):
        return (self.scenario.lane_width, self.scenario.speed_limit)

    def _build_road(self):
        return builders.intersection_grid(lane_width=self.scenario.lane_width, speed_limit=self.scenario.speed_limit)

    def _populate(self, built, rng):
        route = built.routes[self.scenario.route]
        first = self.road.network.lane(route[0])
        self._make_ego(route[0], first.length - 30.0, self.scenario.ego_speed)
        arms = [(f"{j}{a}far", f"{j}{a}in", 0) for j, a in (("A", "N"), ("A", "W"), ("B", "N"), ("B", "S"), ("B", "E"))]
        arms = [a for a in arms if a != tuple(route[0])]
        self._spawn_traffic(self.scenario.traffic, arms, rng)
        return route
