"""Scripted human drivers: each proposes u^h = (acceleration, steering angle) every step.

They read the env's ego, route and road the way a driver reads the road, and are seeded per
episode through ``reset(env, rng)``. Steering angles are positive to the left (map frame).
"""
from __future__ import annotations

import math
from math import radians, sqrt

import numpy as np

from planners.geometry import pure_pursuit_steer

COMFORT_LAT_ACC = 2.0  # a human's lateral acceleration in curves [m/s^2]
SPEED_GAIN = 1.0  # [1/s]


class HumanDriver:
    """Base: ``reset`` once per episode, then ``act`` once per policy step."""

    name = "human"

    def __init__(self, config):
        self.config = config
        self.rng = np.random.default_rng()

    def reset(self, env, rng: np.random.Generator) -> None:
        self.rng = rng
        self.target_speed = self.config.human_speed or self.config.ego_speed

    def act(self, env) -> np.ndarray:
        raise NotImplementedError

    # ---- shared skills ---------------------------------------------------------------
    def lookahead(self, env, distance: float):
        """Map-frame point ``distance`` ahead on the route lane and the peak |curvature| there."""
        pos = env.route_position
        spans = env.road.network.chain_ahead(pos.index, pos.longitudinal, distance, env.route_for_chain)
        lane_span = spans[-1]
        lane = env.road.network.lane(lane_span.index)
        point = lane.map_points(np.array(lane_span.s_to))
        kappa = max(float(np.max(np.abs(env.road.network.lane(sp.index).curvature_at(
            np.linspace(sp.s_from, sp.s_to, 8))))) for sp in spans)
        return point, kappa

    def pure_pursuit(self, env) -> tuple[float, float]:
        """Steering angle towards the route lane and the peak curvature ahead."""
        ego = env.vehicle
        x, y, _, phi, _, _ = ego.state
        ld = max(6.0, 1.2 * ego.speed)
        (tx, ty), kappa = self.lookahead(env, ld)
        return pure_pursuit_steer(x, y, phi, tx, ty, ld, ego.params.wheelbase, math), kappa

    def speed_control(self, env, target: float) -> float:
        return SPEED_GAIN * (target - env.vehicle.speed)


class LaneKeep(HumanDriver):
    """Follows the route lane at a target speed, slowing for curves as a driver would."""

    name = "lane-keep"

    def act(self, env) -> np.ndarray:
        steer, kappa = self.pure_pursuit(env)
        target = min(self.target_speed, sqrt(COMFORT_LAT_ACC / max(kappa, 1e-6)))
        return np.array([self.speed_control(env, target), steer])


class StepSteer(HumanDriver):
    """Scenario III (Sec. 4.4): constant speed, zero steering, then a step of the steering
    angle to ``step_angle_deg`` at ``step_time`` seconds, held."""

    name = "step-steer"

    def act(self, env) -> np.ndarray:
        t = env.time
        steer = radians(getattr(self.config, "step_angle_deg", 36.0)) if t >= getattr(self.config, "step_time", 9.0) else 0.0
        return np.array([self.speed_control(env, self.target_speed), steer])


class Drift(HumanDriver):
    """A distracted driver: keeps the lane, then from a random moment (2-5 s) stops correcting
    and the steering angle creeps at 0.5-1.5 deg/s to a random side."""

    name = "drift"

    def reset(self, env, rng):
        super().reset(env, rng)
        self.onset = float(rng.uniform(2.0, 5.0))
        self.rate = radians(float(rng.uniform(0.5, 1.5))) * float(rng.choice([-1.0, 1.0]))
        self.held = 0.0

    def act(self, env) -> np.ndarray:
        if env.time < self.onset:
            steer, _ = self.pure_pursuit(env)
            self.held = steer
        else:
            steer = self.held + self.rate * (env.time - self.onset)
        return np.array([self.speed_control(env, self.target_speed), steer])


class Aggressive(HumanDriver):
    """Keeps the lane but accelerates hard (3 m/s^2) up to 2 m/s over the speed limit,
    yielding to nobody and not slowing for the junction."""

    name = "aggressive"

    def act(self, env) -> np.ndarray:
        steer, _ = self.pure_pursuit(env)
        limit = env.road.network.lane(env.route_position.index).speed_limit
        target = min(limit + 2.0, env.vehicle.params.speed_max)
        accel = 3.0 if env.vehicle.speed < target else self.speed_control(env, target)
        return np.array([accel, steer])


SCRIPTED: dict[str, type[HumanDriver]] = {cls.name: cls for cls in (LaneKeep, StepSteer, Drift, Aggressive)}


class Idle(HumanDriver):
    """No input at all (0, 0): the scripted human of an env whose agent is the human (training)."""

    name = "idle"

    def act(self, env) -> np.ndarray:
        return np.zeros(2)


SCRIPTED[Idle.name] = Idle
