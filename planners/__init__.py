"""The hierarchical MPC planner: numpy + casadi only (never gymnasium or highway_env)."""
from typing import Any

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


def __getattr__(name: str) -> Any:
    """The planner itself is imported on first use (it pulls in casadi)."""
    if name in ("HierarchicalPlanner", "PlannerConfig", "CycleResult"):
        from planners import hierarchical

        return getattr(hierarchical, name)
    if name == "HMPCPolicy":
        from planners.policy import HMPCPolicy

        return HMPCPolicy
    raise AttributeError(f"module 'planners' has no attribute {name!r}")


__all__ = [
    "CycleResult",
    "CycleTimings",
    "EgoState",
    "HMPCPolicy",
    "HierarchicalPlanner",
    "Horizon",
    "HumanInput",
    "LaneView",
    "ObstacleTrack",
    "Plan",
    "PlannerConfig",
    "PlanningInput",
    "ReferencePath",
    "RoadView",
    "VehicleParams",
    "ego_curvature",
]
