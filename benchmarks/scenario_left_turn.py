"""Scenario II of the paper (Sec. 4.3) in planner-land, without a simulator.

Two straight two-lane roads (5 m lanes, opposite directions, no lane changes) cross at the
world origin.  The ego drives north in the right lane at 5 m/s and turns left into the
west-bound lane; an oncoming car drives south at a constant 3 m/s straight through the
junction.  Each cycle everything is re-expressed in the ego's axis system: the reference
path is re-fitted as piecewise polynomials, the oncoming car's constant-velocity prediction
sampled on the horizon grid.  The ego moves by the lower level's numpy RK4 model.

The closed loop only talks through ``reset() -> CycleInput`` and
``step(accel, steer) -> (CycleInput, done)`` with the env's action (a vehicle command), so the
real Scenario II env can be swapped in behind the same two methods.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hmpc_env.metrics import body_distance
from planners.geometry import body_corners
from planners.lower.model import rk4_step
from planners.lower.paths import reference_from_polyline
from planners.types import EgoState, Horizon, HumanInput, ObstacleTrack, ReferencePath, VehicleParams


@dataclass(frozen=True)
class CycleInput:
    ego: EgoState
    path: ReferencePath
    obstacles: tuple[ObstacleTrack, ...]
    human: HumanInput
    time: float


def left_turn_route(lane: float = 5.0, radius: float = 12.5) -> np.ndarray:
    """Centre line of the ego's route in the world frame (x east, y north), 0.25 m spacing."""
    x0 = lane / 2
    cx, cy = x0 - radius, lane / 2 - radius  # arc centre: tangent to both lane centres
    south = np.stack([np.full(200, x0), np.linspace(-60.0, cy, 200)], axis=1)
    t = np.linspace(0.0, np.pi / 2, 120)[1:]
    arc = np.stack([cx + radius * np.cos(t), cy + radius * np.sin(t)], axis=1)
    west = np.stack([np.linspace(cx, cx - 120.0, 400)[1:], np.full(399, lane / 2)], axis=1)
    xy = np.vstack([south, arc, west])
    d = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))))
    s = np.arange(0.0, d[-1], 0.25)
    return np.stack([np.interp(s, d, xy[:, 0]), np.interp(s, d, xy[:, 1])], axis=1)


class LeftTurnLoop:
    """The closed loop of Scenario II; see the module docstring."""

    def __init__(
        self,
        horizon: Horizon | None = None,
        vehicle: VehicleParams | None = None,
        pieces: int = 8,
        order: int = 3,
        ego_speed: float = 5.0,
        other_speed: float = 3.0,
        lane: float = 5.0,
        speed_limit: float = 12.0,
        ahead: float = 70.0,
        behind: float = 5.0,
    ) -> None:
        self.horizon = horizon or Horizon()
        self.vehicle = vehicle or VehicleParams()
        self.pieces, self.order = pieces, order
        self.lane, self.speed_limit = lane, speed_limit
        self.ahead, self.behind = ahead, behind
        self.route = left_turn_route(lane)
        self.route_s = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(self.route, axis=0).T))))
        self.ego_speed, self.other_speed = ego_speed, other_speed
        self.reset()

    # world state: ego (X, Y, v, psi, delta, s_travelled), other car (X, Y, psi, v)
    def reset(self) -> CycleInput:
        self.t = 0.0
        self.ego = np.array([self.lane / 2, -32.0, self.ego_speed, np.pi / 2, 0.0, 0.0])
        self.other = np.array([-self.lane / 2, 16.0, -np.pi / 2, self.other_speed])
        return self.observe()

    def _project(self) -> float:
        d = np.hypot(self.route[:, 0] - self.ego[0], self.route[:, 1] - self.ego[1])
        return float(self.route_s[int(np.argmin(d))])

    def _to_ego(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c, s = np.cos(self.ego[3]), np.sin(self.ego[3])
        dx, dy = x - self.ego[0], y - self.ego[1]
        return c * dx + s * dy, -s * dx + c * dy

    def observe(self) -> CycleInput:
        s0 = self._project()
        sel = (self.route_s >= s0 - self.behind) & (self.route_s <= s0 + self.ahead)
        x, y = self._to_ego(self.route[sel, 0], self.route[sel, 1])
        v_ref = min(self.ego[2] + 6.0, self.speed_limit)  # Sec. 3.1.4
        path = reference_from_polyline(
            x, y, self.lane / 2, -self.lane / 2, self.pieces, self.order, v_ref, s_origin=s0 - self.route_s[sel][0]
        )
        times = self.horizon.times
        ox = self.other[0] + np.cos(self.other[2]) * self.other[3] * times
        oy = self.other[1] + np.sin(self.other[2]) * self.other[3] * times
        ex, ey = self._to_ego(ox, oy)
        states = np.column_stack([ex, ey, np.full_like(ex, self.other[2] - self.ego[3]), np.full_like(ex, self.other[3])])
        track = ObstacleTrack(ident=1, length=self.vehicle.length, width=self.vehicle.width, states=states)
        ego = EgoState(v=float(self.ego[2]), delta=float(self.ego[4]))
        return CycleInput(ego, path, (track,), self.human(path, ego), self.t)

    def human(self, path: ReferencePath, ego: EgoState) -> HumanInput:
        """A driver who follows the lane (pure pursuit, 8 m look-ahead) at 5 m/s and ignores
        the oncoming car: the shared controller must slow down for it."""
        tx, ty = path.evaluate(8.0)[:2]
        steer = float(np.arctan2(2 * self.vehicle.wheelbase * np.sin(np.arctan2(ty, tx)), np.hypot(tx, ty)))
        accel = float(np.clip(0.8 * (self.ego_speed - ego.v), self.vehicle.accel_min, self.vehicle.accel_max))
        return HumanInput(accel=accel, steer=float(np.clip(steer, -self.vehicle.steer_max, self.vehicle.steer_max)))

    def step(self, accel: float, steer: float) -> tuple[CycleInput, bool]:
        """Advance one 0.1 s cycle under the vehicle command (acceleration, steering angle),
        the env's action (docs/design.md): the steering actuator moves delta towards the commanded
        angle no faster than the rate bound, so a plan's ``command()`` reproduces its u_0."""
        dt = self.horizon.dts[0]
        rate = float(np.clip((steer - self.ego[4]) / dt, -self.vehicle.steer_rate_max, self.vehicle.steer_rate_max))
        world = self.ego.copy()
        world[5] = 0.0
        self.ego = rk4_step(world, np.array([rate, accel]), dt, self.vehicle)
        self.ego[2] = max(self.ego[2], 0.0)
        self.other[0] += np.cos(self.other[2]) * self.other[3] * dt
        self.other[1] += np.sin(self.other[2]) * self.other[3] * dt
        self.t += dt
        done = self._project() > self.route_s[-1] - self.ahead - 1.0
        return self.observe(), done

    def clearance(self) -> float:
        """Body-to-body distance between the ego and the oncoming car [m], 0 when they touch."""
        L, W = self.vehicle.length, self.vehicle.width
        return body_distance(body_corners(self.ego[:2], self.ego[3], L, W), body_corners(self.other[:2], self.other[2], L, W))

    def boundary_margin(self) -> float:
        """Lateral distance of the ego's centroid from the lane edge on the route [m]."""
        d = np.hypot(self.route[:, 0] - self.ego[0], self.route[:, 1] - self.ego[1])
        return float(self.lane / 2 - np.min(d))


class EnvLeftTurnLoop:
    """The same closed loop on the real Scenario II env (``HMPCLeftTurn-v0``): highway-env's
    road and oncoming car, the env adapter's inputs (yield rule included), the upper level's
    reference path each cycle, and the env's scripted lane-keeping human."""

    def __init__(self, horizon: Horizon | None = None, vehicle: VehicleParams | None = None, seed: int = 0):
        import gymnasium as gym

        import hmpc_env  # noqa: F401
        from hmpc_env.adapter import PlannerAdapter
        from planners.upper.planner import UpperConfig

        self.env = gym.make("HMPCLeftTurn-v0")
        self.adapter = PlannerAdapter(self.env, horizon=horizon or Horizon())
        self.upper = UpperConfig()
        self.seed = seed
        self.info: dict = {}

    def reset(self) -> CycleInput:
        _, self.info = self.env.reset(seed=self.seed)
        return self.observe()

    def observe(self) -> CycleInput:
        from planners.upper.planner import plan_reference

        inp = self.adapter.planning_input(self.info["human_action"])
        path = plan_reference(inp, self.upper)
        return CycleInput(inp.ego, path, inp.obstacles, inp.human, inp.time)

    def step(self, accel: float, steer: float) -> tuple[CycleInput, bool]:
        _, _, term, trunc, self.info = self.env.step(np.array([accel, steer], dtype=np.float32))
        return self.observe(), bool(term or trunc)

    def clearance(self) -> float:
        return float(self.info.get("clearance_m", np.inf))

    def boundary_margin(self) -> float:
        """Smallest distance of a body corner inside the driving area [m] (the env's metric)."""
        return float(self.info.get("boundary_margin_m", np.inf))
