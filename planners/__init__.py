"""The hierarchical MPC planner: numpy + casadi only (never gymnasium or highway_env)."""
from planners.types import (
    CycleTimings,
    EgoState,
    Horizon,
    HumanInput,
    LaneView,
    ObstacleTrack,
    Plan,
    PlanningInput,
    ReferencePath,
    RoadView,
    VehicleParams,
    ego_curvature,
)

__all__ = [
    "CycleTimings",
    "EgoState",
    "Horizon",
    "HumanInput",
    "LaneView",
    "ObstacleTrack",
    "Plan",
    "PlanningInput",
    "ReferencePath",
    "RoadView",
    "VehicleParams",
    "ego_curvature",
]
