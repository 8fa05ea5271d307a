"""The paper's ego vehicle and the other vehicles of the scenarios.

The ego integrates eq. (1) with RK4 (eqs. 2-3) in the map frame and shows highway-env its
mirrored pose. Its command is ``(acceleration, steering angle)``, the same kind of input a
human gives (u^h of eq. 11); a steering actuator moves delta towards the commanded angle at a
constant rate over one policy step, never faster than the steering-rate bound, so the
planner's first input delta_dot_0 maps onto a command exactly (docs/design.md).
"""
from __future__ import annotations

from math import copysign

import numpy as np
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle

from hmpc_env.frames import map_to_sim, sim_to_map
from planners.lower.model import rk4_step, yaw_rate
from planners.types import VehicleParams


def recorded_accel(vehicle) -> float:
    """The acceleration a highway-env vehicle applied in its last step (``vehicle.action``; 0 for
    one that records none): the adapter's braking prediction and the junction rule's moving-off."""
    return float((getattr(vehicle, "action", None) or {}).get("acceleration", 0.0))


class QuickCollisionCheck:
    """highway-env's pairwise collision check with its bounding-circle pre-test in pure Python
    (numpy's norm for two numbers was most of the cost of every pair, every step)."""

    def _is_colliding(self, other, dt):
        dx = other.position[0] - self.position[0]
        dy = other.position[1] - self.position[1]
        reach = 0.5 * (self.diagonal + other.diagonal) + self.speed * dt
        if dx * dx + dy * dy > reach * reach:
            return False, False, np.zeros(2)
        return super()._is_colliding(other, dt)


class EgoVehicle(QuickCollisionCheck, Vehicle):
    """Kinematic bicycle of Sec. 2.1.2 with the bounds of Sec. 4.1.3 and a steering actuator."""

    def __init__(self, road, position, heading: float = 0.0, speed: float = 0.0,
                 params: VehicleParams | None = None, command_period: float = 0.1):
        self.params = params or VehicleParams()
        self.LENGTH, self.WIDTH = self.params.length, self.params.width
        super().__init__(road, position, heading, speed)
        self.delta = 0.0
        self.s = 0.0
        self.accel = 0.0
        self.steer_rate = 0.0
        self.command = np.zeros(2)  # (acceleration, steering angle) last commanded
        self.command_period = command_period
        self.action = {"acceleration": 0.0, "steering": 0.0}

    # map-frame state z = (x, y, v, phi, delta, s) of the paper
    @property
    def state(self) -> np.ndarray:
        x, y, phi = sim_to_map(self.position[0], self.position[1], self.heading)
        return np.array([float(x), float(y), self.speed, float(phi), self.delta, self.s])

    @property
    def yaw_rate(self) -> float:
        """Map-frame yaw rate v tan(delta) / (l_f + l_r) of eq. (1)."""
        return float(yaw_rate(self.speed, self.delta, self.params))

    def act(self, action: dict | None = None) -> None:
        """Take a command {"acceleration": m/s^2, "steering": rad (positive left)}."""
        if not action:
            return
        p = self.params
        a = min(max(float(action["acceleration"]), p.accel_min), p.accel_max)
        steer = min(max(float(action["steering"]), -p.steer_max), p.steer_max)
        self.command = np.array([a, steer])
        self.action = {"acceleration": a, "steering": steer}
        rate = (steer - self.delta) / self.command_period
        self.steer_rate = min(max(rate, -p.steer_rate_max), p.steer_rate_max)
        self.accel = a

    def step(self, dt: float) -> None:
        p = self.params
        if self.crashed:
            self.accel, self.steer_rate = p.accel_min, 0.0
        # stop the actuator at the commanded angle
        remaining = self.command[1] - self.delta
        rate = copysign(min(abs(self.steer_rate), abs(remaining) / dt), remaining)
        accel = self.accel
        if self.speed + accel * dt < 0.0:
            accel = -self.speed / dt
        elif self.speed + accel * dt > p.speed_max:
            accel = (p.speed_max - self.speed) / dt
        x, y, v, phi, delta, s = rk4_step(self.state, np.array([rate, accel]), dt, p).tolist()
        sx, sy, sh = map_to_sim(x, y, phi)
        self.position = np.array([float(sx), float(sy)])
        self.speed = min(max(v, 0.0), p.speed_max)
        self.heading = float(sh)
        self.delta = min(max(delta, -p.steer_max), p.steer_max)
        self.s = s
        self.on_state_update()

    def on_state_update(self) -> None:
        if self.road:
            self.lane_index = self.road.network.get_closest_lane_index(self.position, self.heading)
            self.lane = self.road.network.get_lane(self.lane_index)


class ConstantSpeedVehicle(QuickCollisionCheck, IDMVehicle):
    """Follows its lane and route at its initial speed (the paper's surrounding vehicles).

    It keeps its speed whatever is ahead (Sec. 4.3: "goes straight ... at a constant speed"),
    never changes lane, and a speed of 0 makes it a stationary vehicle (Sec. 4.2).
    """

    LENGTH, WIDTH = VehicleParams.length, VehicleParams.width

    def __init__(self, road, position, heading=0.0, speed=0.0, target_lane_index=None, target_speed=None,
                 route=None, enable_lane_change=False, timer=None):
        super().__init__(road, position, heading, speed, target_lane_index, speed if target_speed is None else target_speed,
                         route, enable_lane_change=False, timer=timer)

    def act(self, action=None):
        if self.crashed or (self.target_speed <= 0.0 and self.speed <= 0.0):
            return  # a stationary vehicle stays put (step() does not move it): no lane following to compute
        self.follow_road()
        steering = self.steering_control(self.target_lane_index)
        steering = float(np.clip(steering, -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE))
        accel = 2.0 * (self.target_speed - self.speed)
        Vehicle.act(self, {"steering": steering, "acceleration": accel})

    def step(self, dt: float) -> None:
        if self.target_speed <= 0.0 and self.speed <= 0.0:
            return  # stationary: nothing moves, the lane lookup stays valid
        super().step(dt)


class TrafficVehicle(QuickCollisionCheck, IDMVehicle):
    """highway-env's IDM + MOBIL vehicle with the paper's body size. It brakes to a stop and
    never reverses: highway-env's vehicles may reach -40 m/s (``MIN_SPEED``), and an IDM car
    braking hard for the car ahead of it went on braking into reverse and backed into the
    stopped ego at 3.5 m/s (overtake, step-steer human, stress seed 48004)."""

    LENGTH, WIDTH = VehicleParams.length, VehicleParams.width
    MIN_SPEED = 0.0

    def step(self, dt: float) -> None:
        if self.action and self.speed + self.action["acceleration"] * dt < 0.0:
            self.action["acceleration"] = -self.speed / dt  # to rest within the step, not past it
        super().step(dt)
