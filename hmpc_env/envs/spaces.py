"""The env's action and observation spaces, chosen by the scenario keys ``action``,
``observation`` and ``normalize_observation`` (README, "The env for learning").

Actions: ``physical`` is (acceleration [m/s^2], steering angle [rad, positive left]) in the
bounds of Sec. 4.1.3; ``normalized`` is a Box [-1, 1]^2 whose 0 is no acceleration and straight
wheels, each half mapped linearly onto its side of the asymmetric bounds (-1 -> -7 m/s^2,
+1 -> 3 m/s^2). Observations are built by :class:`EgoObservation` for any env, so that a learned
driver can build the one it was trained with in another env (:mod:`hmpc_env.humans.learned`).
"""
from __future__ import annotations

import numpy as np
from gymnasium import spaces
from highway_env.envs.common.action import ActionType
from highway_env.envs.common.observation import ObservationType

from hmpc_env.frames import sim_to_ego
from hmpc_env.vehicles import EgoVehicle
from planners.types import VehicleParams

EGO_FEATURES = ("v", "delta", "a_cmd", "lateral_offset", "heading_error", "lane_width", "speed_limit", "route_remaining")
VEHICLE_FEATURES = ("present", "x", "y", "vx", "vy", "heading")
PREVIEW_DISTANCES = (5.0, 10.0, 20.0, 40.0)  # [m] ahead along the route: the lane centre's y and heading there
KINEMATICS_FEATURES = ("presence", "x", "y", "vx", "vy", "cos_h", "sin_h")
PERCEPTION_RADIUS = 80.0  # [m]
OBS_BOUND = 1e4  # every physical feature is clipped to +/- this
# normalisation scales: a feature / its scale, clipped to [-1, 1]
EGO_SCALES = (16.67, 0.628, 7.0, 5.0, np.pi, 10.0, 16.67, 200.0)
VEHICLE_SCALES = (1.0, PERCEPTION_RADIUS, PERCEPTION_RADIUS, 20.0, 20.0, np.pi)
KINEMATICS_SCALES = (1.0, PERCEPTION_RADIUS, PERCEPTION_RADIUS, 20.0, 20.0, 1.0, 1.0)


# ---- actions -----------------------------------------------------------------------------------
def to_physical(action, params: VehicleParams) -> np.ndarray:
    """A normalized action in [-1, 1]^2 as (acceleration, steering angle), piecewise linear."""
    a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
    accel = a[..., 0] * np.where(a[..., 0] >= 0.0, params.accel_max, -params.accel_min)
    return np.stack([accel, a[..., 1] * params.steer_max], axis=-1)


def to_normalized(command, params: VehicleParams) -> np.ndarray:
    """Inverse of :func:`to_physical` (the command clipped to the bounds first)."""
    u = np.asarray(command, dtype=float)
    acc = np.clip(u[..., 0], params.accel_min, params.accel_max)
    acc = acc / np.where(acc >= 0.0, params.accel_max, -params.accel_min)
    return np.stack([acc, np.clip(u[..., 1] / params.steer_max, -1.0, 1.0)], axis=-1)


def action_box(kind: str, params: VehicleParams) -> spaces.Box:
    if kind == "normalized":
        return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
    return spaces.Box(np.array([params.accel_min, -params.steer_max], dtype=np.float32),
                      np.array([params.accel_max, params.steer_max], dtype=np.float32), dtype=np.float32)


class CommandAction(ActionType):
    """The ego's command, physical or normalized (the scenario's ``action`` key)."""

    def space(self) -> spaces.Box:
        return action_box(self.env.scenario.action, self.env.params)

    @property
    def vehicle_class(self):
        return EgoVehicle

    def act(self, action) -> None:
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be 2 finite numbers (acceleration, steering angle), got {action!r}")
        if self.env.scenario.action == "normalized":
            a = to_physical(a, self.env.params)
        self.controlled_vehicle.act({"acceleration": a[0], "steering": a[1]})


# ---- observations ------------------------------------------------------------------------------
class EgoObservation(ObservationType):
    """One of the observations of the module docstring, for any hmpc env.

    - ``vector``: ``[v, delta, a_cmd, lateral_offset, heading_error, lane_width, speed_limit,
      route_remaining]`` of the ego (offsets to the centre of the route lane it is in, positive
      left), then ``[present, x, y, vx, vy, heading]`` of each of the ``n_vehicles`` nearest
      vehicles in the ego frame (ISO 8855: x forward, y left), zeros where absent;
    - ``preview``: the vector, then for each of ``PREVIEW_DISTANCES`` ahead along the route the
      route lane centre's y and heading in the ego frame (normalized: y / distance, heading / pi);
    - ``kinematics``: highway-env's Kinematics layout, flattened row by row (a 1-D vector, as
      SB3's MLP policies take it) of 1 + n_vehicles rows
      ``[presence, x, y, vx, vy, cos_h, sin_h]``: the ego's row in its route lane's frame
      (y = offset, vx = speed, heading = heading error), the others' in the ego frame with their
      velocities relative to the ego's.

    ``normalize`` divides each feature by a fixed scale and clips to [-1, 1] (the Box's bounds);
    otherwise features are in SI units, clipped to +/- ``OBS_BOUND``.
    """

    def __init__(self, env, kind: str = "vector", normalize: bool = False, n_vehicles: int = 5):
        super().__init__(env)
        self.kind, self.normalize, self.n_vehicles = kind, normalize, n_vehicles

    @classmethod
    def of_scenario(cls, env, scenario) -> EgoObservation:
        return cls(env, scenario.observation, scenario.normalize_observation, scenario.observed_vehicles)

    def shape(self) -> tuple[int, ...]:
        if self.kind == "kinematics":
            return ((1 + self.n_vehicles) * len(KINEMATICS_FEATURES),)
        n = len(EGO_FEATURES) + len(VEHICLE_FEATURES) * self.n_vehicles
        return (n + 2 * len(PREVIEW_DISTANCES),) if self.kind == "preview" else (n,)

    def space(self) -> spaces.Box:
        bound = 1.0 if self.normalize else OBS_BOUND
        return spaces.Box(-bound, bound, shape=self.shape(), dtype=np.float32)

    def _others(self, pose) -> list:
        if not self.n_vehicles:
            return []
        out = []
        for v in self.env.nearby_vehicles(PERCEPTION_RADIUS)[:self.n_vehicles]:
            x, y, h = sim_to_ego(v.position[0], v.position[1], v.heading, pose)
            out.append((float(x), float(y), float(h), float(getattr(v, "speed", 0.0))))
        return out

    def observe(self) -> np.ndarray:
        env, ego = self.env, self.env.vehicle
        pos = env.route_position
        lane = env.road.network.lane(pos.index)
        pose = (ego.position[0], ego.position[1], ego.heading)
        others = self._others(pose)
        if self.kind == "kinematics":
            obs = self._kinematics(ego, pos, others)
        else:
            feats = [ego.speed, ego.delta, ego.command[0], pos.lateral_left, pos.heading_error,
                     lane.width_at(pos.longitudinal), lane.speed_limit, pos.remaining]
            table = np.zeros((self.n_vehicles, len(VEHICLE_FEATURES)))
            for row, (x, y, h, speed) in zip(table, others):
                row[:] = (1.0, x, y, speed * np.cos(h), speed * np.sin(h), h)
            if self.normalize:
                feats = list(np.asarray(feats) / EGO_SCALES)
                if feats[2] > 0:  # the asymmetric acceleration bounds, as the action
                    feats[2] *= 7.0 / ego.params.accel_max
                table /= VEHICLE_SCALES
            parts = [np.asarray(feats, dtype=float), table.ravel()]
            if self.kind == "preview":
                parts.append(self._preview(pose))
            obs = np.concatenate(parts)
        bound = 1.0 if self.normalize else OBS_BOUND
        return np.clip(obs, -bound, bound).astype(np.float32)

    def _kinematics(self, ego, pos, others) -> np.ndarray:
        rows = np.zeros((1 + self.n_vehicles, len(KINEMATICS_FEATURES)))
        rows[0] = (1.0, 0.0, pos.lateral_left, ego.speed, 0.0, np.cos(pos.heading_error), np.sin(pos.heading_error))
        for row, (x, y, h, speed) in zip(rows[1:], others):
            row[:] = (1.0, x, y, speed * np.cos(h) - ego.speed, speed * np.sin(h), np.cos(h), np.sin(h))
        return (rows / KINEMATICS_SCALES if self.normalize else rows).ravel()

    def _preview(self, pose) -> np.ndarray:
        env = self.env
        pos = env.route_position
        net = env.road.network
        spans = net.chain_ahead(pos.index, pos.longitudinal, PREVIEW_DISTANCES[-1], env.route_for_chain)
        out = np.zeros(2 * len(PREVIEW_DISTANCES))
        travelled, k = 0.0, 0
        for span in spans:
            length = span.s_to - span.s_from
            while k < len(PREVIEW_DISTANCES) and PREVIEW_DISTANCES[k] <= travelled + length + 1e-9:
                lane = net.lane(span.index)
                s = span.s_from + PREVIEW_DISTANCES[k] - travelled
                px, py = lane.position(s, 0.0)
                _, y, h = sim_to_ego(px, py, lane.heading_at(s), pose)
                out[2 * k:2 * k + 2] = (y, h)
                k += 1
            travelled += length
        if k and k < len(PREVIEW_DISTANCES):  # the route ends sooner: hold the last point
            out[2 * k:] = np.tile(out[2 * k - 2:2 * k], len(PREVIEW_DISTANCES) - k)
        if self.normalize:
            out[0::2] /= np.asarray(PREVIEW_DISTANCES)
            out[1::2] /= np.pi
        return out
