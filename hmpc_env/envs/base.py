"""The base of every hmpc scenario env: highway-env's AbstractEnv with the paper's ego.

**Action** (the ``action`` key, :mod:`hmpc_env.envs.spaces`): ``physical``,
``Box([-7, -0.628], [3, 0.628])``, a vehicle command in physical units: acceleration [m/s^2]
and steering angle [rad, positive left] (bounds of Sec. 4.1.3), the same kind of input a human
gives, so humans and the planner act in one space; or ``normalized``, [-1, 1]^2 with 0 = no
acceleration and straight wheels, for learning agents. ``info["human_action"]`` and
``info["applied_action"]`` are physical either way (:meth:`HMPCEnv.action_from_command`).

**Observation** (the ``observation`` and ``normalize_observation`` keys): a flat float32
vector, cheap to build (no pandas), optionally with a preview of the route, or highway-env
style kinematics rows (:class:`hmpc_env.envs.spaces.EgoObservation`).

**Reward**: :meth:`HMPCEnv._rewards` (the ``reward:`` keys, :class:`hmpc_env.config.RewardConfig`,
the formula in the README).

**Episode end**: terminated on collision, off-road (any body corner outside the driving area)
or arrival (within ``arrive_margin`` of the route's end); truncated at ``duration``.

**info**: the per-step metrics of docs/design.md (``collided``, ``offroad``, ``arrived``,
``boundary_margin_m``, ``clearance_m``, ``speed_mps``, ``lat_acc_mps2``, ...), the command
actually applied (``applied_action``), the human's proposal for the next step
(``human_action``) and the difference between the applied command and the human's proposal
clipped to the action space's bounds (``intervention_*``).
"""
from __future__ import annotations

import numpy as np
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.road.road import Road

from hmpc_env.config import ConfigError, ScenarioConfig, apply, load_scenario
from hmpc_env.envs.spaces import (
    EGO_FEATURES,
    OBS_BOUND,
    PERCEPTION_RADIUS,
    VEHICLE_FEATURES,
    CommandAction,
    EgoObservation,
    action_box,
    to_normalized,
)
from hmpc_env.frames import mirror
from hmpc_env.humans import make_human
from hmpc_env.metrics import TTC_RADIUS, clearance, time_to_collision
from hmpc_env.road.builders import BuiltRoad
from hmpc_env.road.route import RouteTracker
from hmpc_env.vehicles import ConstantSpeedVehicle, EgoVehicle, TrafficVehicle
from planners.geometry import body_corners
from planners.types import VehicleParams

JERK_SCALE = 10.0  # [m/s^3] the reward's comfort scales
LAT_ACC_SCALE = 2.0  # [m/s^2]
__all__ = ["EGO_FEATURES", "OBS_BOUND", "PERCEPTION_RADIUS", "VEHICLE_FEATURES", "CommandAction", "EgoObservation",
           "HMPCEnv"]


class HMPCEnv(AbstractEnv):
    """Base env; a scenario sets ``Config``, ``SCENARIO`` and implements ``_build_road`` and
    ``_populate``. ``gym.make(id, config={...})`` overrides keys of the scenario's YAML file."""

    Config = ScenarioConfig
    SCENARIO = ""  # name of the YAML file in scenarios/
    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(self, config: dict | None = None, render_mode: str | None = None, scenario: str | None = None):
        self.scenario = load_scenario(scenario or self.SCENARIO, self.Config)  # errors name the file's path
        self._ego: tuple = (None, None)  # (scenario, its ego vehicle): params
        self._built: BuiltRoad | None = None
        self._built_key = None
        self.tracker: RouteTracker | None = None
        self.route_position = None
        self.human = None
        self.driver = None  # a HumanDriver used instead of the scenario's `human` (a keyboard, a recording)
        self.overlay = None  # callable(surface) drawn over each rendered frame
        self.route_targets: dict = {}  # (from, to) -> lane index the route wants on that edge
        self._human_action = np.zeros(2)
        super().__init__(config=config, render_mode=render_mode)

    # ---- configuration -------------------------------------------------------------------
    @property
    def params(self) -> VehicleParams:
        """The ego vehicle: the one the simulation drives (its ``EgoVehicle``, the action space)
        and the planner plans for at both levels (:func:`hmpc_env.policy.planner_config_for`),
        always that of the present ``scenario`` (:meth:`ego_of`), so the two never disagree."""
        if self._ego[0] is not self.scenario:
            self._ego = (self.scenario, self.ego_of(self.scenario))
        return self._ego[1]

    def ego_of(self, scenario) -> VehicleParams:
        """The ego vehicle of a scenario config of this env: its ``vehicle`` preset with
        ``vehicle_overrides`` (``ScenarioConfig.ego_vehicle``)."""
        ego = scenario.ego_vehicle()
        if ego is None:
            raise NotImplementedError(f"{type(self).__name__}: its scenario fixes no ego vehicle: override ego_of")
        return ego

    @classmethod
    def default_config(cls) -> dict:
        cfg = super().default_config()
        cfg.update({"screen_width": 800, "screen_height": 600, "scaling": 5.0, "centering_position": [0.35, 0.5],
                    "observation": {"type": "hmpc"}, "action": {"type": "hmpc"}})
        return cfg

    def configure(self, config: dict | None) -> None:
        if config:
            if "hmpc" in config or any(isinstance(config.get(k), dict) for k in ("observation", "action")):
                # a highway-env style dict
                raise ConfigError("config override: pass scenario keys directly, e.g. config={'ego_speed': 6}")
            self.scenario = apply(self.scenario, dict(config), "config override")
        super().configure(None)
        self.config["policy_frequency"] = self.scenario.policy_frequency
        self.config["simulation_frequency"] = self.scenario.simulation_frequency

    def define_spaces(self) -> None:
        self.observation_type = EgoObservation.of_scenario(self, self.scenario)
        self.action_type = CommandAction(self)
        self.observation_space = self.observation_type.space()
        self.action_space = self.action_type.space()

    # ---- scenario hooks --------------------------------------------------------------
    def _road_key(self) -> tuple:
        """The config values the road depends on: the road is rebuilt only when they change."""
        return ()

    def _build_road(self) -> BuiltRoad:
        raise NotImplementedError

    def _populate(self, built: BuiltRoad, rng: np.random.Generator) -> list:
        """Create the ego (``self.vehicle``) and the other vehicles; return the ego's route."""
        raise NotImplementedError

    # ---- reset / step ----------------------------------------------------------------
    def _reset(self) -> None:
        key = self._road_key()
        if self._built is None or key != self._built_key:
            self._built, self._built_key = self._build_road(), key
        self.road = Road(network=self._built.network, np_random=self.np_random, record_history=False)
        rng = np.random.default_rng(self.np_random.integers(2**63))
        route = self._populate(self._built, rng)
        self.route = route
        self.route_for_chain = [tuple(r) for r in route]
        self.tracker = RouteTracker(self._built.network, route)
        self.area = self._built.network.driving_area(route)
        self._update_route_position()
        self._prev_progress = self.route_position.progress
        self._prev_accel = 0.0
        self.human = self.driver if self.driver is not None else make_human(self.scenario.human, self.scenario)
        self.human.reset(self, rng)
        self._human_action = self.human.act(self)

    def _update_route_position(self) -> None:
        self.route_position = self.tracker.update(self.vehicle.position, self.vehicle.heading)

    def check_action(self, action) -> np.ndarray:
        """``action`` as a float array of the action space's shape; TypeError for anything but
        real numbers (a dict, a string, complex numbers, None), ValueError for a wrong shape or
        a NaN / infinite entry, each naming the action space. Values outside the box are clipped
        by the actuator, not rejected."""
        space = self.action_space
        name = self.spec.id if self.spec is not None else type(self).__name__
        box = "Box([{}], [{}])".format(*(", ".join(f"{v:.3g}" for v in b) for b in (space.low, space.high)))
        want = (f"{name}: an action is {space.shape[0]} real numbers, (acceleration [m/s^2], steering angle "
                f"[rad, positive left]), in the action space {box}")
        if isinstance(action, (str, bytes, dict)):
            raise TypeError(f"{want}; got a {type(action).__name__}: {action!r}")
        try:
            arr = np.asarray(action)
        except (ValueError, TypeError) as err:  # ragged sequences
            raise ValueError(f"{want}; got {action!r} ({err})") from None
        if arr.dtype.kind not in "iuf":
            kind = {"c": "complex numbers", "b": "booleans", "U": "strings", "S": "bytes", "O": "objects"}.get(arr.dtype.kind, arr.dtype)
            raise TypeError(f"{want}; got {kind}: {action!r}")
        if arr.shape != space.shape:
            raise ValueError(f"{want}; got shape {arr.shape}: {action!r}")
        arr = arr.astype(float)
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{want}; got a non-finite entry: {action!r}")
        return arr

    def step(self, action):
        action = self.check_action(action)
        # the intervention is measured against what the actuators could do of the human's
        # command: a drifting driver's angle grows past 36 deg, which no controller follows
        space = self.physical_space()
        human_now = np.clip(self._human_action, space.low, space.high)
        obs, reward, terminated, truncated, info = super().step(action)
        info["intervention_accel"] = float(self.vehicle.command[0] - human_now[0])
        info["intervention_steer"] = float(self.vehicle.command[1] - human_now[1])
        return obs, reward, terminated, truncated, info

    def _simulate(self, action=None) -> None:
        super()._simulate(action)
        self._despawn()
        self._update_route_position()
        self._step_metrics = self._measure()
        self._human_action = self.human.act(self)

    def _despawn(self) -> None:
        """Remove other vehicles that drove off the end of a lane with no successor."""
        net = self.road.network
        keep = []
        for v in self.road.vehicles:
            if v is not self.vehicle and v.lane_index is not None and not net.successors(v.lane_index):
                lon, _ = v.lane.local_coordinates(v.position)
                if lon > v.lane.length + v.LENGTH:
                    continue
            keep.append(v)
        self.road.vehicles = keep

    def render(self):
        """``rgb_array``: the road of :mod:`hmpc_env.play.view` (asphalt, the driving area, the
        vehicles and ``self.overlay``, e.g. the planner's paths) from the camera on the ego, drawn
        without a window or a display. ``human``: highway-env's window, the overlay on top."""
        if self.render_mode == "rgb_array":
            from hmpc_env.play.view import draw_road, to_array

            return to_array(draw_road(self))
        frame = super().render()
        overlay = getattr(self, "overlay", None)
        if overlay is None or self.viewer is None or not self.viewer.enabled:
            return frame
        overlay(self.viewer.sim_surface)
        if not self.viewer.offscreen:
            import pygame

            self.viewer.screen.blit(self.viewer.sim_surface, (0, 0))
            pygame.display.flip()
        return None

    def nearby_vehicles(self, radius: float) -> list:
        ego = self.vehicle
        near = [(float(np.hypot(*(v.position - ego.position))), k, v)
                for k, v in enumerate(self.road.vehicles + self.road.objects) if v is not ego]
        return [v for d, _, v in sorted(near, key=lambda t: t[:2]) if d <= radius]

    # ---- metrics, reward, termination ------------------------------------------------
    def _measure(self) -> dict:
        ego = self.vehicle
        margin = float(np.min(self.area.margins(body_corners(ego.position, ego.heading, ego.LENGTH, ego.WIDTH))))
        accel = float(ego.command[0])
        dt = 1.0 / self.scenario.policy_frequency
        m = {
            "collided": bool(ego.crashed),
            "offroad": bool(margin < 0.0),
            "arrived": bool(self.route_position.remaining <= self.scenario.arrive_margin),
            "boundary_margin_m": margin,
            "clearance_m": clearance(ego, self.road.vehicles + self.road.objects)
            if self.scenario.measure_clearance else float("nan"),
            "ttc_s": time_to_collision(ego, self.nearby_vehicles(TTC_RADIUS)),
            "speed_mps": float(ego.speed),
            "lat_acc_mps2": float(ego.speed * ego.yaw_rate),  # |v * yaw rate| of (17e)
            "jerk_mps3": (accel - self._prev_accel) * self.scenario.policy_frequency,
            "progress_m": float(self.route_position.progress),
            "applied_accel": accel,
            "applied_steer": float(ego.command[1]),
            "steer_angle": float(ego.delta),
            "time_s": float(self.time),
        }
        limit = self.road.network.lane(self.route_position.index).speed_limit
        at_limit = max(limit * dt, 1e-6)
        m["progress_reward"] = min(self.route_position.progress - self._prev_progress, at_limit) / at_limit
        m["speed_limit_mps"] = float(limit)
        lane = self.road.network.lane(self.route_position.index)
        m["lane_offset"] = float(self.route_position.lateral_left / max(0.5 * lane.width_at(
            self.route_position.longitudinal), 1e-6))
        self._prev_progress, self._prev_accel = self.route_position.progress, accel
        return m

    def _rewards(self, action) -> dict[str, float]:
        """The reward's terms before their weights (README, "Reward")."""
        m = getattr(self, "_step_metrics", None) or {}
        limit = max(m.get("speed_limit_mps", 1.0), 1e-6)
        return {"progress": m.get("progress_reward", 0.0),
                "speeding": max(m.get("speed_mps", 0.0) - limit, 0.0) / limit,
                "jerk": (m.get("jerk_mps3", 0.0) / JERK_SCALE) ** 2,
                "lat_acc": (m.get("lat_acc_mps2", 0.0) / LAT_ACC_SCALE) ** 2,
                "lane": min(m.get("lane_offset", 0.0) ** 2, 4.0),
                "ttc": max(1.0 - m.get("ttc_s", np.inf) / self.scenario.reward.ttc_horizon, 0.0) ** 2,
                "collision": float(m.get("collided", False)), "offroad": float(m.get("offroad", False)),
                "arrival": float(m.get("arrived", False))}

    def _reward(self, action) -> float:
        r, w = self._rewards(action), self.scenario.reward
        return float(w.progress * r["progress"] - w.speeding * r["speeding"] - w.jerk * r["jerk"]
                     - w.lat_acc * r["lat_acc"] - w.lane * r["lane"] - w.ttc * r["ttc"] - w.collision * r["collision"]
                     - w.offroad * r["offroad"] + w.arrival * r["arrival"])

    def human_proposal(self) -> np.ndarray:
        """The human driver's proposal for the next step (``info["human_action"]``), physical."""
        return np.asarray(self._human_action, dtype=np.float32).copy()

    def physical_space(self):
        """The physical command's Box, whatever the ``action`` key (built once: it is read every step)."""
        key = (self.params, "physical")
        if getattr(self, "_physical_box", (None,))[0] != key:
            self._physical_box = (key, action_box("physical", self.params))
        return self._physical_box[1]

    def action_from_command(self, command) -> np.ndarray:
        """A physical command (acceleration, steering angle) as an action of this env's space."""
        command = np.asarray(command, dtype=np.float32)
        if self.scenario.action == "normalized":
            return to_normalized(command, self.params).astype(np.float32)
        return command

    def _is_terminated(self) -> bool:
        m = self._step_metrics
        return bool(m["collided"] or m["offroad"] or m["arrived"])

    def _is_truncated(self) -> bool:
        return bool(self.time >= self.scenario.duration - 1e-9)

    def _info(self, obs, action=None) -> dict:
        if not hasattr(self, "_step_metrics") or self.steps == 0:
            self._step_metrics = self._measure()
        info = dict(self._step_metrics)
        info["applied_action"] = self.vehicle.command.copy()
        info["human_action"] = np.asarray(self._human_action, dtype=np.float32).copy()
        info["rewards"] = self._rewards(action)
        return info

    # ---- helpers for scenarios ------------------------------------------------------
    def _make_ego(self, lane_index, longitudinal: float, speed: float, lateral_left: float = 0.0) -> EgoVehicle:
        lane = self.road.network.lane(lane_index)
        pos = lane.position(longitudinal, mirror(lateral_left))
        ego = EgoVehicle(self.road, pos, lane.heading_at(longitudinal), speed, params=self.params,
                         command_period=1.0 / self.scenario.policy_frequency)
        ego.command = np.array([0.0, 0.0])
        self.road.vehicles.append(ego)
        self.vehicle = ego
        return ego

    def _add_vehicle(self, cls, lane_index, longitudinal: float, speed: float, route=None):
        lane = self.road.network.lane(lane_index)
        v = cls(self.road, lane.position(longitudinal, 0.0), lane.heading_at(longitudinal), speed)
        v.target_lane_index = lane_index
        v.lane_index, v.lane = lane_index, lane
        if route is not None:
            v.route = [tuple(r) for r in route]
        self.road.vehicles.append(v)
        return v

    def _spawn_traffic(self, count: int, lanes: list, rng: np.random.Generator, min_gap: float = 12.0) -> None:
        """``count`` IDM vehicles on random positions of ``lanes``, at least ``min_gap`` apart."""
        placed, tries = 0, 0
        while placed < count and tries < 50 * max(count, 1):
            tries += 1
            index = lanes[int(rng.integers(len(lanes)))]
            lane = self.road.network.lane(index)
            lon = float(rng.uniform(0.0, max(lane.length - 5.0, 0.0)))
            pos = lane.position(lon, 0.0)
            if any(np.hypot(*(v.position - pos)) < min_gap for v in self.road.vehicles):
                continue
            self._add_vehicle(TrafficVehicle, index, lon, float(rng.uniform(0.5, 0.8)) * lane.speed_limit)
            placed += 1

    def _add_stationary(self, lane_index, longitudinal: float):
        return self._add_vehicle(ConstantSpeedVehicle, lane_index, longitudinal, 0.0)
