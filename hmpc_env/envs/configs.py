"""Every scenario's config class: the keys a scenario file, ``config={...}`` and ``--set`` may
give on top of :class:`hmpc_env.config.ScenarioConfig`'s (``option(...)`` gives each its help,
range and choices). Apart from the envs, so that reading and checking a scenario imports no
simulator (``hmpc eval`` starts its solver builds first, :func:`hmpc_env.policy.start_solver_builds`).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from hmpc_env.config import ConfigError, ScenarioConfig, fields_of, option
from hmpc_env.road.opendrive.lanes import LANE_CHANGE_RULES
from hmpc_env.road.opendrive.links import TURNS
from planners.hierarchical import PlannerConfig
from planners.types import VEHICLE_PRESETS, VehicleParams, vehicle_preset


@dataclass(frozen=True)
class OvertakeConfig(ScenarioConfig):
    lane_width: float = option(3.75, "lane width [m]", min=2.5, max=6.0)
    speed_limit: float = option(12.0, "speed limit of the road [m/s]", min=1.0, max=16.67)
    sharp_radius: float = option(25.0, "radius of the sharp turn [m]", min=8.0, max=500.0)
    ego_start: float = option(10.0, "ego start along the road [m]", min=0.0, max=100.0)
    ego_lane: int = option(1, "ego start lane (0 = left, 1 = right)", choices=(0, 1))
    obstacle_s: tuple[float, ...] = option([45.0, 100.0], "stationary vehicles' positions along the road [m]", min=0.0, max=400.0)
    obstacle_lanes: tuple[int, ...] = option([1, 0], "their lanes (0 = left, 1 = right)", choices=(0, 1))
    obstacle_jitter: float = option(5.0, "per-seed shift of each stationary vehicle, +/- [m]", min=0.0, max=20.0)

    def __post_init__(self):
        super().__post_init__()
        if len(self.obstacle_s) != len(self.obstacle_lanes):
            raise ConfigError(f"keys 'obstacle_s' ({len(self.obstacle_s)} entries) and 'obstacle_lanes' "
                              f"({len(self.obstacle_lanes)}) need the same length")


@dataclass(frozen=True)
class LeftTurnConfig(ScenarioConfig):
    oncoming_speed: float = option(3.0, "constant speed of the oncoming vehicle [m/s]", min=0.0, max=16.67)
    oncoming_gap: float = option(13.0, "oncoming vehicle's distance before the junction at reset [m]", min=0.0, max=55.0)
    ego_gap: float = option(25.0, "ego's distance before the junction at reset [m]", min=0.0, max=55.0)
    turn: str = option("left", "the ego's way through the junction", choices=("left", "straight", "right"))
    lane_width: float = option(5.0, "lane width [m]", min=2.5, max=8.0)
    speed_limit: float = option(12.0, "speed limit of both roads [m/s]", min=1.0, max=16.67)
    gap_jitter: float = option(3.0, "per-seed shift of the oncoming vehicle's start, +/- [m]", min=0.0, max=10.0)


@dataclass(frozen=True)
class SharedControlConfig(ScenarioConfig):
    step_time: float = option(9.0, "time of the driver's steering step [s]", min=0.0, max=3600.0)
    step_angle_deg: float = option(36.0, "steering angle the driver steps to [deg], positive left", min=-36.0, max=36.0)
    lane_width: float = option(5.0, "lane width [m]", min=2.5, max=8.0)
    speed_limit: float = option(6.0, "speed limit [m/s]", min=1.0, max=16.67)
    road_length: float = option(200.0, "length of the straight lane [m]", min=20.0, max=5000.0)


@dataclass(frozen=True)
class MultiLaneConfig(ScenarioConfig):
    lanes: int = option(3, "number of lanes", min=2, max=5)
    lane_width: float = option(3.5, "lane width [m]", min=2.5, max=6.0)
    speed_limit: float = option(15.0, "speed limit [m/s]", min=1.0, max=16.67)
    ego_lane: int = option(1, "ego start lane (0 = leftmost)", min=0, max=4)


@dataclass(frozen=True)
class GridConfig(ScenarioConfig):
    route: str = option("east_then_left", "route through the two junctions",
                        choices=("east_then_left", "straight_through"))
    lane_width: float = option(4.0, "lane width [m]", min=2.5, max=8.0)
    speed_limit: float = option(12.0, "speed limit [m/s]", min=1.0, max=16.67)


@dataclass(frozen=True)
class MapConfig(ScenarioConfig):
    map: str = option("multi_intersections.xodr", "OpenDRIVE map: a path, or a file name in $HMPC_MAPS_DIR or "
                      "among the maps shipped with hmpc")
    start_road: str = option("196", "road id of the ego's start")
    start_lane: int = option(-1, "lane id of the ego's start (OpenDRIVE's signed id)", min=-50, max=50)
    start_s: float = option(60.0, "reference-line s of the ego's start [m]", min=0.0, max=1e6)
    turns: list = option(["left"], "turns at the next junctions in order (left / straight / right); empty: "
                         "drive to goal_road")
    goal_road: str = option("", "road to reach when no turns are given ('' = the start road)")
    goal_lane: int = option(0, "lane id to reach on goal_road (0 = any lane)", min=-50, max=50)
    lane_change_rule: str = option("attribute", "what grants a lane change: the marks' laneChange attribute "
                                   "else their type, the type alone, or the standard's default",
                                   choices=LANE_CHANGE_RULES)
    default_speed_limit: float = option(13.89, "speed limit of lanes whose map gives none [m/s]", min=1.0, max=40.0)

    def __post_init__(self):
        super().__post_init__()
        bad = [t for t in self.turns if t not in TURNS]
        if bad:
            raise ConfigError(f"key 'turns' must list turns among {list(TURNS)}, got {bad}")


@dataclass(frozen=True)
class CommonRoadConfig(ScenarioConfig):
    scenario_file: str = option("", "CommonRoad scenario file (.xml) to drive; '' = the synthetic sample shipped "
                                "with hmpc (hmpc_env/commonroad/sample.py)")
    planning_problem: int = option(0, "id of the planning problem to drive (0: the file's first)", min=0)
    vehicle: str = option("bmw_320i", "the ego vehicle (planners.types.VEHICLE_PRESETS): the BMW 320i of the "
                          "solution's KS model; its speed_max is speed_bound and its lat_max lat_max",
                          choices=tuple(VEHICLE_PRESETS))
    speed_bound: float = option(0.0, "the ego's speed bound of (4c) [m/s]; 0: the paper's 16.67, raised to 1.2 "
                                "times the start speed and 1.1 times the goal's least speed where those are above it",
                                min=0.0, max=50.0)
    lat_max: float = option(8.0, "the ego's lateral acceleration bound g_max of (4d)/(17e) [m/s^2]: with 7 of "
                            "braking within the BMW 320i's friction limit of 11.5 in commonroad-vehicle-models; the "
                            "paper's 0.6 is a comfort bound far below what the recorded drivers use in turns, whose "
                            "followers then run into a slow ego", min=0.1, max=10.0)
    default_speed_limit: float = option(0.0, "speed limit of lanelets no sign limits [m/s]; 0: the speed bound",
                                        min=0.0, max=50.0)
    vehicle_overrides: dict[str, float] = fields_of(
        VehicleParams, "fields of the ego vehicle on top of its preset (planners.types.VehicleParams)",
        set_by={"speed_max": "in a CommonRoad scenario the ego's speed bound is key 'speed_bound'",
                "lat_max": "in a CommonRoad scenario the ego's lateral acceleration bound is key 'lat_max'"})

    def load_ego(self) -> VehicleParams:
        return self.ego_at(None)  # the preset's speed bound: the file's may be higher, checked at build

    def problem(self):
        """The scenario file's planning problem (hmpc_env.commonroad.scenario.load: parsed once per
        process, so ``hmpc eval`` reads it to start the solver builds and the env reads it again
        from the cache)."""
        from hmpc_env.commonroad.sample import SAMPLE
        from hmpc_env.commonroad.scenario import load

        return load(self.scenario_file or SAMPLE, self.planning_problem)

    def ego_vehicle(self) -> VehicleParams | None:
        """The ego at its speed bound (0: the file's, ``Problem.auto_speed_bound``); None for a file
        without a usable planning problem (the env says why)."""
        problem = self.problem()
        return None if problem.unusable else self.ego_at(self.speed_bound or problem.auto_speed_bound())

    def planner_for(self, ego: VehicleParams) -> PlannerConfig:
        # the horizon must hold a braking stop from the speed bound (MPCCConfig's check): brake harder
        lower = self.planner.lower
        decel = max(lower.brake_decel, 1.02 * ego.speed_max / sum(lower.horizon.dts))
        return dataclasses.replace(self.planner, lower=dataclasses.replace(lower, brake_decel=decel))

    def ego_at(self, speed_bound: float | None) -> VehicleParams:
        """The ``vehicle`` preset with ``lat_max``, the speed bound (None: the preset's) and for the
        BMW 320i the KS model's acceleration bound at it (:func:`ks_accel_max`), ``vehicle_overrides``
        on top."""
        bound: dict[str, float] = {}
        if speed_bound is not None:
            bound["speed_max"] = speed_bound
            if self.vehicle == "bmw_320i":
                bound["accel_max"] = ks_accel_max(speed_bound)
        return vehicle_preset(self.vehicle, **{"lat_max": self.lat_max, **bound, **self.vehicle_overrides})


def ks_accel_max(speed_bound: float, a_max: float = 11.5, v_switch: float = 7.319, share: float = 0.9) -> float:
    """The BMW 320i's acceleration bound for the MPCC's constant (4b): the KS model's engine
    limit a_max v_switch / v (commonroad-vehicle-models, vehicle 2), which the checker tests,
    at the speed bound, with ``share`` of it to spare; at most a_max. The preset's 2.5 m/s^2
    (that limit at 33.7 m/s) left the ego unable to reach goals the recorded driver reached."""
    return float(min(a_max, share * a_max * v_switch / max(speed_bound, v_switch)))
